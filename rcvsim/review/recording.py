"""Rerun recording of a run (rerun-sdk 0.41): a StepObserver that writes an .rrd ready to read.

Entities (one timeline, `sim_time`, simulated seconds from the first control step):
  world                              ViewCoordinates RIGHT_HAND_Z_UP (static)
  world/road                         Mesh3D of the road surface (static)
  world/reference_path               LineStrips3D of the centre line (static)
  world/car/chassis                  Transform3D per step; .../<part> Mesh3D (static)
  world/car/wheel_<FL|FR|RL|RR>      Transform3D per step (steered; spinning on MuJoCo); mesh children
  world/trail                        LineStrips3D of the driven CoG path so far
  world/mpc/prediction               LineStrips3D of the MPC's predicted X, Y at each step
  world/mpc/reference                Points3D of the reference points tracked at each step
  plots/<group>/<series>             Scalars, sent in bulk by `finish` with send_columns
With an estimator (`estimation=True`, rcvsim.estimation), `finish` adds from the trace:
  world/estimate/position            Points3D of the EKF's X, Y (every _ESTIMATE_EVERY_STEPS steps)
  world/estimate/covariance          LineStrips3D: the 95 % ellipse of X, Y, magnified ELLIPSE_MAGNIFICATION x
  world/gnss/fix                     Points3D of the GNSS fix delivered at that step
  plots/estimation/<state>/<series>  true, estimate, measured (and ±2 sigma) of x, y, psi, vx, vy, r
  plots/estimation/nees/<series>     NEES and its 95 % per-step band
  info/scenario, info/metrics        TextDocument (static)

The recording stream is an explicit rr.RecordingStream (never the global one). The file is
written under a temporary name next to `path` and renamed by `finish`, so a reader never sees a
half-written .rrd.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path as FilePath

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from mpc.params import VehicleParams
from rcvsim.loop.trace import COLUMNS, Trace
from rcvsim.review.car_geometry import (
    CORNERS,
    CarGeometry,
    car_geometry,
    chassis_pose_on_surface,
    poses_from_mujoco,
    poses_from_state,
)
from rcvsim.review.partial_file import PartialFile
from rcvsim.util.errors import InputError

APPLICATION_ID = "rcvsim"
TIMELINE = "sim_time"
LINE_LIFT_M = 0.05          # lines drawn this far above the road so the mesh does not hide them
_REFERENCE_PATH_STEP_M = 0.25
_TRAIL_EVERY_STEPS = 3      # the trail is re-logged every few steps (a growing strip every step is O(n²))
_TRAIL_MAX_POINTS = 600
SOLVER_STATUS_CODES = {"solved": 0, "solved_inaccurate": 1, "max_iterations": 2, "infeasible": 3,
                       "numerical_error": 4, "no_qp": 5, "non_finite": 6, "backend_error": 7, "stopping": 8}
UNKNOWN_STATUS_CODE = 9
VY_DOT_LABEL = "v̇y (thesis 'ay')"
FLUSH_TIMEOUT_S = 10.0
_ESTIMATE_EVERY_STEPS = 3
# A centimetre ellipse is invisible beside a car: drawn this many times its size (say so in the name).
ELLIPSE_MAGNIFICATION = 20.0
_ELLIPSE_POINTS = 48
CHI2_2DOF_95 = 5.991464547107979   # the 95 % quantile of chi-square with 2 dof: the ellipse's size
ESTIMATED_STATES = (("x_m", "X [m]"), ("y_m", "Y [m]"), ("yaw_rad", "ψ [rad]"), ("vx_mps", "vx [m/s]"),
                    ("vy_mps", "vy [m/s]"), ("yaw_rate_radps", "r [rad/s]"))


class RecordingError(InputError):
    """Bad argument for a RerunRecorder; the message names the argument."""


# entity path -> (trace column, display name); the time series `finish` sends.
TRACE_SERIES: dict[str, tuple[str, str]] = {
    "plots/deviation/epsilon": ("deviation_m", "ε [m]"),
    "plots/lateral_acceleration/ay_true": ("ay_mps2", "ay (true) [m/s²]"),
    "plots/lateral_acceleration/vy_dot": ("vy_dot_mps2", f"{VY_DOT_LABEL} [m/s²]"),
    "plots/steering/front": ("applied_steer_front_rad", "δf [rad]"),
    "plots/steering/front_ref": ("ref_steer_front_rad", "δf ref [rad]"),
    "plots/steering/rear": ("applied_steer_rear_rad", "δr [rad]"),
    "plots/steering/rear_ref": ("ref_steer_rear_rad", "δr ref [rad]"),
    "plots/ax/command": ("cmd_ax_mps2", "ax commanded [m/s²]"),
    "plots/speed/vx": ("vx_mps", "vx [m/s]"),
    "plots/speed/vx_ref": ("ref_vx_mps", "vx ref [m/s]"),
    "plots/road_feel/grade": ("grade_rad", "grade felt [rad]"),
    "plots/road_feel/bank": ("bank_rad", "bank felt [rad]"),
    "plots/tyre_saturation/count": ("saturated_wheels", "saturated wheels"),
    "plots/solver/solve_time_ms": ("solve_time_ms", "QP solve [ms]"),
    "plots/solver/step_time_ms": ("step_time_ms", "controller step [ms]"),
    "plots/solver/fallback": ("fallback", "fallback plan used"),
}
if "ref_ax_mps2" in COLUMNS:     # recorded only by traces that carry the reference input ax_r
    TRACE_SERIES["plots/ax/reference"] = ("ref_ax_mps2", "ax ref [m/s²]")
JERK_SERIES = "plots/lateral_jerk/jerk"
STATUS_SERIES = "plots/solver/status"
SATURATION_PREFIX = "plots/tyre_saturation/"


def series_paths(wheel_names: tuple[str, ...] = ()) -> list[str]:
    """Every time-series entity `finish` writes for a trace with these wheel names."""
    return (list(TRACE_SERIES) + [JERK_SERIES, STATUS_SERIES]
            + [f"{SATURATION_PREFIX}{name}" for name in wheel_names])


def estimation_series_paths() -> list[str]:
    """The time-series entities `finish` adds for an estimator's trace."""
    out = []
    for state, _ in ESTIMATED_STATES:
        out += [f"plots/estimation/{state}/{series}" for series in ("true", "estimate", "measured", "low", "high")]
    return out + ["plots/estimation/nees/nees", "plots/estimation/nees/band_low", "plots/estimation/nees/band_high"]


