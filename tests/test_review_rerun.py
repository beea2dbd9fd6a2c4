"""Rerun recording: write an .rrd from a short bicycle run, read it back with rerun's RrdReader."""

from __future__ import annotations

import math
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from mpc.params import load_vehicle_params
from rcvsim.inputs.scenario import load_scenario
from rcvsim.loop.world import make_path, make_road
from rcvsim.pipeline.session import simulate
from rcvsim.review.recording import RecordingError, RerunRecorder, series_paths
from rcvsim.road.mesh import build_road_mesh

rerun_chunk = pytest.importorskip("rerun.chunk")
# Short lead-in so the 6 s run turns: yaw and steering are then non-zero and checkable.
OVERRIDES = ["duration_s=6", "path.uturn.lead_in_m=10"]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    scenario = load_scenario("uturn", overrides=OVERRIDES)
    params = load_vehicle_params()
    road = make_road(scenario, make_path(scenario, params))
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    recorder = RerunRecorder(road=road, params=params, path=path, scenario_text="name: uturn\n")
    result = simulate(scenario=scenario, controller="dynamic-4ws", plant="bicycle", observers=[recorder])
    written = recorder.finish(trace=result.trace, metrics=result.metrics)
    return {"path": written, "trace": result.trace, "road": road, "chunks": _read(written)}


def _read(path: Path) -> dict[str, list]:
    """entity path -> list of (is_static, record batch) of the recording store."""
    chunks = defaultdict(list)
    for chunk in rerun_chunk.RrdReader(str(path)).stream():
        chunks[chunk.entity_path].append((chunk.is_static, chunk.to_record_batch()))
    return chunks


def _column(chunks, entity: str, component: str) -> tuple[np.ndarray, list]:
    """(sim_time s (N,), values (N)) of a temporal component, sorted by time."""
    times, values = [], []
    for static, batch in chunks[entity]:
        if static or component not in batch.schema.names:
            continue
        times.extend((batch.column("sim_time").cast(pa.int64()).to_numpy() * 1e-9).tolist())
        values.extend(batch.column(component).to_pylist())
    order = np.argsort(times, kind="stable")
    return np.array(times)[order], [values[i] for i in order]


def _static(chunks, entity: str, component: str):
    for static, batch in chunks[entity]:
        if static and component in batch.schema.names:
            return batch.column(component).to_pylist()[0]
    raise AssertionError(f"{entity}: no static {component}")


def test_file_written_atomically_and_verified(recorded):
    path = recorded["path"]
    assert path.name == "run.rrd" and path.stat().st_size > 10_000
    assert not list(path.parent.glob(".*partial*"))
    rerun_exe = Path(sys.executable).with_name("rerun")
    if rerun_exe.exists():
        done = subprocess.run([str(rerun_exe), "rrd", "verify", str(path)], capture_output=True, text=True,
                              timeout=60)
        assert done.returncode == 0, done.stderr[-500:]


def test_has_blueprint_and_texts(recorded):
    reader = rerun_chunk.RrdReader(str(recorded["path"]))
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    views = {}
    for chunk in reader.stream(store=reader.blueprints()[0]):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in batch.schema.names:
            views[batch.column("ViewBlueprint:display_name").to_pylist()[0][0]] = \
                batch.column("ViewBlueprint:space_origin").to_pylist()[0][0]
    assert views["3D (follows the car)"] == "world" and views["Top view"] == "world"
    plotted = {origin for origin in views.values() if origin.startswith("plots/")}
    assert plotted == {"/".join(e.split("/")[:2]) for e in series_paths(("FL",))}   # every series has a plot
    assert views["metrics"] == "info/metrics" and views["scenario"] == "info/scenario"
    chunks = recorded["chunks"]
    assert _static(chunks, "/info/scenario", "TextDocument:text") == ["name: uturn\n"]
    assert "| max_deviation_m |" in _static(chunks, "/info/metrics", "TextDocument:text")[0]


