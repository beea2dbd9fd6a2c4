"""How long a long OpenDRIVE road takes to import and to build as a MuJoCo road.

    OMP_NUM_THREADS=1 .venv/bin/python tools/bench_opendrive.py [--km 5]

Writes a road of that length (tools/make_opendrive_examples.py --long: superelevated R 150 m
curves left and right between straights, rolling grades up to 4 %) to a temporary directory
and times, in this process, each step a run takes before its first control step:
reading the file and building the lane path (make_path), the road and its surface
(make_road), the speed profile, and the MuJoCo plant with its road (prism chain, wheel-surface
mesh, visual mesh, model compile). Wall-clock seconds, one run; Python's own imports excluded.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from make_opendrive_examples import long_road  # noqa: E402
from mpc.params import load_vehicle_params  # noqa: E402
from rcvsim.opendrive.write import opendrive_xml  # noqa: E402
from rcvsim.plants.registry import make_plant  # noqa: E402
from rcvsim.scenario import load_scenario  # noqa: E402
from rcvsim.world import make_path, make_road, make_speed_profile  # noqa: E402


def bench_opendrive_import(*, length_km: float = 5.0) -> dict[str, float]:
    """Seconds for each build step of a length_km OpenDRIVE road (see the module docstring)."""
    params = load_vehicle_params()
    with tempfile.TemporaryDirectory(prefix="rcvsim-odr-") as tmp:
        folder = pathlib.Path(tmp)
        (folder / "long.xodr").write_text(opendrive_xml([long_road(length_km)]))
        (folder / "long.yaml").write_text("path:\n  spacing_m: 0.01\n  opendrive: {file: long.xodr, road: 1}\n"
                                          "speed_mps: 10.0\nspeed_profile: {kind: limit}\n")
        times = {}
        start = time.perf_counter()
        scenario = load_scenario(str(folder / "long.yaml"))
        path = make_path(scenario, params)
        times["import_s"] = time.perf_counter() - start
        mark = time.perf_counter()
        road = make_road(scenario, path)
        make_speed_profile(scenario, path, road, params)
        times["road_and_speed_profile_s"] = time.perf_counter() - mark
        mark = time.perf_counter()
        plant = make_plant("mujoco", scenario=scenario, road=road, params=params)
        times["mujoco_road_s"] = time.perf_counter() - mark
        plant.close()
        times["total_s"] = time.perf_counter() - start
        times["length_m"] = path.length_m
        times["points"] = path.num_points
    return times


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--km", type=float, default=5.0, help="road length in km (default 5)")
    args = parser.parse_args(argv)
    t = bench_opendrive_import(length_km=args.km)
    print(f"{t['length_m'] / 1000:.2f} km OpenDRIVE road, {t['points']:,} path points at 0.01 m:")
    print(f"  import (read .xodr, lane path)      {t['import_s']:6.2f} s")
    print(f"  road surface + speed profile        {t['road_and_speed_profile_s']:6.2f} s")
    print(f"  MuJoCo plant with its road          {t['mujoco_road_s']:6.2f} s")
    print(f"  total                               {t['total_s']:6.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
