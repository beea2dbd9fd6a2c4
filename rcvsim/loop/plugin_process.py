"""A plug-in controller in a child process, so the run can stop it (rcvsim.inputs.deadline).

The parent (RemotePlugin, the `inner` of rcvsim.loop.plugins.PluginController) starts a fresh
interpreter (`python -m rcvsim.loop.plugin_process`: nothing of the parent's threads or locks is
copied, and the caller's __main__ is not imported again) with one end of a pipe, sends it the
spec and the constructor's arguments (pickled), and the child loads and constructs the plug-in
and then answers one request at a time:

    parent -> child   b"r"                          reset()
                      b"s" + 7 float64 (time_s, x_m, y_m, yaw_rad, vx_mps, vy_mps, yaw_rate_radps)
    child -> parent   b"R" + name                    constructed (b"E" + one line: it could not be)
                      b"n"                           reset returned
                      b"s" + encode_step(step)       the step, checked and reduced to plain types
                                                     in the child (rcvsim.loop.plugin_load.normalized_step)
                      b"p" + text                    the step's return value is unusable
                      b"x" + pickle((one line, with where in the user's code, traceback))

The parent waits for each answer in slices of WAIT_SLICE_S, looking at `stop_requested` between
them, for at most the hard limit; past it (or when the user stops the run) the child is killed
(SIGKILL: a plug-in may ignore anything gentler) and the call fails for good. The child ignores
SIGINT (Ctrl-C on a terminal reaches the whole process group; the parent decides) and ends with
its parent (rcvsim.util.orphans) however the parent ends. Everything the plug-in raises, SystemExit
and KeyboardInterrupt included, is its failure, reported to the parent; a plug-in that ends its
process (os._exit) is a failure naming the exit code.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import struct
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from mpc.controller import ControllerStep
from mpc.types import Command
from rcvsim.loop.plugin_load import (
    PluginError,
    PluginFailure,
    construct,
    normalized_step,
    one_line,
    user_traceback,
)
from rcvsim.util.locations import child_pythonpath

# How often the parent looks at stop_requested while it waits for the child.
WAIT_SLICE_S = 0.05
# Loading and constructing a plug-in (its imports) may take longer than a step: at least this.
CONSTRUCT_LIMIT_MIN_S = 60.0
# How long the parent waits for a killed child to be reaped.
REAP_S = 5.0
_STATE = struct.Struct("<7d")
# A step's fixed fields: the command (3), solve and step time, qp_iterations, reference_index,
# fallback, stopping, the byte lengths of solver_status, failure_reason and the state names
# (joined by NUL), and the (rows, columns) of the three arrays, which follow as raw float64.
_STEP = struct.Struct("<5d2q2?3I6I")
_ARRAYS = ("predicted_states", "reference_states", "reference_inputs")


def encode_step(step: ControllerStep) -> bytes:
    """A checked step (rcvsim.loop.plugin_load.normalized_step) as bytes, without pickle: pickling a
    dataclass with three numpy arrays cost ~150 µs a step, most of the boundary's overhead."""
    texts = [step.solver_status.encode(), step.failure_reason.encode(), "\0".join(step.state_names).encode()]
    arrays = [np.ascontiguousarray(getattr(step, name), dtype=np.float64) for name in _ARRAYS]
    c = step.command
    header = _STEP.pack(c.ax_mps2, c.steer_front_rad, c.steer_rear_rad, step.solve_time_s, step.step_time_s,
                        step.qp_iterations, step.reference_index, step.fallback, step.stopping,
                        *(len(t) for t in texts), *(n for a in arrays for n in a.shape))
    return b"".join((header, *texts, *(a.tobytes() for a in arrays)))


