import signal
import sys

from rcvsim.signals import HANDLED, Interrupted, exit_code, raise_interrupted

# A signal while the (slow) imports run is one line and exit 128 + signum, not a traceback.
for _sig in HANDLED:
    signal.signal(_sig, raise_interrupted)
try:
    from rcvsim.cli import main
except Interrupted as _exc:
    print(f"error: interrupted by {_exc} during start-up; nothing was written", file=sys.stderr)
    sys.exit(exit_code(_exc.signum))

sys.exit(main())
