"""Where the checkout's parts are, found from this file so that a move of a module cannot shift them."""

from __future__ import annotations

import os
from pathlib import Path

# rcvsim/ (this file is rcvsim/util/locations.py).
PACKAGE_DIR = Path(__file__).resolve().parents[1]
# The directory that holds the rcvsim and mpc packages and the data beside them; a child
# process (a plug-in's, a Ray worker) gets it on PYTHONPATH to import this rcvsim.
PROJECT_DIR = PACKAGE_DIR.parent
SCENARIO_DIR = PROJECT_DIR / "scenarios"
ASSETS_DIR = PROJECT_DIR / "assets"


def child_pythonpath(inherited: str | None) -> str:
    """PYTHONPATH for a child interpreter that must import this rcvsim (a plug-in's process, a
    local Ray worker), also when it is not installed: PROJECT_DIR first, then what was inherited."""
    return os.pathsep.join(p for p in (str(PROJECT_DIR), inherited or "") if p)
