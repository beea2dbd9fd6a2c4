"""Headless MP4 video: frame count = simulated time x fps, frames not blank, both plants."""

from __future__ import annotations

import numpy as np
import pytest

from mpc.params import load_vehicle_params
from rcvsim.inputs.scenario import load_scenario
from rcvsim.loop.controllers import make_controller
from rcvsim.loop.runner import run_closed_loop
from rcvsim.loop.world import make_path, make_road
from rcvsim.pipeline.session import simulate
from rcvsim.review.video import VideoError, VideoRecorder, VideoUnavailable

imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
TS_S = 0.03


def _frames(path, *, width: int, height: int) -> np.ndarray:
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    assert tuple(meta["size"]) == (width, height)
    return np.stack([np.frombuffer(f, np.uint8).reshape(height, width, 3) for f in reader])


def _world(name: str, overrides: list[str]):
    scenario = load_scenario(name, overrides=overrides)
    params = load_vehicle_params()
    path = make_path(scenario, params)
    return scenario, params, path, make_road(scenario, path)


def _recorder(tmp_path, road, params, **kwargs) -> VideoRecorder:
    try:
        return VideoRecorder(road=road, params=params, path=tmp_path / "run.mp4", ts_s=TS_S, **kwargs)
    except VideoUnavailable as exc:     # a machine without EGL/OSMesa: nothing to test here
        pytest.skip(str(exc))


def test_bicycle_video_frame_count_and_content(tmp_path):
    # 6 s with a 10 m lead-in: the car turns, so the picture changes along the run.
    scenario, params, _, road = _world("uturn", ["duration_s=6", "path.uturn.lead_in_m=10"])
    width, height, fps = 320, 240, 30
    video = _recorder(tmp_path, road, params, width_px=width, height_px=height, fps=fps, top_view=True)
    result = simulate(scenario=scenario, controller="dynamic-4ws", plant="bicycle", observers=[video])
    path = video.finish(trace=result.trace, metrics=result.metrics)
    assert path == tmp_path / "run.mp4" and not list(tmp_path.glob(".*partial*"))
    simulated_s = len(result.trace) * TS_S
    assert simulated_s == pytest.approx(6.0)
    n_frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(path))
    assert n_frames == round(simulated_s * fps) == video.frames_written
    assert seconds == pytest.approx(simulated_s, abs=1.0 / fps)
    frames = _frames(path, width=width, height=height).astype(float)
    assert len(frames) == n_frames
    # Not blank: a single-colour frame has std 0; road, car and sky give tens of grey levels.
    assert frames.reshape(n_frames, -1).std(axis=1).min() > 20.0
    # The overlay box (top-left) holds white text on a dark box in every frame.
    overlay = frames[:, 6:40, 8:100]
    assert (overlay.max(axis=(1, 2, 3)) > 200).all()
    # The top-view inset (top-right) and the chase view change as the car turns.
    assert np.abs(frames[-1] - frames[0]).mean() > 5.0


def test_mujoco_plant_video(tmp_path):
    mujoco_plant = pytest.importorskip("rcvsim.plants.mujoco.plant")
    scenario, params, path, road = _world("uturn", ["duration_s=1.2"])
    width, height, fps = 320, 240, 25
    video = _recorder(tmp_path, road, params, width_px=width, height_px=height, fps=fps)
    plant = mujoco_plant.MujocoPlant(road=road, params=params)
    controller = make_controller("dynamic-4ws", scenario=scenario, params=params, path=path)
    try:
        result = run_closed_loop(scenario=scenario, controller=controller, plant=plant, road=road,
                                 params=params, observers=(video,))
    finally:
        plant.close()
    out = video.finish(trace=result.trace, metrics=result.metrics)
    n_frames, _ = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert n_frames == round(len(result.trace) * TS_S * fps) == 30
    frames = _frames(out, width=width, height=height).astype(float)
    assert frames.reshape(n_frames, -1).std(axis=1).min() > 20.0


def test_no_opengl_platform_is_a_clear_error(tmp_path, monkeypatch):
    scenario, params, _, road = _world("uturn", [])
    monkeypatch.setenv("MUJOCO_GL", "nonesuch")
    with pytest.raises(VideoUnavailable, match=r"^video: MUJOCO_GL='nonesuch' is not a headless platform; "
                                                r"use egl or osmesa$"):
        VideoRecorder(road=road, params=params, path=tmp_path / "run.mp4", ts_s=TS_S)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"width_px": 641}, r"^width_px: must be even \(H\.264 yuv420p\), got 641$"),
    ({"height_px": 8}, r"^height_px: must be an integer in \[16, 4096\], got 8$"),
    ({"fps": 0}, r"^fps: must be a number in \[1, 240\], got 0$"),
    ({"ts_s": -1.0}, r"^ts_s: must be a control period in \(0, 1\] s, got -1\.0$"),
    ({"path": "run.avi"}, r"^path: must end in \.mp4, got 'run\.avi'$"),
])
def test_bad_arguments(tmp_path, kwargs, message):
    _, params, _, road = _world("uturn", [])
    arguments = {"road": road, "params": params, "path": tmp_path / "run.mp4", "ts_s": TS_S} | kwargs
    with pytest.raises(VideoError, match=message):
        VideoRecorder(**arguments)


def test_a_plain_run_imports_no_rendering_or_recording(tmp_path):
    """Video and Rerun cost nothing unless asked for: a plain run never imports them."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "import rcvsim.cli\n"
        "from rcvsim.inputs.scenario import load_scenario\n"
        "from rcvsim.pipeline.session import simulate\n"
        "simulate(scenario=load_scenario('uturn', overrides=['duration_s=0.3']), controller='dynamic-4ws',"
        " plant='bicycle')\n"
        "heavy = ['rcvsim.review.video', 'rcvsim.review.recording', 'rerun', 'imageio_ffmpeg', 'mujoco.egl']\n"
        "print(','.join(m for m in heavy if m in sys.modules))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-800:]
    assert done.stdout.strip() == ""
