"""Headless MP4 video of a run, rendered with MuJoCo's OpenGL renderer (a StepObserver).

Both plants are drawn from the same MJCF car (rcvsim.plants.mujoco.model): the MuJoCo plant's
own model and data are rendered as simulated; for a plant without a MuJoCo model (the bicycle)
a scene of that car on the road's visual mesh is built here and its free joint is posed from
the state each frame (on the road surface, wheels steered by the applied steering).

Frames are sampled by simulated time: frame j shows time j / fps and is rendered from the
control step that holds over it (zero-order hold, as the controller's command), so a run of
T simulated seconds has ceil(T * fps) frames (= T * fps when that is whole).

OpenGL: MUJOCO_GL selects the platform ("egl", "osmesa", "glfw"); when unset it is set to "egl"
(headless, works with Mesa's software renderer). The context is created here with MuJoCo's
low-level mjr_* API, so the choice does not depend on when `mujoco` was first imported. No
usable platform raises VideoUnavailable with a one-line message.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path as FilePath
from typing import TYPE_CHECKING

import numpy as np

from mpc.params import VehicleParams
from rcvsim.review.car_geometry import chassis_pose_on_surface
from rcvsim.review.partial_file import PartialFile
from rcvsim.util.errors import InputError
from rcvsim.util.numbers import shown

if TYPE_CHECKING:
    from rcvsim.loop.trace import Trace

DEFAULT_WIDTH_PX = 640
DEFAULT_HEIGHT_PX = 480
DEFAULT_FPS = 30.0
_MAX_SIDE_PX = 4096
_TOP_VIEW_FRACTION = 0.36       # inset size relative to the frame
_TOP_VIEW_DISTANCE_M = 45.0
_CHASE_CAMERA = "chase"


class VideoError(InputError):
    """Bad argument for a VideoRecorder; the message names the argument."""


class VideoUnavailable(RuntimeError):
    """No OpenGL platform for headless rendering; the message says what to install or set."""


def _check_positive_int(name: str, value, *, even: bool) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 16 <= value <= _MAX_SIDE_PX:
        raise VideoError(f"{name}: must be an integer in [16, {_MAX_SIDE_PX}], got {value!r}")
    if even and value % 2:
        raise VideoError(f"{name}: must be even (H.264 yuv420p), got {value!r}")
    return int(value)


def frame_size_px(size, *, name: str) -> tuple[int, int]:
    """(width, height) of a frame, each an even integer in [16, _MAX_SIDE_PX]; VideoError naming `name`."""
    if isinstance(size, (str, bytes)) or not isinstance(size, (tuple, list)) or len(size) != 2:
        raise VideoError(f"{name}: expected (width, height) in pixels, got {shown(size)}")
    return (_check_positive_int(f"{name}[0]", size[0], even=True),
            _check_positive_int(f"{name}[1]", size[1], even=True))


def _gl_context(width: int, height: int):
    """Create and make current an offscreen OpenGL context of MUJOCO_GL's platform."""
    backend = os.environ.setdefault("MUJOCO_GL", "egl").strip().lower()
    hint = "install EGL (libegl1, Mesa) or OSMesa (libosmesa6) and set MUJOCO_GL=egl or osmesa"
    try:
        if backend == "egl":
            from mujoco.egl import GLContext
        elif backend == "osmesa":
            from mujoco.osmesa import GLContext
        elif backend == "glfw":
            from mujoco.glfw import GLContext
        else:
            raise VideoUnavailable(f"video: MUJOCO_GL={backend!r} is not a headless platform; "
                                   f"use egl or osmesa")
        context = GLContext(width, height)
        context.make_current()
        context.rcvsim_platform = backend
    except VideoUnavailable:
        raise
    except Exception as exc:  # noqa: BLE001 - the GL bindings raise ImportError, OSError, RuntimeError or their own
        first_line = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise VideoUnavailable(f"video: no OpenGL platform (MUJOCO_GL={backend}: {first_line}); {hint}") from None
    return context


# GL_RENDERER names of Mesa's software rasterisers (and OSMesa, always software): rendering on
# the CPU, a 640x480 video runs at ~0.2-0.5x real time on two cores (issue 28).
_SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "swr", "software")


def software_rendering_note(platform: str, renderer: str) -> str:
    """One line to say before a run that the video is rendered on the CPU, or '' (a GPU)."""
    if platform != "osmesa" and not any(name in renderer.lower() for name in _SOFTWARE_RENDERERS):
        return ""
    shown = f"MUJOCO_GL={platform}" + (f", {renderer}" if renderer else "")
    return (f"--video: rendering in software ({shown}): expect the run at ~0.2-0.5x real time; "
            f"a smaller --video-size or --video-fps is faster")


