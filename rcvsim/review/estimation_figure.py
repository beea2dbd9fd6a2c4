"""The estimator's figure of a run (`estimator: ekf`): estimate and measurement against the truth.

One PNG, estimation.png: a panel per output state (x, y, psi, vx, vy, r) showing the
measurement's error (grey dots: the GNSS fix at its sample time for x, y and psi, the mean wheel
speed for vx, the GNSS velocity turned into the body frame for vy, the gyro for r) and the EKF's
error (line) with its ±2 sigma band, all as value minus truth, so centimetres stay visible on a
400 m road; and a panel of the NEES with its 95 % per-step chi-square band.
"""

from __future__ import annotations

import math
from pathlib import Path as FilePath

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from rcvsim.estimation.consistency import NEES_DOF, nees_band, wrapped_error_rad  # noqa: E402
from rcvsim.loop.trace import Trace  # noqa: E402
from rcvsim.util.files import save_figure_atomic  # noqa: E402

_PANELS = (("x_m", "x", "m"), ("y_m", "y", "m"), ("yaw_rad", "ψ", "rad"), ("vx_mps", "vx", "m/s"),
           ("vy_mps", "vy", "m/s"), ("yaw_rate_radps", "r", "rad/s"))
_FIX_COLUMNS = {"x_m": "gnss_x_m", "y_m": "gnss_y_m", "yaw_rad": "gnss_yaw_rad"}


def write_estimation_figure(trace: Trace, path: FilePath, *, tag: str) -> FilePath:
    c = trace.arrays()
    t = c["time_s"]
    # A bare Figure, as the run's other figures (rcvsim.review.figures): no pyplot, nothing to close.
    fig = Figure(figsize=(11, 10), layout="constrained")
    axes = fig.subplots(4, 2, sharex=True)
    sample_t = c["gnss_sample_time_s"]
    fixes = np.isfinite(sample_t)
    fix_rows = np.rint(sample_t[fixes] / (t[1] - t[0])).astype(int) if len(t) > 1 else np.zeros(0, dtype=int)
    for ax, (state, symbol, unit) in zip(axes.flat, _PANELS):
        truth = c[state]
        est_error = c[f"est_{state}"] - truth
        if state in _FIX_COLUMNS:
            meas_t = sample_t[fixes]
            meas_error = c[_FIX_COLUMNS[state]][fixes] - truth[fix_rows]
            meas_label = "GNSS fix (at its sample time)"
        else:
            meas_t, meas_error = t, c[f"meas_{state}"] - truth
            meas_label = {"vx_mps": "mean wheel speed", "vy_mps": "GNSS velocity, body frame",
                          "yaw_rate_radps": "gyro"}[state]
        if state == "yaw_rad":
            est_error, meas_error = wrapped_error_rad(est_error), wrapped_error_rad(meas_error)
        sd = c[f"est_sd_{state}"]
        ax.plot(meas_t, meas_error, ".", color="0.6", markersize=2, label=meas_label)
        ax.fill_between(t, -2.0 * sd, 2.0 * sd, color="C1", alpha=0.25, label="EKF ±2σ")
        ax.plot(t, est_error, color="C0", linewidth=1.0, label="EKF")
        rms_est = float(np.sqrt(np.nanmean(est_error ** 2)))
        rms_meas = float(np.sqrt(np.nanmean(meas_error ** 2))) if len(meas_error) else math.nan
        ax.set_title(f"{symbol} error: EKF rms {rms_est:.3g}, measurement rms {rms_meas:.3g} {unit}", fontsize=9)
        ax.set_ylabel(f"{symbol} − true [{unit}]")
        finite = np.abs(meas_error[np.isfinite(meas_error)])
        if len(finite):
            limit = 1.2 * max(float(np.percentile(finite, 99)), float(np.nanmax(np.abs(est_error))))
            if limit > 0.0:
                ax.set_ylim(-limit, limit)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    ax = axes.flat[6]
    low, high = nees_band(dof=NEES_DOF, samples=1)
    ax.semilogy(t, c["nees"], color="C0", linewidth=0.8, label="NEES")
    ax.axhline(low, color="C3", linestyle="--", linewidth=0.8, label="95 % band")
    ax.axhline(high, color="C3", linestyle="--", linewidth=0.8)
    ax.axhline(NEES_DOF, color="k", linewidth=0.6, label=f"{NEES_DOF} (dof)")
    ax.set_title(f"NEES over x, y, ψ, vx, vy, r: mean {np.nanmean(c['nees']):.2f}", fontsize=9)
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax = axes.flat[7]
    for name, label, color in (("yaw_rate_bias_radps", "gyro bias [rad/s]", "C0"),
                               ("ax_bias_mps2", "ax bias [m/s²]", "C1"), ("ay_bias_mps2", "ay bias [m/s²]", "C2")):
        ax.plot(t, c[f"est_{name}"], color=color, linewidth=1.0, label=f"{label} EKF")
        ax.plot(t, c[f"true_{name}"], color=color, linestyle=":", linewidth=1.0, label="true")
    ax.set_title("IMU biases: estimated (solid) and true (dotted)", fontsize=9)
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=3)
    fig.suptitle(f"{tag}: EKF and measurements against the truth", fontsize=10)
    save_figure_atomic(fig, path, dpi=100)
    return path