def decode_step(data: bytes) -> ControllerStep:
    fields = _STEP.unpack_from(data)
    ax, sf, sr, solve_s, step_s, iterations, index, fallback, stopping = fields[:9]
    lengths, shapes = fields[9:12], fields[12:]
    at = _STEP.size
    texts = []
    for n in lengths:
        texts.append(data[at:at + n].decode())
        at += n
    arrays = []
    for rows, columns in zip(shapes[0::2], shapes[1::2]):
        count = rows * columns
        arrays.append(np.frombuffer(data, dtype=np.float64, count=count, offset=at).reshape(rows, columns).copy())
        at += 8 * count
    return ControllerStep(command=Command(ax_mps2=ax, steer_front_rad=sf, steer_rear_rad=sr), solver_status=texts[0],
                          solve_time_s=solve_s, step_time_s=step_s, fallback=fallback, stopping=stopping,
                          failure_reason=texts[1], qp_iterations=iterations, reference_index=index,
                          state_names=tuple(texts[2].split("\0")) if texts[2] else (),
                          **dict(zip(_ARRAYS, arrays)))


class RemotePlugin:
    """reset() / step() of a plug-in in a child process; both raise rcvsim.loop.plugin_load.PluginFailure
    when the call raised, returned something unusable, timed out or the child died, and
    rcvsim.util.signals.StepInterrupted when stop_requested() turned True during the wait."""

    def __init__(self, spec: str, *, scenario, params, path, hard_limit_s: float,
                 stop_requested: Callable[[], bool] | None = None) -> None:
        self.spec = spec
        self.hard_limit_s = hard_limit_s
        self._stop_requested = stop_requested
        self._conn, child_conn = multiprocessing.Pipe(duplex=True)
        # A fresh interpreter running this module (not multiprocessing's spawn, which would import
        # the caller's __main__ again: an API script without a main guard would run twice), on
        # the caller's sys.path (a plug-in module importable here is importable there).
        env = dict(os.environ)
        env["PYTHONPATH"] = child_pythonpath(env.get("PYTHONPATH"))
        # The child must get SIGTERM and SIGKILL (python -m rcvsim blocks the signals in the
        # main thread, rcvsim.util.signals, and a child inherits the mask).
        mask = signal.pthread_sigmask(signal.SIG_UNBLOCK, (signal.SIGINT, signal.SIGTERM))
        try:
            self._process = subprocess.Popen(
                [sys.executable, "-m", "rcvsim.loop.plugin_process", str(child_conn.fileno()), str(os.getpid())],
                pass_fds=(child_conn.fileno(),), env=env, stdin=subprocess.DEVNULL)
        except OSError as exc:
            child_conn.close()
            raise PluginError(f"controller {spec}: cannot start its process ({exc.strerror or exc})") from None
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        child_conn.close()
        try:
            self._conn.send_bytes(pickle.dumps({"spec": spec, "sys_path": list(sys.path),
                                                "kwargs": {"scenario": scenario, "params": params, "path": path}},
                                               protocol=pickle.HIGHEST_PROTOCOL))
        except OSError:
            pass        # the child is gone already; _answer says how
        try:
            kind, value = self._answer(max(hard_limit_s, CONSTRUCT_LIMIT_MIN_S), what="loading and constructing it")
        except PluginFailure as exc:
            self.close()
            raise PluginError(f"controller {spec}: {exc.line}") from None
        except BaseException:
            self.close()
            raise
        if kind != b"R":
            self.close()
            raise PluginError(value.decode())
        self.name = value.decode()

    def reset(self) -> None:
        self._request(b"r", what="reset")

    def step(self, measured, *, time_s: float):
        return self._request(b"s" + _STATE.pack(time_s, measured.x_m, measured.y_m, measured.yaw_rad,
                                                measured.vx_mps, measured.vy_mps, measured.yaw_rate_radps),
                             what="step")

    def _request(self, message: bytes, *, what: str):
        if self._process is None:
            raise PluginFailure(f"{what}: the plug-in's process has ended", fatal=True)
        try:
            self._conn.send_bytes(message)
        except OSError:
            self._lost(what)
        kind, value = self._answer(self.hard_limit_s, what=what)
        if kind == b"s":
            return decode_step(value)
        if kind == b"n":
            return None
        if kind == b"p":
            raise PluginFailure(value.decode())
        line, located, details = pickle.loads(value)
        raise PluginFailure(line, details=details, raised=True, located=located)

    def _answer(self, limit_s: float, *, what: str) -> tuple[bytes, Any]:
        deadline = time.monotonic() + limit_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0.0:
                self.close()
                raise PluginFailure(f"{what} did not return within the hard limit of {limit_s:g} s "
                                    f"(controller_deadline.hard_limit_s); its process was stopped", fatal=True)
            if self._conn.poll(min(left, WAIT_SLICE_S)):
                break
            if self._stop_requested is not None and self._stop_requested():
                self.close()
                from rcvsim.util.signals import StepInterrupted

                raise StepInterrupted(what)
        try:
            message = self._conn.recv_bytes()
        except (EOFError, OSError):
            self._lost(what)
        return message[:1], message[1:]

    def _lost(self, what: str):
        process = self._process
        code = None
        if process is not None:
            try:
                code = process.wait(timeout=REAP_S)
            except subprocess.TimeoutExpired:
                pass
        self.close()
        how = (f"exit code {code}" if code is not None and code >= 0
               else f"signal {signal.Signals(-code).name}" if code is not None else "unknown cause")
        raise PluginFailure(f"{what}: the plug-in's process ended ({how})", fatal=True)

    def close(self) -> None:
        """Kill and reap the child (idempotent); the plug-in cannot be called afterwards."""
        process, self._process = self._process, None
        if process is None:
            return
        try:
            self._conn.close()
        except OSError:
            pass
        if process.poll() is None:
            process.kill()
        try:
            process.wait(timeout=REAP_S)
        except subprocess.TimeoutExpired:
            pass

    def __del__(self) -> None:
        if getattr(self, "_process", None) is not None:
            self.close()


