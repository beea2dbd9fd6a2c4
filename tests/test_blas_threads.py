"""BLAS runs single-threaded inside the closed loop (issue 11's threading trap) and gets its
limits back afterwards."""

from __future__ import annotations

from threadpoolctl import threadpool_info, threadpool_limits

import mpc.controller
from rcvsim.inputs.scenario import load_scenario
from rcvsim.pipeline.session import simulate


def _blas_threads() -> list[int]:
    return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]


def test_controller_steps_see_one_blas_thread_and_the_limits_come_back(monkeypatch):
    seen: list[list[int]] = []
    original_step = mpc.controller.MpcController.step

    def step(self, measured, *, time_s):
        seen.append(_blas_threads())
        return original_step(self, measured, time_s=time_s)

    monkeypatch.setattr(mpc.controller.MpcController, "step", step)
    scenario = load_scenario("uturn", overrides=["duration_s=0.3"])
    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        simulate(scenario=scenario, controller="dynamic-4ws", plant="bicycle")
        after = _blas_threads()
    # numpy's BLAS is there and takes 2 (a BLAS another test loaded may be single-threaded).
    assert 2 in before
    # The first step is the controller's kernel warm-up when it is built, before the loop;
    # the loop's 10 steps run on one BLAS thread.
    assert len(seen) == 11 and all(threads == [1] * len(before) for threads in seen[1:])
    assert after == before
