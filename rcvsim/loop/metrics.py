"""Run metrics (docs/design.md "Metrics"), computed from a trace."""

from __future__ import annotations

import numpy as np

from rcvsim.loop.trace import Trace

STATUSES = ("completed", "off_road", "diverged", "timeout", "stalled", "interrupted", "controller_failed")
# solver_status values of steps that made no solver call (baselines; a controller stopping).
NO_SOLVER_CALL = ("no_qp", "stopping")
# A run that starts off the path (the thesis's RCV test starts ~3 m away) is "captured" once
# its deviation has stayed below CAPTURE_DEVIATION_M for CAPTURE_HOLD_S; the thesis quotes the
# deviation without that approach (§4.7.3), so metrics report the maximum from then on too.
CAPTURE_DEVIATION_M = 0.1
CAPTURE_HOLD_S = 2.0


def max_deviation_after_capture_m(deviation_m: np.ndarray, *, ts_s: float) -> float:
    """Max deviation from the capture on (see above); NaN if the run is never captured."""
    hold = max(int(np.ceil(CAPTURE_HOLD_S / ts_s)), 1)
    below = (deviation_m < CAPTURE_DEVIATION_M).astype(int)
    if len(below) < hold:
        return float("nan")
    runs = np.convolve(below, np.ones(hold, dtype=int), mode="valid")   # window sums
    captured = np.flatnonzero(runs == hold)
    return float(np.max(deviation_m[captured[0]:])) if len(captured) else float("nan")


def lane_metrics(trace: Trace, *, road, params) -> dict:
    """Whether the car left its lane: ε beyond half the paved width minus half the car's width
    (docs/design.md), and when it first did (None if never). A run can complete and still have."""
    limit = 0.5 * road.width_m - 0.5 * params.width_m
    deviation = trace.column("deviation_m")
    beyond = np.flatnonzero(deviation > limit) if len(deviation) else np.zeros(0, dtype=int)
    first = float(trace.column("time_s")[beyond[0]]) if len(beyond) else None
    return {"left_lane": bool(len(beyond)), "left_lane_time_s": first, "lane_limit_m": float(limit)}


def _stats_ms(values_ms: np.ndarray) -> dict[str, float]:
    if len(values_ms) == 0:
        return {"median": float("nan"), "p95": float("nan"), "max": float("nan")}
    return {"median": float(np.median(values_ms)), "p95": float(np.percentile(values_ms, 95)),
            "max": float(np.max(values_ms))}


def _max_abs(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(np.max(np.abs(finite))) if len(finite) else float("nan")


def compute_metrics(trace: Trace, *, status: str, status_reason: str, ts_s: float,
                    wall_time_s: float) -> dict:
    if status not in STATUSES:
        raise ValueError(f"status: unknown {status!r}; accepted: {', '.join(STATUSES)}")
    deviation = trace.column("deviation_m")
    ay = trace.column("ay_mps2")
    vy_dot = trace.column("vy_dot_mps2")
    time_s = trace.column("time_s")
    statuses = trace.column("solver_status")
    sim_time = float(time_s[-1] + ts_s) if len(time_s) else 0.0
    jerk = np.diff(ay) / ts_s if len(ay) > 1 else np.zeros(0)
    wheels = np.array(trace.wheel_rows) if trace.wheel_rows else None
    metrics = {
        "status": status,
        "status_reason": status_reason,
        "completed": status == "completed",
        "simulated_time_s": sim_time,
        "steps": len(trace),
        "max_deviation_m": _max_abs(deviation),
        "rms_deviation_m": float(np.sqrt(np.mean(deviation ** 2))) if len(deviation) else float("nan"),
        "max_deviation_after_capture_m": max_deviation_after_capture_m(deviation, ts_s=ts_s),
        "max_abs_ay_mps2": _max_abs(ay),
        "max_abs_vy_dot_mps2": _max_abs(vy_dot),
        "max_abs_lat_jerk_mps3": _max_abs(jerk),
        "max_abs_steer_front_rad": _max_abs(trace.column("applied_steer_front_rad")),
        "max_abs_steer_rear_rad": _max_abs(trace.column("applied_steer_rear_rad")),
        "max_vx_mps": _max_abs(trace.column("vx_mps")),
        # Signed: below 0 the car drove backwards.
        "min_vx_mps": float(np.min(trace.column("vx_mps"))) if len(trace) else float("nan"),
        "solve_time_ms": _stats_ms(trace.column("step_time_ms")),
        "qp_solve_time_ms": _stats_ms(trace.column("solve_time_ms")),
        # Every solver call that did not give an optimal, finite solution (mpc.controller names
        # a "solved" status with a NaN/inf x non_finite, a raising backend backend_error).
        "qp_failures": int(np.sum((statuses != "solved") & ~np.isin(statuses, NO_SOLVER_CALL))),
        "fallbacks": int(np.sum(trace.column("fallback"))),
        "realtime_factor": sim_time / wall_time_s if wall_time_s > 0 else float("inf"),
        "wall_time_s": wall_time_s,
    }
    if wheels is not None and len(wheels):
        saturated = wheels[:, :, 3] > 0.5
        metrics["tyre_saturated_fraction"] = {
            name: float(np.mean(saturated[:, i])) for i, name in enumerate(trace.wheel_names)}
        metrics["any_tyre_saturated"] = bool(np.any(saturated))
    return metrics