def serve(conn, parent_pid: int) -> None:
    """The child's side (module docstring); returns when the parent closes the pipe."""
    from rcvsim.util.orphans import die_with_parent

    die_with_parent(parent_pid=parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, (signal.SIGINT, signal.SIGTERM))
    from mpc.types import VehicleState

    def send(kind: bytes, value: bytes) -> None:
        conn.send_bytes(kind + value)

    try:
        request = pickle.loads(conn.recv_bytes())
    except (EOFError, OSError):
        return
    spec = request["spec"]
    sys.path[:] = request["sys_path"]
    try:
        controller, name = construct(spec, **request["kwargs"])
    except PluginError as exc:
        send(b"E", str(exc).encode())
        return
    except BaseException as exc:  # noqa: BLE001 - e.g. the scenario cannot be unpickled here
        send(b"E", f"controller {spec}: loading it raised {one_line(exc)}".encode())
        return
    send(b"R", name.encode())
    while True:
        try:
            message = conn.recv_bytes()
        except (EOFError, OSError):
            return
        try:
            if message[:1] == b"r":
                controller.reset()
                send(b"n", b"")
                continue
            t, *state = _STATE.unpack(message[1:])
            out = controller.step(VehicleState(*state), time_s=t)
        # This process runs nothing but the plug-in: whatever it raises (a bare BaseException
        # too) is its failure, reported, not a traceback of this process.
        except BaseException as exc:  # noqa: BLE001 - the plug-in's failure, reported, not the process's
            send(b"x", pickle.dumps((one_line(exc), one_line(exc, located=True), user_traceback(exc))))
            continue
        step, problem = normalized_step(out)
        send(b"s", encode_step(step)) if not problem else send(b"p", problem.encode())


if __name__ == "__main__":
    from multiprocessing.connection import Connection

    serve(Connection(int(sys.argv[1])), int(sys.argv[2]))
