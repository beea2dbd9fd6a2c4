"""Write the example OpenDRIVE roads in scenarios/data/ (byte-identical on every run).

    .venv/bin/python tools/make_opendrive_examples.py            # the two example roads
    .venv/bin/python tools/make_opendrive_examples.py --long 5 --out /tmp/long.xodr

The roads themselves are rcvsim.opendrive.examples (its docstring says what each holds).
"""

from __future__ import annotations

import argparse
import pathlib

from rcvsim.opendrive.examples import geometry_road_xml, hill_road_xml, long_road
from rcvsim.opendrive.write import opendrive_xml

DATA = pathlib.Path(__file__).resolve().parent.parent / "scenarios" / "data"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--long", type=float, metavar="KM", help="write a long benchmark road instead")
    parser.add_argument("--out", type=pathlib.Path, help="with --long: the file to write")
    parser.add_argument("--data", type=pathlib.Path, default=DATA, help="directory of the example roads")
    args = parser.parse_args(argv)
    data = args.data
    if args.long is not None:
        out = args.out or pathlib.Path(f"long_{args.long:g}km.xodr")
        out.write_text(opendrive_xml([long_road(args.long)], comment=f"rcvsim benchmark road, {args.long:g} km"))
        print(f"wrote {out}")
        return 0
    (data / "opendrive_hill.xodr").write_text(hill_road_xml())
    (data / "opendrive_geometry.xodr").write_text(geometry_road_xml())
    print(f"wrote {data / 'opendrive_hill.xodr'} and {data / 'opendrive_geometry.xodr'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
