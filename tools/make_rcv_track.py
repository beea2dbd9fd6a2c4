"""Generate scenarios/data/rcv_track.csv: a synthetic GPS recording of a test-track u-turn.

The thesis's RCV path (Figure 4.82) is a u-turn at the DRIVELAB Test Track spanning about
X -60..30 m, Y 0..60 m, driven at 10-15 kph. This script builds a similar path (straight
east, two 90-degree left bends joined by a short straight, a long straight west), samples it
as a 10 Hz receiver would at ~12 kph with a gently varying speed, adds seeded Gaussian noise
of 0.01 m to each position and converts to latitude/longitude with the exact inverse of the
thesis's eq 4.12-4.15 around an origin near the track. Deterministic: same output every run.

Usage: python tools/make_rcv_track.py [--out scenarios/data/rcv_track.csv]
"""

from __future__ import annotations

import argparse
import math
import pathlib

import numpy as np

from rcvsim.paths.geodesy import local_xy_to_latlon
from rcvsim.paths.path import Arc, Clothoid, Straight, build_path

ORIGIN_LAT_DEG = 59.2000  # near the DRIVELAB Test Track, Sodertalje
ORIGIN_LON_DEG = 17.6300
SEED = 20150601
RATE_HZ = 10.0
MEAN_SPEED_MPS = 12.0 / 3.6
SPEED_VARIATION = 0.10  # +-10 % over a 20 s period: a human holding a speed
NOISE_SIGMA_M = 0.01
BEND_RADIUS_M = 22.0
TRANSITION_M = 6.0


def track_segments() -> list:
    quarter = 0.5 * math.pi - TRANSITION_M / BEND_RADIUS_M
    bend = [Clothoid(TRANSITION_M, 1.0 / BEND_RADIUS_M), Arc(BEND_RADIUS_M, quarter), Clothoid(TRANSITION_M, 0.0)]
    return [Straight(5.0), *bend, Straight(12.0), *bend, Straight(62.0)]


def sample_track(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(time_s (N,), noisy local xy (N, 2)) of the recording."""
    path = build_path(track_segments(), spacing_m=0.01)
    dt = 1.0 / RATE_HZ
    times, s_values = [0.0], [0.0]
    while True:
        t = times[-1]
        speed = MEAN_SPEED_MPS * (1.0 + SPEED_VARIATION * math.sin(2.0 * math.pi * t / 20.0))
        s_next = s_values[-1] + speed * dt
        if s_next > path.length_m:
            break
        times.append(t + dt)
        s_values.append(s_next)
    xy = path.point_at(np.array(s_values))
    xy = xy + rng.normal(0.0, NOISE_SIGMA_M, xy.shape)
    return np.array(times), xy


def write_csv(out: pathlib.Path) -> int:
    times, xy = sample_track(np.random.default_rng(SEED))
    lat, lon = local_xy_to_latlon(xy, origin_lat_deg=ORIGIN_LAT_DEG, origin_lon_deg=ORIGIN_LON_DEG)
    lines = ["time_s,lat,lon"]
    lines += [f"{t:.2f},{a:.9f},{b:.9f}" for t, a, b in zip(times, lat, lon)]
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(out.suffix + ".tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(out)
    return len(times)


def main() -> None:
    repo = pathlib.Path(__file__).resolve().parent.parent
    default = repo / "scenarios" / "data" / "rcv_track.csv"
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, default=default)
    args = parser.parse_args()
    n = write_csv(args.out)
    print(f"wrote {n} samples to {args.out}")


if __name__ == "__main__":
    main()
