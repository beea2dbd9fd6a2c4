"""Synthetic GNSS recordings of test tracks: known geometry, seeded noise, CSV out.

Defaults must be judged on roads they were not chosen on, so the testbed makes its own
recorded roads: each track is a chain of straights, clothoids and arcs (`rcvsim.path`), sampled
every `sample_spacing_m` along its arc length as a receiver would log it, with seeded Gaussian
noise on each coordinate, written as X/Y metres or WGS-84 latitude/longitude (the exact
inverse of the thesis's eq 4.12-4.15). The true centre line is returned too, so a test can
compare what the import recovers with what was recorded.

Shapes: `hairpin` (R 10-15 m), `chicane`, `sbend`, `loop` (closed), `mixed` (a hairpin, a
chicane and a bend, like a handling course) and `random` (a seeded chain of segments).
"""

from __future__ import annotations

import dataclasses
import math
import pathlib

import numpy as np

from rcvsim.files import write_text_atomic
from rcvsim.geodesy import local_xy_to_latlon
from rcvsim.path import Arc, Clothoid, Path, Straight, build_path

SHAPES = ("hairpin", "chicane", "sbend", "loop", "mixed", "random")
FORMATS = ("xy", "latlon")
ORIGIN_LAT_DEG = 59.2000
ORIGIN_LON_DEG = 17.6300


class TrackError(ValueError):
    """Invalid track settings; the message names the field."""


@dataclasses.dataclass(frozen=True)
class TrackSpec:
    """One recorded track. radius_m sets the tightest turn of the shape (ignored by random)."""

    shape: str
    seed: int = 0
    radius_m: float = 12.0
    sample_spacing_m: float = 0.1
    noise_m: float = 0.025
    fmt: str = "latlon"

    def __post_init__(self) -> None:
        if self.shape not in SHAPES:
            raise TrackError(f"shape: unknown {self.shape!r}; accepted: {', '.join(SHAPES)}")
        if self.fmt not in FORMATS:
            raise TrackError(f"fmt: unknown {self.fmt!r}; accepted: {', '.join(FORMATS)}")
        for name, low, high in (("radius_m", 5.0, 500.0), ("sample_spacing_m", 0.01, 5.0),
                                ("noise_m", 0.0005, 1.0)):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and low <= value <= high):
                raise TrackError(f"{name}: must lie in [{low:g}, {high:g}], got {value!r}")

    @property
    def name(self) -> str:
        return f"{self.shape}-r{self.radius_m:g}-s{self.seed}"


# Defaults (tunings, speed profile) are chosen on TUNING_TRACKS and checked on CHECK_TRACKS,
# which differ in shape, tightest radius, sampling, noise, format and seed.
TUNING_TRACKS = (
    TrackSpec(shape="hairpin", seed=1, radius_m=12.0, sample_spacing_m=0.1, noise_m=0.025, fmt="latlon"),
    TrackSpec(shape="chicane", seed=2, radius_m=12.0, sample_spacing_m=0.5, noise_m=0.05, fmt="xy"),
    TrackSpec(shape="mixed", seed=3, radius_m=12.0, sample_spacing_m=0.1, noise_m=0.025, fmt="latlon"),
)
CHECK_TRACKS = (
    TrackSpec(shape="sbend", seed=21, radius_m=10.0, sample_spacing_m=0.2, noise_m=0.03, fmt="latlon"),
    TrackSpec(shape="loop", seed=22, radius_m=15.0, sample_spacing_m=0.3, noise_m=0.01, fmt="xy"),
    TrackSpec(shape="random", seed=23, radius_m=10.0, sample_spacing_m=0.25, noise_m=0.04, fmt="latlon"),
    TrackSpec(shape="hairpin", seed=24, radius_m=10.0, sample_spacing_m=0.4, noise_m=0.02, fmt="xy"),
)


# What a default must hold on every one of these tracks (issue 8): max deviation [m] of the
# MPCs per plant, besides completing in the lane; tools/recorded_tracks.py and the slow tests.
DEVIATION_LIMIT_M = {"bicycle": 0.2, "mujoco": 0.3}


def _bend(radius_m: float, angle_rad: float, transition_m: float) -> list:
    """Clothoid in, arc, clothoid out: a bend turning angle_rad (sign = direction)."""
    sign = 1.0 if angle_rad > 0 else -1.0
    arc_angle = abs(angle_rad) - transition_m / radius_m
    if arc_angle <= 0.0:
        raise TrackError(f"radius_m: a {transition_m:g} m transition does not fit a bend of "
                         f"{math.degrees(abs(angle_rad)):.0f} deg at R {radius_m:g} m")
    return [Clothoid(transition_m, sign / radius_m), Arc(radius_m, sign * arc_angle),
            Clothoid(transition_m, 0.0)]


