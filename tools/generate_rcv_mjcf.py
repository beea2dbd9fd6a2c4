"""Write assets/rcv/rcv.xml (the RCV alone) and assets/rcv/scene.xml from assets/rcv/params.yaml.

Usage: python tools/generate_rcv_mjcf.py [--check]
--check: write nothing; exit 1 if the committed files differ from what would be generated.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mpc.params import DEFAULT_PARAMS_PATH, load_vehicle_params
from rcvsim.plants.mujoco.model import scene_xml, vehicle_xml
from rcvsim.plants.mujoco.params import load_mujoco_params

ASSET_DIR = DEFAULT_PARAMS_PATH.parent


def generated_files(params_path: Path = DEFAULT_PARAMS_PATH) -> dict[Path, str]:
    vehicle = load_vehicle_params(params_path)
    mj = load_mujoco_params(params_path)
    return {ASSET_DIR / "rcv.xml": vehicle_xml(vehicle, mj), ASSET_DIR / "scene.xml": scene_xml()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only compare, write nothing")
    args = parser.parse_args()
    stale = []
    for path, text in generated_files().items():
        current = path.read_text() if path.exists() else None
        if current == text:
            continue
        stale.append(path)
        if not args.check:
            tmp = path.with_suffix(path.suffix + ".tmp")
            tmp.write_text(text)
            tmp.replace(path)
    for path in stale:
        print(f"{'stale' if args.check else 'wrote'}: {path}")
    return 1 if (args.check and stale) else 0


if __name__ == "__main__":
    raise SystemExit(main())
