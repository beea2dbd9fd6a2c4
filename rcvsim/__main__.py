import os
import signal
import sys

from rcvsim.util.signals import HANDLED, PendingSignal, exit_code, route_signals_to_main_thread

# A signal while the (slow) imports run is recorded, never raised inside them (a library that
# catches BaseException on import would swallow it); main() honours it at its first safe point:
# one line and exit 128 + signum (rcvsim.util.signals).
_pending = PendingSignal()
for _sig in HANDLED:
    signal.signal(_sig, _pending.record)
route_signals_to_main_thread()
from rcvsim.cli import main  # noqa: E402 - after the handlers, on purpose

try:
    _code = main(pending=_pending, own_process=True)
    # From here a signal ends the process by its default action: the start-up handler would
    # only record it, and nothing honours it any more (a SIGTERM as a run ended was lost: exit 0).
    for _sig in HANDLED:
        signal.signal(_sig, signal.SIG_DFL)
    if _code == 0 and _pending.received is not None:     # it came after the command's last look
        print(f"error: interrupted by {signal.Signals(_pending.received).name} as the command ended; "
              f"its output is complete", file=sys.stderr)
        _code = exit_code(_pending.received)
    sys.exit(_code)
except BrokenPipeError:
    # The reader of stdout went away (`python -m rcvsim list | head`): stop quietly, and keep
    # Python's own flush at exit from raising the same error again.
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    sys.exit(1)
