"""Synthetic GNSS recordings of test tracks: known geometry, seeded noise, CSV out.

Defaults must be judged on roads they were not chosen on, so the testbed makes its own
recorded roads: each track is a chain of straights, clothoids and arcs (`rcvsim.paths.path`), sampled
every `sample_spacing_m` along its arc length as a receiver would log it, with seeded Gaussian
noise on each coordinate, written as X/Y metres or WGS-84 latitude/longitude (the exact
inverse of the thesis's eq 4.12-4.15). The true centre line is returned too, so a test can
compare what the import recovers with what was recorded.

Shapes: `hairpin` (R 10-15 m), `chicane`, `sbend`, `loop` (closed), `mixed` (a hairpin, a
chicane and a bend, like a handling course), `random` (a seeded chain of segments), `urban`
(a seeded town course of 90-degree corners, radius_m to radius_m + 4 m, as at street junctions)
`highway` (seeded gentle bends of radius_m to 2 radius_m with long clothoids, e.g. R 200-400 m)
and `sine` (a slalom whose curvature is a sinusoid of arc length, peak 1 / radius_m, two
periods of 6 radius_m: a smooth road not made of few clothoids).
"""

from __future__ import annotations

import dataclasses
import math
import pathlib

import numpy as np

from rcvsim.paths.geodesy import local_xy_to_latlon
from rcvsim.paths.path import Arc, Clothoid, Path, Straight, build_path
from rcvsim.util.errors import InputError
from rcvsim.util.files import write_text_atomic

SHAPES = ("hairpin", "chicane", "sbend", "loop", "mixed", "random", "urban", "highway", "sine")
FORMATS = ("xy", "latlon")
ORIGIN_LAT_DEG = 59.2000
ORIGIN_LON_DEG = 17.6300


class TrackError(InputError):
    """Invalid track settings; the message names the field."""


