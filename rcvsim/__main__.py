import os
import signal
import sys

from rcvsim.signals import HANDLED, Interrupted, exit_code, raise_interrupted

# A signal while the (slow) imports run is one line and exit 128 + signum, not a traceback.
for _sig in HANDLED:
    signal.signal(_sig, raise_interrupted)
# Threads started while importing (OpenBLAS's pool) inherit a mask that blocks SIGINT and
# SIGTERM, so only the main thread ever takes them: held there during an OSQP solve
# (mpc.solvers), they cannot reach OSQP's own SIGINT handler through another thread.
signal.pthread_sigmask(signal.SIG_BLOCK, HANDLED)
try:
    try:
        from rcvsim.cli import main
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, HANDLED)   # a pending signal is raised here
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