def covariance_ellipse_xy(*, centre_xy: tuple[float, float], sd_x: float, sd_y: float, corr_xy: float,
                          scale: float, points: int = _ELLIPSE_POINTS) -> np.ndarray:
    """(points + 1, 2) closed outline of {p : p' P^-1 p = scale^2} around centre_xy, P from the
    standard deviations and correlation of X and Y."""
    cov = np.array([[sd_x * sd_x, corr_xy * sd_x * sd_y], [corr_xy * sd_x * sd_y, sd_y * sd_y]])
    values, vectors = np.linalg.eigh(cov)
    angle = np.linspace(0.0, 2.0 * math.pi, points + 1)
    circle = np.stack([np.cos(angle), np.sin(angle)])
    outline = vectors @ (scale * np.sqrt(np.clip(values, 0.0, None))[:, None] * circle)
    return outline.T + np.asarray(centre_xy, dtype=float)


class RerunRecorder:
    """A RunRecorder writing a Rerun recording: `finish(trace=, metrics=)` after the run.

    road: rcvsim.road.Road; params: the vehicle (sizes the car when the MuJoCo model is not
    available); path: .rrd file to write; connect: gRPC URL of a running viewer
    (e.g. "rerun+http://127.0.0.1:9876/proxy"); at least one of the two. scenario_text: shown
    as a text panel (e.g. the scenario YAML). labels: the caller's names for `path` and
    `connect` in error messages (the command line's flags, {"path": "--rerun"}); default the
    argument names.
    """

    def __init__(self, *, road, params: VehicleParams, path: FilePath | None = None,
                 connect: str | None = None, scenario_text: str, estimation: bool = False,
                 labels: Mapping[str, str] | None = None) -> None:
        name = dict(labels or {})
        path_name, connect_name = name.get("path", "path"), name.get("connect", "connect")
        if path is None and connect is None:
            raise RecordingError("path/connect: give an .rrd path, a viewer address, or both")
        if connect is not None and (not isinstance(connect, str) or not connect.strip()):
            raise RecordingError(f"{connect_name}: expected a viewer URL such as "
                                 f"rerun+http://127.0.0.1:9876/proxy, got {connect!r}")
        self._path = FilePath(path) if path is not None else None
        self._connect = connect
        self.warnings: list[str] = []      # one-line messages for the user (e.g. viewer unreachable)
        if self._path is not None:
            if self._path.suffix != ".rrd":
                raise RecordingError(f"{path_name}: must end in .rrd, got {str(self._path)!r}")
            if not self._path.parent.is_dir():
                raise RecordingError(f"{path_name}: directory {str(self._path.parent)!r} does not exist")
        self._road = road
        self._estimation = estimation
        self._geometry: CarGeometry = car_geometry(params)
        self._wheel_radius_m = params.wheel_radius_m
        self._rec = rr.RecordingStream(APPLICATION_ID, make_default=False, make_thread_default=False)
        blueprint = self._blueprint()
        sinks = []
        self._output = PartialFile(path=self._path, partial=None)
        if self._path is not None:
            self._output.partial = self._path.with_name(f".{self._path.name}.partial")
            sinks.append(rr.FileSink(str(self._output.partial)))
        if connect is not None:
            try:
                sinks.append(rr.GrpcSink(connect))
            except RuntimeError as exc:   # rerun rejects a malformed address here
                raise RecordingError(f"{connect_name}: {exc}") from None
        self._rec.set_sinks(*sinks, default_blueprint=blueprint)
        self._t0: float | None = None
        self._trail: list[np.ndarray] = []
        self._spin_rad = 0.0
        self._last_t = 0.0
        self._log_static(scenario_text)

    @property
    def recording(self) -> rr.RecordingStream:
        return self._rec

    # ---- StepObserver ----------------------------------------------------------------------

    def on_step(self, *, index: int, observation, step, plant) -> None:
        if self._t0 is None:
            self._t0 = observation.time_s
        t = observation.time_s - self._t0
        rec = self._rec
        rec.set_time(TIMELINE, duration=t)
        state = observation.state
        if hasattr(plant, "model") and hasattr(plant, "data"):
            pose = poses_from_mujoco(plant.model, plant.data)
        else:
            self._spin_rad += state.vx_mps * (t - self._last_t) / self._wheel_radius_m
            chassis = chassis_pose_on_surface(x_m=state.x_m, y_m=state.y_m, yaw_rad=state.yaw_rad,
                                              surface=self._road.surface, cog_height_m=self._geometry.cog_height_m)
            pose = poses_from_state(self._geometry, chassis=chassis,
                                    steer_front_rad=observation.applied.steer_front_rad,
                                    steer_rear_rad=observation.applied.steer_rear_rad, spin_rad=self._spin_rad)
        self._last_t = t
        rec.log("world/car/chassis", _transform(pose.chassis))
        for corner in CORNERS:
            rec.log(f"world/car/wheel_{corner}", _transform(pose.wheels[corner]))
        rec.log("world/mpc/prediction",
                rr.LineStrips3D([self._lift(_xy(step.predicted_states, step.state_names))],
                                colors=[[230, 60, 40]], radii=[0.06]))
        rec.log("world/mpc/reference",
                rr.Points3D(self._lift(_xy(step.reference_states, step.state_names)),
                            colors=[[40, 200, 60]], radii=[0.08]))
        self._trail.append(np.array([state.x_m, state.y_m]))
        if index % _TRAIL_EVERY_STEPS == 0:
            self._log_trail()

    # ---- end of run ------------------------------------------------------------------------

    def finish(self, *, trace: Trace, metrics: dict) -> FilePath | None:
        """Send every time series and the metrics, close the sinks, move the .rrd in place."""
        self._output.end_finish(error=RecordingError)
        rec = self._rec
        if self._trail:
            rec.set_time(TIMELINE, duration=self._last_t)
            self._log_trail()
        t = trace.column("time_s") if len(trace) else np.zeros(0)
        for entity, (column, label) in TRACE_SERIES.items():
            self._send(entity, t, trace.column(column) if len(trace) else np.zeros(0), label)
        ay = trace.column("ay_mps2") if len(trace) else np.zeros(0)
        if len(t) > 1:
            self._send(JERK_SERIES, t[1:], np.diff(ay) / np.diff(t), "lateral jerk [m/s³]")
        else:
            self._send(JERK_SERIES, t[:0], t[:0], "lateral jerk [m/s³]")
        status = trace.column("solver_status") if len(trace) else np.zeros(0, dtype=object)
        codes = np.array([SOLVER_STATUS_CODES.get(str(s), UNKNOWN_STATUS_CODE) for s in status], dtype=float)
        self._send(STATUS_SERIES, t, codes,
                   "solver status (" + ", ".join(f"{c} {n}" for n, c in SOLVER_STATUS_CODES.items()) + ")")
        if trace.wheel_rows and trace.wheel_names:
            wheels = np.array(trace.wheel_rows)      # (steps, n_wheels, 4); column 3 = saturated flag
            for i, name in enumerate(trace.wheel_names):
                self._send(f"{SATURATION_PREFIX}{name}", t[:len(wheels)], wheels[:, i, 3], f"{name} saturated")
        if self._estimation and len(trace) and "est_x_m" in trace.columns:
            self._log_estimation(trace)
        rec.log("info/metrics", rr.TextDocument(_metrics_markdown(metrics), media_type=rr.MediaType.MARKDOWN),
                static=True)
        # A viewer that is not (or no longer) listening must not hang the run's end, nor cost
        # the .rrd: the failure becomes a warning and the file sink is still closed and moved.
        try:
            rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
        except RuntimeError as exc:
            self.warnings.append(f"rerun: viewer at {self._connect} did not receive the whole recording "
                                 f"within {FLUSH_TIMEOUT_S:g} s ({exc})")
        rec.disconnect()
        return self._output.publish()

    def abort(self) -> None:
        """Stop recording and remove the partial file (the run failed before `finish`)."""
        if not self._output.end_abort():
            return
        self._rec.disconnect()
        self._output.discard()

    # ---- helpers ---------------------------------------------------------------------------

    def _lift(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) world X, Y -> (N, 3) on the road surface, lifted by LINE_LIFT_M."""
        if len(xy) == 0:
            return np.zeros((0, 3))
        z = np.asarray(self._road.surface.height_m(xy[:, 0], xy[:, 1]), dtype=float) + LINE_LIFT_M
        return np.column_stack([xy, z])

    def _log_trail(self) -> None:
        points = np.array(self._trail)
        if len(points) > _TRAIL_MAX_POINTS:
            stride = int(math.ceil(len(points) / _TRAIL_MAX_POINTS))
            points = np.vstack([points[::stride], points[-1:]])
        self._rec.log("world/trail", rr.LineStrips3D([self._lift(points)], colors=[[30, 110, 230]], radii=[0.05]))

    def _log_estimation(self, trace: Trace) -> None:
        """The estimate on the map (point, magnified 95 % ellipse, GNSS fixes) and against the
        truth and the measurement over time."""
        rec = self._rec
        c = trace.arrays()
        t = c["time_s"] - c["time_s"][0]
        scale = math.sqrt(CHI2_2DOF_95) * ELLIPSE_MAGNIFICATION
        fixes = np.flatnonzero(np.isfinite(c["gnss_x_m"]))
        for k in range(0, len(t), _ESTIMATE_EVERY_STEPS):
            rec.set_time(TIMELINE, duration=float(t[k]))
            centre = (float(c["est_x_m"][k]), float(c["est_y_m"][k]))
            rec.log("world/estimate/position", rr.Points3D(self._lift(np.array([centre])), colors=[[250, 170, 20]],
                                                           radii=[0.12]))
            outline = covariance_ellipse_xy(centre_xy=centre, sd_x=float(c["est_sd_x_m"][k]),
                                            sd_y=float(c["est_sd_y_m"][k]), corr_xy=float(c["est_corr_xy"][k]),
                                            scale=scale)
            rec.log("world/estimate/covariance",
                    rr.LineStrips3D([self._lift(outline)], colors=[[250, 170, 20]], radii=[0.03],
                                    labels=[f"95 % ellipse x{ELLIPSE_MAGNIFICATION:g}"]))
        for k in fixes:
            rec.set_time(TIMELINE, duration=float(t[k]))
            rec.log("world/gnss/fix", rr.Points3D(self._lift(np.array([[c["gnss_x_m"][k], c["gnss_y_m"][k]]])),
                                                  colors=[[200, 40, 200]], radii=[0.1]))
        for state, label in ESTIMATED_STATES:
            root = f"plots/estimation/{state}"
            est, sd = c[f"est_{state}"], c[f"est_sd_{state}"]
            self._send(f"{root}/true", t, c[state], f"{label} true")
            self._send(f"{root}/estimate", t, est, f"{label} EKF")
            self._send(f"{root}/measured", t, c[f"meas_{state}"], f"{label} measured")
            self._send(f"{root}/low", t, est - 2.0 * sd, f"{label} EKF - 2σ")
            self._send(f"{root}/high", t, est + 2.0 * sd, f"{label} EKF + 2σ")
        from rcvsim.estimation.consistency import NEES_DOF, nees_band

        low, high = nees_band(dof=NEES_DOF, samples=1)
        self._send("plots/estimation/nees/nees", t, c["nees"], f"NEES ({NEES_DOF} dof)")
        self._send("plots/estimation/nees/band_low", t, np.full(len(t), low), "95 % band, low")
        self._send("plots/estimation/nees/band_high", t, np.full(len(t), high), "95 % band, high")

    def _send(self, entity: str, t: np.ndarray, values: np.ndarray, label: str) -> None:
        values = np.asarray(values, dtype=float)
        keep = np.isfinite(values)
        self._rec.log(entity, rr.SeriesLines(names=[label]), static=True)
        self._rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=t[keep])],
                               columns=rr.Scalars.columns(scalars=values[keep]))

    def _log_static(self, scenario_text: str) -> None:
        rec = self._rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        from rcvsim.road.mesh import build_road_mesh

        mesh = build_road_mesh(self._road)
        rec.log("world/road", rr.Mesh3D(vertex_positions=np.asarray(mesh.vertices, dtype=np.float32),
                                        triangle_indices=np.asarray(mesh.faces, dtype=np.uint32),
                                        vertex_colors=np.asarray(mesh.visual.vertex_colors, dtype=np.uint8)),
                static=True)
        path = self._road.centreline
        spacing = path.length_m / max(1, path.num_points - 1)
        stride = max(1, int(round(_REFERENCE_PATH_STEP_M / max(spacing, 1e-9))))
        xy = np.vstack([path.points_xy[::stride], path.points_xy[-1:]])
        rec.log("world/reference_path", rr.LineStrips3D([self._lift(xy)], colors=[[20, 20, 20]], radii=[0.04]),
                static=True)
        geometry = self._geometry
        for part in geometry.chassis_parts:
            rec.log(f"world/car/chassis/{part.name}", _mesh(part), static=True)
        for corner in CORNERS:
            for part in geometry.wheel_parts[corner]:
                rec.log(f"world/car/wheel_{corner}/{part.name}", _mesh(part), static=True)
        rec.log("info/scenario", rr.TextDocument(scenario_text, media_type=rr.MediaType.TEXT), static=True)

    def _blueprint(self) -> rrb.Blueprint:
        xy = self._road.centreline.points_xy
        low, high = xy.min(axis=0), xy.max(axis=0)
        centre = 0.5 * (low + high)
        span = float(max(high - low)) + 20.0
        centre_z = float(np.asarray(self._road.surface.height_m(np.array(centre[0]), np.array(centre[1]))))
        top = rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital,
                                position=[float(centre[0]), float(centre[1]), centre_z + 1.2 * span],
                                look_target=[float(centre[0]), float(centre[1]), centre_z], eye_up=[0.0, 1.0, 0.0])
        # Chase: start 12 m behind and 5 m above the path's start, then follow the chassis.
        start = self._road.centreline.points_xy[0]
        heading = float(self._road.centreline.heading_rad[0])
        start_z = float(np.asarray(self._road.surface.height_m(np.array(start[0]), np.array(start[1]))))
        chase = rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital, tracking_entity="world/car/chassis",
            position=[float(start[0]) - 12.0 * math.cos(heading), float(start[1]) - 12.0 * math.sin(heading),
                      start_z + 5.0],
            look_target=[float(start[0]), float(start[1]), start_z + 0.5], eye_up=[0.0, 0.0, 1.0])
        plots = [
            rrb.TimeSeriesView(origin="plots/deviation", name="ε"),
            rrb.TimeSeriesView(origin="plots/lateral_acceleration", name="ay (true) and v̇y (thesis 'ay')"),
            rrb.TimeSeriesView(origin="plots/lateral_jerk", name="lateral jerk"),
            rrb.TimeSeriesView(origin="plots/steering", name="δf, δr and references"),
            rrb.TimeSeriesView(origin="plots/ax", name="ax"),
            rrb.TimeSeriesView(origin="plots/speed", name="vx and reference"),
            rrb.TimeSeriesView(origin="plots/road_feel", name="grade and bank felt"),
            rrb.TimeSeriesView(origin="plots/tyre_saturation", name="tyre saturation"),
            rrb.TimeSeriesView(origin="plots/solver", name="solver: time, status"),
        ]
        if self._estimation:
            plots += [rrb.TimeSeriesView(origin=f"plots/estimation/{state}", name=f"EKF: {label}")
                      for state, label in ESTIMATED_STATES]
            plots.append(rrb.TimeSeriesView(origin="plots/estimation/nees", name="EKF: NEES"))
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Vertical(
                    rrb.Spatial3DView(origin="world", name="3D (follows the car)", eye_controls=chase),
                    rrb.Spatial3DView(origin="world", name="Top view", eye_controls=top),
                ),
                rrb.Vertical(
                    rrb.Grid(*plots),
                    rrb.Tabs(rrb.TextDocumentView(origin="info/metrics", name="metrics"),
                             rrb.TextDocumentView(origin="info/scenario", name="scenario")),
                    row_shares=[3, 1],
                ),
                column_shares=[1, 1],
            ),
            collapse_panels=True,
        )


def _transform(pose) -> rr.Transform3D:
    return rr.Transform3D(translation=pose.position_m, mat3x3=pose.rotation)


def _mesh(part) -> rr.Mesh3D:
    return rr.Mesh3D(vertex_positions=part.vertices_m.astype(np.float32), triangle_indices=part.faces,
                     vertex_colors=np.tile(part.rgba, (len(part.vertices_m), 1)))


def _xy(states: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    """(N, 2) X, Y columns of an (N, n_states) state array named by `names`; empty if absent."""
    states = np.asarray(states)
    if states.size == 0 or "x_m" not in names or "y_m" not in names:
        return np.zeros((0, 2))
    return states[:, [names.index("x_m"), names.index("y_m")]].astype(float)


def _metrics_markdown(metrics: dict) -> str:
    lines = ["# Final metrics", "", "| key | value |", "| --- | --- |"]
    for key, value in metrics.items():
        text = json.dumps(value) if isinstance(value, (dict, list)) else str(value)
        lines.append(f"| {key} | {text} |")
    return "\n".join(lines) + "\n"
