"""What SIGINT and SIGTERM do to one `rcvsim run`, by phase.

* start-up (the imports, loading, building the world): the signal is recorded, never raised
  where it lands (a library's import that catches BaseException, trimesh's, swallowed it, and
  one raised inside `import mujoco` became its ImportError); at the next safe point (after
  the imports, after loading, each set-up progress report, before the run starts) it raises
  Interrupted, which the CLI turns into one line and exit code 128 + signal number (130 for
  SIGINT, 143 for SIGTERM); nothing is written (an empty run directory is removed).
* running: the first signal only sets a flag; the runner polls it before every step and ends
  the run `interrupted`, whose files are then written as for any finished run (exit 0).
* writing: signals are recorded, never raised, so every file is completed (metrics.json last);
  a signal that the run did not consume then ends the command with 128 + its number after the
  files are complete.

No phase raises a second time: a second Ctrl-C 30 ms after the first is recorded, not a
traceback. Handlers are installed for the command and restored afterwards. Under
`python -m rcvsim` the signals are blocked in every thread and taken by one watcher thread
that hands them to these handlers (route_signals_to_main_thread), so no C library's own
handler (OSQP's) ever sees them.
"""

from __future__ import annotations

import _thread
import contextlib
import signal
import threading
from collections.abc import Iterator

HANDLED = (signal.SIGINT, signal.SIGTERM)


class Interrupted(BaseException):
    """A signal arrived during start-up (a BaseException so no `except Exception` eats it)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class StepInterrupted(BaseException):
    """A wait for a plug-in's answer (rcvsim.loop.plugin_process) abandoned because a stop was
    requested; the run then ends `interrupted` (or, during start-up, the command exits
    128 + signum). A BaseException so no `except Exception` in between takes it."""


class PendingSignal:
    """The handler `python -m rcvsim` installs before it imports anything heavy: it records the
    first signal; the command honours it at its first safe point (rcvsim.cli.main)."""

    def __init__(self) -> None:
        self.received: int | None = None

    def record(self, signum, frame) -> None:
        if self.received is None:
            self.received = signum


class RunSignals:
    STARTUP, RUNNING, WRITING = "start-up", "running", "writing"

    def __init__(self, *, received: int | None = None) -> None:
        self.phase = self.STARTUP
        self.received: int | None = received    # the first signal, in any phase

    def stop_requested(self) -> bool:
        return self.received is not None

    def checkpoint(self) -> None:
        """A safe point of start-up: a signal received so far raises Interrupted here."""
        if self.phase == self.STARTUP and self.received is not None:
            self.phase = self.WRITING     # nothing more may raise while start-up unwinds
            raise Interrupted(self.received)

    @contextlib.contextmanager
    def installed(self) -> Iterator[RunSignals]:
        previous = {sig: signal.signal(sig, self._handle) for sig in HANDLED}
        try:
            yield self
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)

    def _handle(self, signum, frame) -> None:
        if self.received is None:
            self.received = signum


def route_signals_to_main_thread() -> None:
    """Block SIGINT and SIGTERM in every thread and take them with one watcher thread, which
    hands each to the main thread's Python handler (`_thread.interrupt_main`).

    Call it first thing in the main thread: threads started later (OpenBLAS and OpenMP pools,
    some only on first use) inherit the block, so no thread ever runs a C library's own
    handler. OSQP installs one for SIGINT while it solves, swallows the signal and prints
    "Solver interrupted" on stdout whatever `verbose` says; measured with two BLAS threads and
    hp = hc = 60, 6 of 8 interrupted runs printed it when only the solving thread held SIGINT.
    """
    signal.pthread_sigmask(signal.SIG_BLOCK, HANDLED)

    def watch() -> None:
        while True:
            _thread.interrupt_main(signal.sigwait(HANDLED))

    threading.Thread(target=watch, name="rcvsim-signals", daemon=True).start()


def exit_code(signum: int) -> int:
    """The shell's convention for a command ended by a signal."""
    return 128 + int(signum)