def test_road_mesh_and_reference_path(recorded):
    chunks = recorded["chunks"]
    vertices = np.array(_static(chunks, "/world/road", "Mesh3D:vertex_positions"))
    expected = build_road_mesh(recorded["road"]).vertices
    assert vertices.shape == expected.shape
    np.testing.assert_allclose(vertices, expected, atol=1e-3)      # float32 storage
    strip = np.array(_static(chunks, "/world/reference_path", "LineStrips3D:strips")[0])
    centre = recorded["road"].centreline.points_xy
    np.testing.assert_allclose(strip[0, :2], centre[0], atol=1e-4)
    np.testing.assert_allclose(strip[-1, :2], centre[-1], atol=1e-4)
    assert len(_static(chunks, "/world/car/chassis/shell_visual", "Mesh3D:vertex_positions")) > 0


def test_car_transforms_over_the_whole_run(recorded):
    trace, chunks = recorded["trace"], recorded["chunks"]
    t = trace.column("time_s")
    times, translations = _column(chunks, "/world/car/chassis", "Transform3D:translation")
    np.testing.assert_allclose(times, t, atol=1e-6)
    xyz = np.array([v[0] for v in translations])
    np.testing.assert_allclose(xyz[:, 0], trace.column("x_m"), atol=1e-3)
    np.testing.assert_allclose(xyz[:, 1], trace.column("y_m"), atol=1e-3)
    params = load_vehicle_params()
    np.testing.assert_allclose(xyz[:, 2], params.cog_height_m, atol=1e-3)   # level road
    _, mats = _column(chunks, "/world/car/chassis", "Transform3D:mat3x3")
    # Rerun stores mat3x3 column-major: numbers 0-2 are the body x axis, 3-5 the y axis.
    yaw = np.array([math.atan2(m[0][1], m[0][0]) for m in mats])
    assert np.max(np.abs(trace.column("yaw_rad"))) > 0.5
    np.testing.assert_allclose(yaw, trace.column("yaw_rad"), atol=1e-4)
    _, front_mats = _column(chunks, "/world/car/wheel_FL", "Transform3D:mat3x3")
    # The wheel spins about its y axis, so its heading is read from that axis: (-sin a, cos a, 0).
    front_yaw = np.array([math.atan2(-m[0][3], m[0][4]) for m in front_mats])
    steer = trace.column("applied_steer_front_rad")
    assert np.max(np.abs(steer)) > 0.05
    np.testing.assert_allclose(front_yaw - yaw, steer, atol=1e-4)
    for corner in ("FL", "FR", "RL", "RR"):
        wt, wheel = _column(chunks, f"/world/car/wheel_{corner}", "Transform3D:translation")
        assert len(wt) == len(t)
        offset = np.array([v[0] for v in wheel]) - xyz
        # Wheel centres sit half a track to the side and lf or lr along the car.
        distance = np.linalg.norm(offset[:, :2], axis=1)
        along = params.lf_m if corner[0] == "F" else params.lr_m
        np.testing.assert_allclose(distance, math.hypot(along, 0.5 * params.track_width_m), atol=1e-3)