@dataclasses.dataclass(frozen=True)
class TrackSpec:
    """One recorded track. radius_m sets the tightest turn of the shape (ignored by random).

    Logger faults (all off by default; seeded like the noise):
    jitter: each step is sample_spacing_m x (1 + U(-jitter, jitter)) (a logger at a fixed rate
    while the speed varies). gaps / gap_m: that many steps of gap_m (fix to fix) with no fix between, centred on
    the tightest turns first (where a dropped fix hurts most). repeats: fixes written twice
    (same time, same position). swaps: adjacent rows written in the wrong order (their time
    column stays right). outlier_fraction / outlier_m: that share of fixes jumps by outlier_m
    (x U(0.6, 1.4)) in a random direction (multipath). stationary_fixes: fixes logged at the
    start before the car moves. grade_max: the road climbs and falls with a grade profile
    grade_max sin(2 pi s / grade_wave_m) (0: flat, no altitude column) and the recorded altitude
    carries altitude_noise_m. noise_stated: the scenario states noise_m (False: auto).
    """

    shape: str
    seed: int = 0
    radius_m: float = 12.0
    sample_spacing_m: float = 0.1
    noise_m: float = 0.025
    fmt: str = "latlon"
    jitter: float = 0.0
    gaps: int = 0
    gap_m: float = 0.0
    repeats: int = 0
    swaps: int = 0
    outlier_fraction: float = 0.0
    outlier_m: float = 4.0
    stationary_fixes: int = 0
    grade_max: float = 0.0
    grade_wave_m: float = 150.0
    altitude_noise_m: float = 0.05
    noise_stated: bool = True

    def __post_init__(self) -> None:
        if self.shape not in SHAPES:
            raise TrackError(f"shape: unknown {self.shape!r}; accepted: {', '.join(SHAPES)}")
        if self.fmt not in FORMATS:
            raise TrackError(f"fmt: unknown {self.fmt!r}; accepted: {', '.join(FORMATS)}")
        for name, low, high in (("radius_m", 5.0, 500.0), ("sample_spacing_m", 0.01, 5.0),
                                ("noise_m", 0.0005, 1.0), ("jitter", 0.0, 0.5), ("gaps", 0, 50),
                                ("gap_m", 0.0, 20.0), ("repeats", 0, 1000), ("swaps", 0, 1000),
                                ("outlier_fraction", 0.0, 0.1), ("outlier_m", 0.0, 50.0),
                                ("stationary_fixes", 0, 10_000), ("grade_max", 0.0, 0.3),
                                ("grade_wave_m", 10.0, 10_000.0), ("altitude_noise_m", 0.0, 1.0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and low <= value <= high):
                raise TrackError(f"{name}: must lie in [{low:g}, {high:g}], got {value!r}")

    @property
    def name(self) -> str:
        faults = "".join(tag for tag, on in (("-j", self.jitter), ("-g", self.gaps), ("-o", self.outlier_fraction),
                                             ("-st", self.stationary_fixes), ("-z", self.grade_max),
                                             ("-rep", self.repeats or self.swaps)) if on)
        return f"{self.shape}-r{self.radius_m:g}-s{self.seed}{faults}"

    @property
    def has_faults(self) -> bool:
        return bool(self.jitter or self.gaps or self.repeats or self.swaps or self.outlier_fraction
                    or self.stationary_fixes)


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


# Recordings as loggers write them (issue 21), radius >= 10 m, noise unstated unless a logger
# would state it: none of them was used to choose a default.
LOGGER_TRACKS = (
    TrackSpec(shape="random", seed=91, radius_m=10.0, sample_spacing_m=1.0, noise_m=0.10, fmt="latlon",
              jitter=0.15, gaps=3, gap_m=4.0, repeats=5, grade_max=0.09, grade_wave_m=200.0,
              altitude_noise_m=0.15),
    TrackSpec(shape="hairpin", seed=92, radius_m=12.0, sample_spacing_m=0.5, noise_m=0.05, fmt="xy",
              noise_stated=False, outlier_fraction=0.01, outlier_m=4.0, stationary_fixes=40, swaps=5),
    TrackSpec(shape="chicane", seed=93, radius_m=12.0, sample_spacing_m=2.0, noise_m=0.05, fmt="latlon",
              noise_stated=False, jitter=0.2, gaps=2, gap_m=5.0),
)


# Every logger fault at once (issue 21): jitter of +-20 % of the spacing, two 5 m gaps, 1 % jumps,
# a stationary start of 30 fixes, 3 repeated and 3 swapped rows.
EVERY_FAULT = dict(jitter=0.2, gaps=2, gap_m=5.0, outlier_fraction=0.01, stationary_fixes=30, repeats=3, swaps=3)

# Issue 21's acceptance matrices (tests/test_recorded_loggers.py, tools/conditioning_comparison.py):
# six shapes (seed, shape, tightest radius [m]) x six (spacing [m], noise [m]) pairs x without and
# with EVERY_FAULT, noise not stated. "tuning" chose the conditioning, "held-out" was run only to
# check until the free knots were chosen on it too, "check" only to check since.
ACCEPTANCE_SHAPES = {
    "tuning": ((71, "hairpin", 10.0), (72, "chicane", 12.0), (73, "sbend", 10.0), (74, "mixed", 11.0),
               (75, "random", 10.0), (76, "loop", 13.0)),
    "held-out": ((91, "random", 12.0), (92, "loop", 10.0), (93, "mixed", 14.0), (94, "hairpin", 13.0),
                 (95, "sbend", 12.0), (96, "chicane", 10.0)),
    "check": ((101, "sine", 12.0), (102, "urban", 10.0), (103, "hairpin", 11.0), (104, "random", 11.0),
              (105, "loop", 12.0), (106, "sbend", 11.0)),
}
ACCEPTANCE_PAIRS = {
    "tuning": ((0.1, 0.01), (0.1, 0.1), (0.5, 0.03), (1.0, 0.05), (2.0, 0.02), (2.0, 0.1)),
    "held-out": ((0.2, 0.02), (0.3, 0.08), (0.7, 0.04), (1.5, 0.07), (2.0, 0.05), (1.0, 0.1)),
    "check": ((0.1, 0.03), (0.4, 0.01), (0.5, 0.1), (0.8, 0.06), (1.2, 0.04), (1.8, 0.08)),
}


def acceptance_matrix(which: str) -> list[TrackSpec]:
    """The 72 recordings of one acceptance matrix ("tuning", "held-out" or "check"), in the
    order shape, pair, faults."""
    if which not in ACCEPTANCE_SHAPES:
        raise TrackError(f"which: unknown {which!r}; accepted: {', '.join(ACCEPTANCE_SHAPES)}")
    return [TrackSpec(shape=shape, seed=seed, radius_m=radius, sample_spacing_m=spacing, noise_m=noise, fmt="xy",
                      noise_stated=False, **faults)
            for seed, shape, radius in ACCEPTANCE_SHAPES[which] for spacing, noise in ACCEPTANCE_PAIRS[which]
            for faults in ({}, EVERY_FAULT)]

# The 4WS and speed-envelope tracks (issue 22, tools/four_wheel_steering.py): an urban course
# of 90-degree corners at R 8-12 m (the RCV's front steering reaches R 8.2 m at its 0.24 rad
# limit) and a highway of R 200-400 m. The defaults were chosen on the *_TUNING seeds and are
# judged on the *_CHECK seeds.
URBAN_TUNING = (TrackSpec(shape="urban", seed=1, radius_m=8.0, sample_spacing_m=0.2, noise_m=0.02, fmt="xy"),)
HIGHWAY_TUNING = tuple(TrackSpec(shape="highway", seed=s, radius_m=200.0, sample_spacing_m=1.0, noise_m=0.02, fmt="xy")
                       for s in (1, 2))
URBAN_CHECK = (
    TrackSpec(shape="urban", seed=11, radius_m=8.0, sample_spacing_m=0.2, noise_m=0.02, fmt="latlon"),
    TrackSpec(shape="urban", seed=12, radius_m=10.0, sample_spacing_m=0.3, noise_m=0.03, fmt="xy"),
    TrackSpec(shape="urban", seed=13, radius_m=12.0, sample_spacing_m=0.25, noise_m=0.02, fmt="latlon"),
)
# Where the rear axle cannot help: wide corners at speed.
URBAN_WIDE_CHECK = TrackSpec(shape="urban", seed=14, radius_m=30.0, sample_spacing_m=0.5, noise_m=0.02, fmt="xy")
HIGHWAY_CHECK = tuple(TrackSpec(shape="highway", seed=s, radius_m=200.0, sample_spacing_m=1.0, noise_m=0.02,
                                fmt=fmt) for s, fmt in ((11, "latlon"), (12, "xy")))


def first_bend_end_m(spec: TrackSpec) -> float:
    """Arc length [m] where the track's first bend ends (every shape starts with a straight
    and a clothoid-arc-clothoid bend): 'after the first curve' for an oscillation measure."""
    segments = track_segments(spec)[:4]
    return float(sum(seg.length_m if hasattr(seg, "length_m") else seg.radius_m * abs(seg.angle_rad)
                     for seg in segments))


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


# Pieces of the sine shape's curvature profile [m]: linear between them, its heading is within
# ~kappa_max (2 pi / wave)^2 h^3 / 12 per piece of the sinusoid's (below 1e-5 rad at h 0.5 m).
_SINE_PIECE_M = 0.5


def _sine(radius_m: float, *, periods: int) -> list:
    """Clothoids whose curvature follows sin(2 pi s / wave) / radius_m, wave 6 radius_m."""
    wave = 6.0 * radius_m
    n = int(round(periods * wave / _SINE_PIECE_M))
    ends = np.arange(1, n + 1) * (periods * wave / n)
    return [Clothoid(periods * wave / n, float(math.sin(2.0 * math.pi * e / wave) / radius_m)) for e in ends]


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
    if spec.shape == "urban":
        # Six 90-degree corners, left or right at random, at radius_m to radius_m + 4 m with short
        # clothoids (a street junction's kerb), 15-30 m of street between them.
        segments = [Straight(30.0)]
        for _ in range(6):
            radius = float(rng.uniform(r, r + 4.0))
            sign = 1.0 if rng.random() < 0.5 else -1.0
            segments += [*_bend(radius, sign * math.pi / 2, 0.3 * radius), Straight(float(rng.uniform(15.0, 30.0)))]
        segments.append(Straight(20.0))
        return segments
    if spec.shape == "sine":
        return [Straight(30.0), *_sine(r, periods=2), Straight(30.0)]
    if spec.shape == "highway":
        # Four bends of radius_m to 2 radius_m turning 0.15-0.4 rad each way at random, eased in
        # and out over 80 m (a motorway's clothoid), 80-200 m of straight between them.
        segments = [Straight(150.0)]
        for _ in range(4):
            radius = float(rng.uniform(r, 2.0 * r))
            angle = float(rng.uniform(0.15, 0.4)) * (1.0 if rng.random() < 0.5 else -1.0)
            transition = min(80.0, 0.45 * abs(angle) * radius)
            segments += [*_bend(radius, angle, transition), Straight(float(rng.uniform(80.0, 200.0)))]
        segments.append(Straight(100.0))
        return segments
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


@dataclasses.dataclass(frozen=True)
class Recording:
    """What a logger wrote, row by row (file order), and the truth it was made from.

    xy: (N, 2) local fixes [m]; time_s: (N,); z_m: (N,) recorded altitude or None;
    true_s_m: (N,) arc length of each fix's true position (stationary fixes at 0, outliers at
    the fix they replaced); outlier: (N,) True where the fix jumped.
    """

    xy: np.ndarray
    time_s: np.ndarray
    z_m: np.ndarray | None
    true_s_m: np.ndarray
    outlier: np.ndarray
    truth: Path


def true_height_m(grade_max: float, wave_m: float, s_m) -> np.ndarray:
    """Height of a road with grade grade_max sin(2 pi s / wave_m), 0 at s = 0."""
    s = np.asarray(s_m, dtype=float)
    return grade_max * wave_m / (2.0 * math.pi) * (1.0 - np.cos(2.0 * math.pi * s / wave_m))


def true_grade(grade_max: float, wave_m: float, s_m) -> np.ndarray:
    return grade_max * np.sin(2.0 * math.pi * np.asarray(s_m, dtype=float) / wave_m)


def _sample_s(spec: TrackSpec, truth: Path, rng: np.random.Generator) -> np.ndarray:
    if spec.jitter == 0.0:
        n = max(int(round(truth.length_m / spec.sample_spacing_m)), 2)
        return np.linspace(0.0, truth.length_m, n + 1)
    n = int(truth.length_m / spec.sample_spacing_m * 1.5) + 10
    steps = spec.sample_spacing_m * (1.0 + rng.uniform(-spec.jitter, spec.jitter, n))
    s = np.concatenate([[0.0], np.cumsum(steps)])
    s = s[s < truth.length_m]
    return np.append(s, truth.length_m)


def _drop_gaps(spec: TrackSpec, truth: Path, s: np.ndarray) -> np.ndarray:
    """Remove the fixes of spec.gaps stretches of gap_m, at the tightest turns first (one per
    stretch of 3 gap lengths), never the first or last fix."""
    if spec.gaps == 0 or spec.gap_m <= 0.0:
        return s
    kappa = np.abs(truth.curvature_at(s))
    order = np.argsort(-kappa, kind="stable")
    centres: list[float] = []
    for i in order:
        if len(centres) == spec.gaps:
            break
        c = float(s[i])
        if c - spec.gap_m < 1.0 or c + spec.gap_m > truth.length_m - 1.0:
            continue
        if all(abs(c - other) > 3.0 * spec.gap_m for other in centres):
            centres.append(c)
    # gap_m is the step across the gap (fix to fix), so one spacing of it is not missing.
    hole = max(spec.gap_m - spec.sample_spacing_m, 0.0)
    keep = np.ones(len(s), dtype=bool)
    for c in centres:
        keep &= ~((s > c - 0.5 * hole) & (s < c + 0.5 * hole))
    return s[keep]


def recording(spec: TrackSpec) -> Recording:
    """The rows a logger with spec's faults writes for spec's track (seeded)."""
    truth = true_path(spec)
    rng = np.random.default_rng(spec.seed)
    s = _sample_s(spec, truth, rng)
    s = _drop_gaps(spec, truth, s)
    xy = truth.point_at(s) + rng.normal(0.0, spec.noise_m, (len(s), 2))
    faulty = spec.has_faults or spec.grade_max
    frng = np.random.default_rng(spec.seed + 7919) if faulty else None
    outlier = np.zeros(len(s), dtype=bool)
    if spec.outlier_fraction > 0.0:
        count = max(int(round(spec.outlier_fraction * len(s))), 1)
        picked = frng.choice(np.arange(2, len(s) - 2), size=count, replace=False)
        angle = frng.uniform(-math.pi, math.pi, count)
        size = spec.outlier_m * frng.uniform(0.6, 1.4, count)
        xy[picked] += np.stack([np.cos(angle), np.sin(angle)], axis=1) * size[:, None]
        outlier[picked] = True
    dt = 0.1
    time_s = np.arange(len(s)) * dt
    if spec.stationary_fixes:
        still = truth.point_at(np.zeros(spec.stationary_fixes)) + frng.normal(0.0, spec.noise_m,
                                                                              (spec.stationary_fixes, 2))
        xy = np.vstack([still, xy])
        s = np.concatenate([np.zeros(spec.stationary_fixes), s])
        outlier = np.concatenate([np.zeros(spec.stationary_fixes, dtype=bool), outlier])
        time_s = np.arange(len(s)) * dt
    z = None
    if spec.grade_max > 0.0:
        # 12 m above the datum: a logger's altitude does not start at zero.
        z = (true_height_m(spec.grade_max, spec.grade_wave_m, s) + 12.0
             + frng.normal(0.0, spec.altitude_noise_m, len(s)))
    order = np.arange(len(s))
    if spec.swaps:
        for i in frng.choice(np.arange(1, len(s) - 2), size=min(spec.swaps, len(s) - 3), replace=False):
            order[i], order[i + 1] = order[i + 1], order[i]
    if spec.repeats:
        doubled = np.sort(frng.choice(np.arange(1, len(s) - 1), size=min(spec.repeats, len(s) - 2),
                                      replace=False))
        # Each doubled fix is written again right after itself.
        where = np.array([int(np.flatnonzero(order == d)[0]) for d in doubled])
        order = np.insert(order, where + 1, doubled)
    return Recording(xy=xy[order], time_s=time_s[order], z_m=None if z is None else z[order],
                     true_s_m=s[order], outlier=outlier[order], truth=truth)


def record(spec: TrackSpec) -> tuple[np.ndarray, Path]:
    """(noisy local X/Y fixes (N, 2) [m] in file order, true centre line). Fixes start at the
    path's start; a closed shape's last fix lies on its first point's position plus noise."""
    rec = recording(spec)
    return rec.xy, rec.truth


def csv_text(spec: TrackSpec) -> str:
    rec = recording(spec)
    xy, t = rec.xy, rec.time_s
    alt = rec.z_m
    if spec.fmt == "xy":
        head = "time_s,x_m,y_m" + (",altitude_m" if alt is not None else "")
        rows = [f"{a:.2f},{x:.4f},{y:.4f}" for a, (x, y) in zip(t, xy)]
    else:
        lat, lon = local_xy_to_latlon(xy, origin_lat_deg=ORIGIN_LAT_DEG, origin_lon_deg=ORIGIN_LON_DEG)
        head = "time_s,lat_deg,lon_deg" + (",altitude_m" if alt is not None else "")
        rows = [f"{a:.2f},{b:.9f},{c:.9f}" for a, b, c in zip(t, lat, lon)]
    if alt is not None:
        rows = [f"{r},{z:.3f}" for r, z in zip(rows, alt)]
    return head + "\n" + "\n".join(rows) + "\n"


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
            f"{spec.sample_spacing_m:g} m sampling, {100 * spec.noise_m:g} cm noise"
            f"{'' if spec.noise_stated else ' (not stated)'}{', logger faults' if spec.has_faults else ''}"
            f"{f', grade ±{100 * spec.grade_max:g} %' if spec.grade_max else ''}, seed {spec.seed})\"\n"
            f"path:\n  spacing_m: 0.05\n  csv: {{file: {csv_name}, columns: {spec.fmt}"
            f"{f', noise_m: {spec.noise_m:g}' if spec.noise_stated else ''}}}\n"
            f"speed_mps: {speed_mps:g}\n"
            f"speed_profile: {{kind: limit}}\n"
            f"duration_s: {_duration_s(spec, speed_mps):.0f}\n" + extra)


def _duration_s(spec: TrackSpec, speed_mps: float) -> float:
    """Twice the time the track takes at the top speed, plus a minute for the start."""
    return 2.0 * true_path(spec).length_m / speed_mps + 60.0