def track_segments(spec: TrackSpec) -> list:
    """The segment chain of a track (before sampling)."""
    r = float(spec.radius_m)
    rng = np.random.default_rng(spec.seed)
    if spec.shape == "hairpin":
        return [Straight(40.0), *_bend(r, math.pi, 0.5 * r), Straight(50.0)]
    if spec.shape == "chicane":
        side = 0.6
        return [Straight(35.0), *_bend(2.0 * r, side, 6.0), Straight(4.0),
                *_bend(2.0 * r, -2.0 * side, 6.0), Straight(4.0), *_bend(2.0 * r, side, 6.0),
                Straight(40.0)]
    if spec.shape == "sbend":
        return [Straight(35.0), *_bend(1.5 * r, 1.6, 8.0), *_bend(1.5 * r, -1.6, 8.0), Straight(40.0)]
    if spec.shape == "loop":
        # A stadium with clothoid-eased ends: closes exactly on its start.
        return [Straight(30.0), *_bend(r, math.pi, 0.5 * r), Straight(30.0), *_bend(r, math.pi, 0.5 * r)]
    if spec.shape == "mixed":
        return [Straight(40.0), *_bend(r, math.pi, 0.5 * r), Straight(25.0),
                *_bend(25.0, 0.5, 5.0), *_bend(25.0, -0.5, 5.0), Straight(20.0),
                *_bend(20.0, -math.pi / 2, 6.0), Straight(30.0)]
    segments: list = [Straight(30.0)]
    for _ in range(5):
        radius = float(rng.uniform(max(r, 8.0), 60.0))
        angle = float(rng.uniform(0.5, 2.6)) * (1.0 if rng.random() < 0.5 else -1.0)
        transition = min(0.5 * radius, 0.9 * abs(angle) * radius)
        segments += [*_bend(radius, angle, transition), Straight(float(rng.uniform(5.0, 25.0)))]
    segments.append(Straight(30.0))
    return segments


def true_path(spec: TrackSpec) -> Path:
    return build_path(track_segments(spec), spacing_m=0.01,
                      start_heading_rad=float(np.random.default_rng(spec.seed + 1).uniform(-math.pi, math.pi)))


def record(spec: TrackSpec) -> tuple[np.ndarray, Path]:
    """(noisy local X/Y samples (N, 2) [m], true centre line). Samples start at the path's
    start; a closed shape's last sample lies on its first point's position plus noise."""
    truth = true_path(spec)
    rng = np.random.default_rng(spec.seed)
    n = max(int(round(truth.length_m / spec.sample_spacing_m)), 2)
    s = np.linspace(0.0, truth.length_m, n + 1)
    xy = truth.point_at(s) + rng.normal(0.0, spec.noise_m, (len(s), 2))
    return xy, truth


def csv_text(spec: TrackSpec) -> str:
    xy, _ = record(spec)
    t = np.arange(len(xy)) * 0.1
    if spec.fmt == "xy":
        rows = [f"{a:.2f},{x:.4f},{y:.4f}" for a, (x, y) in zip(t, xy)]
        return "time_s,x_m,y_m\n" + "\n".join(rows) + "\n"
    lat, lon = local_xy_to_latlon(xy, origin_lat_deg=ORIGIN_LAT_DEG, origin_lon_deg=ORIGIN_LON_DEG)
    rows = [f"{a:.2f},{b:.9f},{c:.9f}" for a, b, c in zip(t, lat, lon)]
    return "time_s,lat_deg,lon_deg\n" + "\n".join(rows) + "\n"


def write_track(spec: TrackSpec, out: pathlib.Path) -> pathlib.Path:
    """Write the recording as CSV to `out` (a file path); returns it."""
    out = pathlib.Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, csv_text(spec))
    return out


def scenario_text(spec: TrackSpec, *, csv_name: str, speed_mps: float, extra: str = "") -> str:
    """A minimal scenario for a recorded track: path and top speed only, everything else default."""
    return (f"name: {spec.name}\n"
            f"description: \"generated recorded track ({spec.shape}, R {spec.radius_m:g} m, "
            f"{spec.sample_spacing_m:g} m sampling, {100 * spec.noise_m:g} cm noise, seed {spec.seed})\"\n"
            f"path:\n  spacing_m: 0.05\n  csv: {{file: {csv_name}, columns: {spec.fmt}, noise_m: {spec.noise_m:g}}}\n"
            f"speed_mps: {speed_mps:g}\n"
            f"speed_profile: {{kind: limit}}\n"
            f"duration_s: {_duration_s(spec, speed_mps):.0f}\n" + extra)


def _duration_s(spec: TrackSpec, speed_mps: float) -> float:
    """Twice the time the track takes at the top speed, plus a minute for the start."""
    return 2.0 * true_path(spec).length_m / speed_mps + 60.0
