"""A child process that ends when its parent does (sweep workers, plug-in processes).

A SIGKILLed parent runs no clean-up: without this its pool workers run on (issue 24 saw three
alive 60 s after). A sweep's workers are forked by a fork server (rcvsim.util.workers), so
their parent is not the sweep: each watches a lifeline, a pipe whose only writer the sweep
holds, whose read end reports end-of-file when the sweep's file descriptors close, however it
ends (die_when_closed). A plug-in's process is the caller's child; two mechanisms, both set up
first thing in it (die_with_parent):

* Linux: prctl(PR_SET_PDEATHSIG, SIGKILL), the kernel kills the child when the thread that
  started it ends (the parent's main thread, which starts every plug-in process here and
  lives until the command ends);
* everywhere: a daemon thread that polls os.getppid() every POLL_S and calls os._exit when the
  parent has changed (the child was re-parented to init or a subreaper). It also covers a
  parent that died between the fork and the prctl call.

This module imports only the standard library (a pool's initializer runs it before numpy).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time

POLL_S = 0.5
_PR_SET_PDEATHSIG = 1
# The exit status of a child that ended because its parent was gone.
ORPHAN_EXIT_CODE = 111


def die_with_parent(*, parent_pid: int) -> None:
    """Make this process end when `parent_pid` (its parent at start) is gone; see the module
    docstring. Returns at once (the poller is a daemon thread)."""
    if sys.platform.startswith("linux"):
        _set_pdeathsig()
    if os.getppid() != parent_pid:        # the parent died before the prctl took effect
        os._exit(ORPHAN_EXIT_CODE)

    def poll() -> None:
        while True:
            time.sleep(POLL_S)
            if os.getppid() != parent_pid:
                os._exit(ORPHAN_EXIT_CODE)

    threading.Thread(target=poll, name="rcvsim-parent-watch", daemon=True).start()


def die_when_closed(*, reader) -> None:
    """Make this process end (os._exit) when every writer of `reader`, a multiprocessing
    Connection nothing is sent on, is closed. Returns at once (the watcher is a daemon thread)."""

    def watch() -> None:
        try:
            reader.recv_bytes()
        except (EOFError, OSError):
            pass
        os._exit(ORPHAN_EXIT_CODE)

    threading.Thread(target=watch, name="rcvsim-lifeline", daemon=True).start()


def _set_pdeathsig() -> None:
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):
        pass   # the poller still ends the process, within POLL_S