def _renderer_name() -> str:
    """GL_RENDERER of the current context ('' if PyOpenGL cannot say)."""
    try:
        from OpenGL import GL

        name = GL.glGetString(GL.GL_RENDERER)
    except Exception:  # noqa: BLE001 - only a note depends on it
        return ""
    return name.decode(errors="replace") if isinstance(name, bytes) else str(name or "")


class FrameRenderer:
    """One frame of a plant's current state, rendered offscreen: (height_px, width_px, 3) uint8
    RGB with the chase camera, the optional top-view inset and the t/v/ε/ay overlay. Used by
    VideoRecorder and by rcvsim.gym's render(). Creates its OpenGL context at once (so a
    missing platform fails before a run: VideoUnavailable); `close()` frees it."""

    def __init__(self, *, road, params: VehicleParams, width_px: int = DEFAULT_WIDTH_PX,
                 height_px: int = DEFAULT_HEIGHT_PX, top_view: bool = False) -> None:
        self.width_px = _check_positive_int("width_px", width_px, even=True)
        self.height_px = _check_positive_int("height_px", height_px, even=True)
        self._top_view = bool(top_view)
        self._road = road
        self._params = params
        self._hint: int | None = None
        self._gl = None              # created on the first frame: the plant decides the model
        self._context = _gl_context(self.width_px, self.height_px)
        self.software_note = software_rendering_note(getattr(self._context, "rcvsim_platform", ""), _renderer_name())
        self._own_scene = None
        self._font = None

    def frame(self, observation, plant, *, t_s: float, spin_rad: float) -> np.ndarray:
        """observation: the plant's PlantObservation; spin_rad: wheel angle for a plant without
        a MuJoCo model (posed kinematically)."""
        if self._context is None:
            raise VideoError("frame: the renderer is closed")
        self._context.make_current()    # several renderers may share the thread
        model, data = self._pose_scene(observation, plant, spin_rad=spin_rad)
        return self._render(model, data, self._overlay_text(observation, t_s))

    def close(self) -> None:
        self._gl = None
        if self._context is not None:
            try:
                self._context.free()
            except Exception:  # noqa: BLE001 - freeing a context at shutdown is best effort
                pass
            self._context = None

    def _pose_scene(self, observation, plant, *, spin_rad: float):
        if hasattr(plant, "model") and hasattr(plant, "data"):
            return plant.model, plant.data
        if self._own_scene is None:
            self._own_scene = _CarScene(road=self._road, params=self._params,
                                        width_px=self.width_px, height_px=self.height_px)
        state = observation.state
        chassis = chassis_pose_on_surface(x_m=state.x_m, y_m=state.y_m, yaw_rad=state.yaw_rad,
                                          surface=self._road.surface, cog_height_m=self._params.cog_height_m)
        scene = self._own_scene
        scene.set_pose(chassis, steer_front_rad=observation.applied.steer_front_rad,
                       steer_rear_rad=observation.applied.steer_rear_rad, spin_rad=spin_rad)
        return scene.model, scene.data

    def _overlay_text(self, observation, t: float) -> list[str]:
        state = observation.state
        projection = self._road.centreline.project(state.x_m, state.y_m, hint_index=self._hint)
        self._hint = projection.index
        return [f"t  {t:6.2f} s",
                f"v  {state.vx_mps:5.2f} m/s ({3.6 * state.vx_mps:5.1f} km/h)",
                f"ε  {projection.distance_m:5.3f} m",
                f"ay {observation.ay_mps2:+5.2f} m/s² (true)"]

    def _render(self, model, data, overlay: list[str]) -> np.ndarray:
        import mujoco

        width, height = self.width_px, self.height_px
        if self._gl is None or self._gl.model is not model:
            self._gl = _GlScene(model, width_px=width, height_px=height)
        gl = self._gl
        full = mujoco.MjrRect(0, 0, width, height)
        gl.camera_chase(model)
        gl.render(data, full)
        if self._top_view:
            w = int(width * _TOP_VIEW_FRACTION)
            h = int(height * _TOP_VIEW_FRACTION)
            margin = 8
            inset = mujoco.MjrRect(width - w - margin, height - h - margin, w, h)
            from rcvsim.plants.mujoco.model import CHASSIS_BODY

            chassis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, CHASSIS_BODY)
            gl.camera_top(data.xpos[max(chassis, 0)])
            gl.render(data, inset)
        frame = gl.read(full)
        if self._font is None:
            self._font = _overlay_font(max(10, height // 30))
        return _draw_overlay(frame, overlay, self._font)


class VideoRecorder:
    """A RunRecorder writing an MP4 (H.264) of the run: `finish(trace=, metrics=)` after the run.

    road: rcvsim.road.Road; params: the vehicle; path: the .mp4 to write; ts_s: the control
    period (frames are held over each step); width_px/height_px: frame size (even);
    fps: frames per simulated second; top_view: add a top-down inset following the car.
    labels: the caller's names for the arguments in error messages (the command line's flags,
    {"path": "--video", "fps": "--video-fps"}); default the argument names.
    """

    def __init__(self, *, road, params: VehicleParams, path: FilePath, ts_s: float,
                 width_px: int = DEFAULT_WIDTH_PX, height_px: int = DEFAULT_HEIGHT_PX,
                 fps: float = DEFAULT_FPS, top_view: bool = False,
                 labels: Mapping[str, str] | None = None) -> None:
        name = dict(labels or {})
        self._width = _check_positive_int(name.get("width_px", "width_px"), width_px, even=True)
        self._height = _check_positive_int(name.get("height_px", "height_px"), height_px, even=True)
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not 1.0 <= fps <= 240.0:
            raise VideoError(f"{name.get('fps', 'fps')}: must be a number in [1, 240], got {fps!r}")
        if isinstance(ts_s, bool) or not isinstance(ts_s, (int, float)) or not 0.0 < ts_s <= 1.0:
            raise VideoError(f"ts_s: must be a control period in (0, 1] s, got {ts_s!r}")
        self._path = FilePath(path)
        path_name = name.get("path", "path")
        if self._path.suffix != ".mp4":
            raise VideoError(f"{path_name}: must end in .mp4, got {str(self._path)!r}")
        if not self._path.parent.is_dir():
            raise VideoError(f"{path_name}: directory {str(self._path.parent)!r} does not exist")
        self._output = PartialFile(path=self._path, partial=self._path.with_name(f".{self._path.name}.partial.mp4"))
        self._fps = float(fps)
        self._ts = float(ts_s)
        self._params = params
        self._t0: float | None = None
        self._next_frame = 0
        self._spin_rad = 0.0
        self._last_t = 0.0
        self._writer = None
        # Fail early (before a long run) when there is no OpenGL platform.
        self._frames = FrameRenderer(road=road, params=params, width_px=self._width, height_px=self._height,
                                     top_view=top_view)
        # Said before the run (rcvsim.cli): software rendering makes a run several times slower.
        self.startup_notes = [self._frames.software_note] if self._frames.software_note else []

    @property
    def frames_written(self) -> int:
        return self._next_frame

    # ---- StepObserver ----------------------------------------------------------------------

    def on_step(self, *, index: int, observation, step, plant) -> None:
        if self._t0 is None:
            self._t0 = observation.time_s
        t = observation.time_s - self._t0
        # Wheel spin of the kinematically posed car (bicycle plant), integrated every step.
        self._spin_rad += observation.state.vx_mps * (t - self._last_t) / self._params.wheel_radius_m
        self._last_t = t
        end = t + self._ts - 1e-9
        if self._next_frame / self._fps >= end:
            return
        # Every frame within this step shows the same held state: rendered once.
        frame = self._frames.frame(observation, plant, t_s=t, spin_rad=self._spin_rad)
        while self._next_frame / self._fps < end:
            self._write(frame)
            self._next_frame += 1

    def finish(self, *, trace: Trace, metrics: dict) -> FilePath | None:
        """Close the MP4 and move it in place; returns its path (None if no frame was rendered).
        trace and metrics: not used (the frames were written as the run went; RunRecorder)."""
        self._output.end_finish(error=VideoError)
        self._frames.close()
        if self._writer is None:
            return None
        self._writer.close()
        self._writer = None
        return self._output.publish()

    def abort(self) -> None:
        """Stop and remove the partial file (the run failed before `finish`)."""
        if not self._output.end_abort():
            return
        self._frames.close()
        if self._writer is not None:
            try:
                self._writer.close()
            except Exception:  # noqa: BLE001 - a broken ffmpeg pipe must not hide the original failure
                pass
            self._writer = None
        self._output.discard()

    def _write(self, frame: np.ndarray) -> None:
        if self._writer is None:
            import imageio_ffmpeg

            self._writer = imageio_ffmpeg.write_frames(
                str(self._output.partial), (self._width, self._height), fps=self._fps, codec="libx264",
                pix_fmt_in="rgb24", pix_fmt_out="yuv420p", macro_block_size=2, ffmpeg_log_level="error")
            self._writer.send(None)
        self._writer.send(np.ascontiguousarray(frame).tobytes())


class _GlScene:
    """mjv scene + mjr context of one model, rendering into the current offscreen buffer."""

    def __init__(self, model, *, width_px: int, height_px: int) -> None:
        import mujoco

        self.model = model
        # The offscreen buffer is sized from the model's visual settings at context creation.
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width_px)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), height_px)
        self._scene = mujoco.MjvScene(model, maxgeom=max(1000, 4 * model.ngeom))
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._option = mujoco.MjvOption()
        self._perturb = mujoco.MjvPerturb()
        self._camera = mujoco.MjvCamera()
        self._pixels = np.empty((height_px, width_px, 3), dtype=np.uint8)

    def camera_chase(self, model) -> None:
        import mujoco

        cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, _CHASE_CAMERA)
        if cam_id >= 0:
            self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self._camera.fixedcamid = cam_id
        else:   # a car model without the chase camera: a free camera behind and above
            self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
            self._camera.distance = 10.0
            self._camera.elevation = -20.0

    def camera_top(self, lookat_m: np.ndarray) -> None:
        import mujoco

        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._camera.lookat[:] = lookat_m
        self._camera.distance = _TOP_VIEW_DISTANCE_M
        self._camera.elevation = -89.9      # straight down; -90 exactly has no defined "up"
        self._camera.azimuth = 90.0         # screen up = world +Y

    def render(self, data, viewport) -> None:
        import mujoco

        mujoco.mjv_updateScene(self.model, data, self._option, self._perturb, self._camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        mujoco.mjr_render(viewport, self._scene, self._context)

    def read(self, viewport) -> np.ndarray:
        import mujoco

        mujoco.mjr_readPixels(self._pixels, None, viewport, self._context)
        return np.flipud(self._pixels)   # OpenGL rows start at the bottom


class _CarScene:
    """The MJCF car on the road's visual mesh, posed kinematically (no physics is stepped)."""

    def __init__(self, *, road, params: VehicleParams, width_px: int, height_px: int) -> None:
        import mujoco

        from rcvsim.plants.mujoco import model as mjmodel
        from rcvsim.plants.mujoco.params import load_mujoco_params
        from rcvsim.road.mjcf import add_road_to_spec

        spec = mjmodel.build_vehicle_spec(params, load_mujoco_params())
        mjmodel.add_scene_extras(spec)
        spec.visual.global_.offwidth = max(width_px, spec.visual.global_.offwidth)
        spec.visual.global_.offheight = max(height_px, spec.visual.global_.offheight)
        add_road_to_spec(spec, road, condim=1, visual=True)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model

        def qpos(joint: str) -> int:
            return int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)])

        self._root = qpos(mjmodel.ROOT_JOINT)
        self._steer = {c: qpos(mjmodel.steer_joint(c)) for c in mjmodel.CORNERS}
        self._spin = {c: qpos(mjmodel.spin_joint(c)) for c in mjmodel.CORNERS}
        self._quat = np.zeros(4)

    def set_pose(self, chassis, *, steer_front_rad: float, steer_rear_rad: float, spin_rad: float) -> None:
        import mujoco

        q = self.data.qpos
        q[self._root:self._root + 3] = chassis.position_m
        mujoco.mju_mat2Quat(self._quat, np.ascontiguousarray(chassis.rotation, dtype=float).ravel())
        q[self._root + 3:self._root + 7] = self._quat
        for corner, adr in self._steer.items():
            q[adr] = steer_front_rad if corner[0] == "F" else steer_rear_rad
        for adr in self._spin.values():
            q[adr] = math.remainder(spin_rad, 2.0 * math.pi)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)


def _overlay_font(size: int):
    """DejaVu Sans from matplotlib's data (has ε, ², ψ); Pillow's own font lacks them."""
    from PIL import ImageFont

    try:
        import matplotlib

        return ImageFont.truetype(str(FilePath(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"), size)
    except (ImportError, OSError):
        return ImageFont.load_default()


def _draw_overlay(frame: np.ndarray, lines: list[str], font) -> np.ndarray:
    """Text box in the top-left corner of an (H, W, 3) uint8 frame."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image, "RGBA")
    line_h = int(1.3 * getattr(font, "size", 12))
    width = max(int(draw.textlength(line, font=font)) for line in lines) + 12
    draw.rectangle([4, 4, 4 + width, 8 + line_h * len(lines)], fill=(0, 0, 0, 150))
    for i, line in enumerate(lines):
        draw.text((10, 6 + i * line_h), line, fill=(255, 255, 255, 255), font=font)
    return np.asarray(image)
