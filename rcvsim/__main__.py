import os
import signal
import sys

from rcvsim.signals import HANDLED, Interrupted, exit_code, raise_interrupted, route_signals_to_main_thread

# A signal while the (slow) imports run is one line and exit 128 + signum, not a traceback.
for _sig in HANDLED:
    signal.signal(_sig, raise_interrupted)
route_signals_to_main_thread()
try:
    from rcvsim.cli import main
except Interrupted as _exc:
    print(f"error: interrupted by {_exc} during start-up; nothing was written", file=sys.stderr)
    sys.exit(exit_code(_exc.signum))

try:
    sys.exit(main())
except BrokenPipeError:
    # The reader of stdout went away (`python -m rcvsim list | head`): stop quietly, and keep
    # Python's own flush at exit from raising the same error again.
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    sys.exit(1)
