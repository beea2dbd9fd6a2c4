import os
import signal
import sys

from rcvsim.signals import HANDLED, PendingSignal, route_signals_to_main_thread

# A signal while the (slow) imports run is recorded, never raised inside them (a library that
# catches BaseException on import would swallow it); main() honours it at its first safe point:
# one line and exit 128 + signum (rcvsim.signals).
_pending = PendingSignal()
for _sig in HANDLED:
    signal.signal(_sig, _pending.record)
route_signals_to_main_thread()
from rcvsim.cli import main  # noqa: E402 - after the handlers, on purpose

try:
    sys.exit(main(pending=_pending))
except BrokenPipeError:
    # The reader of stdout went away (`python -m rcvsim list | head`): stop quietly, and keep
    # Python's own flush at exit from raising the same error again.
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    sys.exit(1)