def test_predictions_and_tracked_references(recorded):
    trace, chunks = recorded["trace"], recorded["chunks"]
    times, strips = _column(chunks, "/world/mpc/prediction", "LineStrips3D:strips")
    assert len(times) == len(trace)
    for k in (0, len(trace) // 2, len(trace) - 1):
        np.testing.assert_allclose(np.array(strips[k][0])[:, :2], trace.predictions[k], atol=1e-3)
    times, points = _column(chunks, "/world/mpc/reference", "Points3D:positions")
    assert len(times) == len(trace)
    np.testing.assert_allclose(np.array(points[-1])[:, :2], trace.references[-1], atol=1e-3)
    times, _ = _column(chunks, "/world/trail", "LineStrips3D:strips")
    assert times[-1] == pytest.approx(trace.column("time_s")[-1], abs=1e-6)


def test_every_time_series(recorded):
    trace, chunks = recorded["trace"], recorded["chunks"]
    t = trace.column("time_s")
    for entity in series_paths(trace.wheel_names):
        times, values = _column(chunks, "/" + entity, "Scalars:scalars")
        expected = len(t) - 1 if entity.endswith("jerk") else len(t)
        if entity.endswith("_ref") and entity.startswith("plots/steering/rear"):
            expected = int(np.isfinite(trace.column("ref_steer_rear_rad")).sum())
        assert len(times) == expected, entity
    _, eps = _column(chunks, "/plots/deviation/epsilon", "Scalars:scalars")
    np.testing.assert_allclose([v[0] for v in eps], trace.column("deviation_m"), rtol=1e-12)
    _, vy_dot = _column(chunks, "/plots/lateral_acceleration/vy_dot", "Scalars:scalars")
    np.testing.assert_allclose([v[0] for v in vy_dot], trace.column("vy_dot_mps2"), rtol=1e-12)
    _, status = _column(chunks, "/plots/solver/status", "Scalars:scalars")
    assert {v[0] for v in status} <= {0.0, 1.0, 2.0, 3.0, 4.0}


def test_bad_arguments(tmp_path):
    scenario = load_scenario("uturn")
    params = load_vehicle_params()
    road = make_road(scenario, make_path(scenario, params))
    with pytest.raises(RecordingError, match=r"^path/connect: give an \.rrd path, a viewer address, or both$"):
        RerunRecorder(road=road, params=params, scenario_text="")
    with pytest.raises(RecordingError, match=r"^path: must end in \.rrd, got '.*run\.txt'$"):
        RerunRecorder(road=road, params=params, path=tmp_path / "run.txt", scenario_text="")
    with pytest.raises(RecordingError, match=r"^path: directory '.*nowhere' does not exist$"):
        RerunRecorder(road=road, params=params, path=tmp_path / "nowhere" / "run.rrd", scenario_text="")


def _free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_streams_to_a_running_viewer(tmp_path, processes_in_group):
    rerun_exe = Path(sys.executable).with_name("rerun")
    if not rerun_exe.exists():
        pytest.skip("no rerun executable next to the Python interpreter")
    port = _free_port()
    # The `rerun` launcher starts the viewer binary as its child; terminating the launcher alone
    # left the viewer running (re-parented to init, listening on its port) after the suite. In a
    # session of its own, the whole group can be ended and checked.
    server = subprocess.Popen([str(rerun_exe), "--serve-grpc", "--port", str(port)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                              start_new_session=True)
    try:
        _wait_listening(port)
        scenario = load_scenario("uturn", overrides=["duration_s=0.6"])
        params = load_vehicle_params()
        road = make_road(scenario, make_path(scenario, params))
        recorder = RerunRecorder(road=road, params=params, path=tmp_path / "run.rrd",
                                 connect=f"rerun+http://127.0.0.1:{port}/proxy", scenario_text="")
        result = simulate(scenario=scenario, controller="dynamic-4ws", plant="bicycle", observers=[recorder])
        assert recorder.finish(trace=result.trace, metrics=result.metrics) == tmp_path / "run.rrd"
        assert recorder.warnings == []
    finally:
        _end_process_group(server, members=lambda: processes_in_group(server.pid))
    assert processes_in_group(server.pid) == []


def _end_process_group(process: subprocess.Popen, *, members, timeout_s: float = 10.0) -> None:
    """SIGTERM the process's group, then SIGKILL what is left; members() lists the group."""
    import os
    import signal
    import time

    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(process.pid, sig)
        except ProcessLookupError:
            break
        deadline = time.monotonic() + timeout_s
        while members() and time.monotonic() < deadline:
            process.poll()
            time.sleep(0.05)
        if not members():
            break
    process.wait(timeout=timeout_s)


def _wait_listening(port: int, *, timeout_s: float = 10.0) -> None:
    import socket
    import time

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.1)
    raise AssertionError(f"rerun gRPC server did not listen on port {port} within {timeout_s} s")


def test_mujoco_plant_recording_uses_the_simulated_bodies(tmp_path):
    mujoco_plant = pytest.importorskip("rcvsim.plants.mujoco.plant")
    from rcvsim.loop.controllers import make_controller
    from rcvsim.loop.runner import run_closed_loop

    scenario = load_scenario("uturn", overrides=["duration_s=0.6"])
    params = load_vehicle_params()
    path = make_path(scenario, params)
    road = make_road(scenario, path)
    recorder = RerunRecorder(road=road, params=params, path=tmp_path / "run.rrd", scenario_text="")
    plant = mujoco_plant.MujocoPlant(road=road, params=params)
    controller = make_controller("dynamic-4ws", scenario=scenario, params=params, path=path)
    try:
        result = run_closed_loop(scenario=scenario, controller=controller, plant=plant, road=road,
                                 params=params, observers=(recorder,))
        final_wheel_z = [pose.position_m[2] for pose in plant.wheel_poses()]
    finally:
        plant.close()
    chunks = _read(recorder.finish(trace=result.trace, metrics=result.metrics))
    trace = result.trace
    times, translations = _column(chunks, "/world/car/chassis", "Transform3D:translation")
    assert len(times) == len(trace)
    xyz = np.array([v[0] for v in translations])
    np.testing.assert_allclose(xyz[:, :2], np.column_stack([trace.column("x_m"), trace.column("y_m")]), atol=1e-3)
    # Sprung chassis on its suspension: near ride height but not pinned to it like the bicycle's.
    np.testing.assert_allclose(xyz[:, 2], params.cog_height_m, atol=0.05)
    _, wheel = _column(chunks, "/world/car/wheel_FL", "Transform3D:translation")
    assert abs(wheel[-1][0][2] - final_wheel_z[0]) < 0.05      # logged before the last advance
    assert trace.wheel_names == ("FL", "FR", "RL", "RR")
    for entity in series_paths(trace.wheel_names):
        times, _ = _column(chunks, "/" + entity, "Scalars:scalars")
        assert len(times) > 0, entity


@pytest.mark.slow
def test_unreachable_viewer_is_a_warning_and_the_file_is_still_written(tmp_path):
    scenario = load_scenario("uturn", overrides=["duration_s=0.3"])
    params = load_vehicle_params()
    road = make_road(scenario, make_path(scenario, params))
    port = _free_port()     # nothing listens there
    recorder = RerunRecorder(road=road, params=params, path=tmp_path / "run.rrd",
                             connect=f"rerun+http://127.0.0.1:{port}/proxy", scenario_text="")
    result = simulate(scenario=scenario, controller="dynamic-4ws", plant="bicycle", observers=[recorder])
    path = recorder.finish(trace=result.trace, metrics=result.metrics)
    assert len(recorder.warnings) == 1
    assert recorder.warnings[0].startswith(f"rerun: viewer at rerun+http://127.0.0.1:{port}/proxy did not receive")
    times, _ = _column(_read(path), "/world/car/chassis", "Transform3D:translation")
    assert len(times) == len(result.trace)


def test_car_pose_on_an_inclined_plane():
    """The bicycle's pose on a 10 % plane: z along the normal, pitch = the grade felt."""
    from rcvsim.review.car_geometry import car_geometry, chassis_pose_on_surface, poses_from_state
    from rcvsim.road.surface import InclinedPlane

    plane = InclinedPlane(grade=0.10, downhill_heading_rad=0.0)
    params = load_vehicle_params()
    pose = chassis_pose_on_surface(x_m=10.0, y_m=2.0, yaw_rad=0.0, surface=plane, cog_height_m=0.45)
    normal = np.array([0.1, 0.0, 1.0]) / math.hypot(0.1, 1.0)
    np.testing.assert_allclose(pose.rotation[:, 2], normal, atol=1e-6)
    np.testing.assert_allclose(pose.rotation.T @ pose.rotation, np.eye(3), atol=1e-12)
    assert math.atan2(-pose.rotation[2, 0], pose.rotation[0, 0]) == pytest.approx(math.atan(0.1))  # nose down
    np.testing.assert_allclose(pose.position_m, [10.0, 2.0, -1.0] + 0.45 * normal, atol=1e-9)
    # Wheel contact points (centre minus radius along the normal) lie on the plane.
    car = poses_from_state(car_geometry(params), chassis=pose, steer_front_rad=0.2, steer_rear_rad=-0.1)
    for wheel in car.wheels.values():
        contact = wheel.position_m - params.wheel_radius_m * normal
        assert contact[2] == pytest.approx(float(plane.height_m(np.array(contact[0]), np.array(contact[1]))), abs=1e-9)


def test_fallback_geometry_matches_the_mjcf_wheel_layout():
    from rcvsim.review import car_geometry as cg

    params = load_vehicle_params()
    mjcf = cg.car_geometry(params)
    assert mjcf.source == "mjcf"
    assert {p.name for p in mjcf.chassis_parts} >= {"shell_visual"}
    fallback = cg._geometry_from_params(params)
    np.testing.assert_allclose(fallback.wheel_centres_m, mjcf.wheel_centres_m, atol=1e-12)
