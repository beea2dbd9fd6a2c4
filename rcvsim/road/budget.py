"""Size budgets of a MuJoCo road, checked before the arrays they bound are allocated.

What a road costs grows with its length and with how much its surface bends and twists:
coarse samples for the adaptive stations and the collision candidates grow with length, the
wheel-surface and visual meshes and the prism chain with length times surface variation.
Measured on this machine, a 20.6 km road with 22 superelevated curves and rolling grades
(tests/test_road_long.py: 33k wheel-surface sections = 430k vertices, 6.4k prisms, 580k mesh
vertices in all) builds in ~10 s with a peak of ~1 GB for the whole run; MuJoCo's compile
alone took ~2.5 s for a 430k-vertex mesh. The budgets below allow about twice that road;
beyond them the build is refused with a line that says what to change.
"""

from __future__ import annotations

from rcvsim.util.errors import InputError

MAX_ROAD_SAMPLES = 2_000_000        # coarse samples along the road (1 m apart: 2000 km)
MAX_MESH_VERTICES = 1_000_000       # wheel-surface or visual mesh vertices, each
MAX_PRISMS = 20_000                 # collision prisms (MuJoCo's per-step cost grows with them)
MAX_COLLISION_CANDIDATES = 500_000  # candidate sections of the prism chain, after refinement

_WHAT_TO_CHANGE = ("shorten the path, make its surface profile smoother (cross-slope ramps "
                   "need sections ~0.1 m apart) or use the bicycle plant")


class RoadBudgetError(InputError):
    """A road is larger than a stated budget; the message says what to change."""


def check_budget(*, what: str, needed: int, budget: int, detail: str = "") -> None:
    """Raise RoadBudgetError if needed > budget. what: e.g. 'wheel-surface mesh vertices'."""
    if needed > budget:
        extra = f" ({detail})" if detail else ""
        raise RoadBudgetError(f"the road needs {needed:,} {what}{extra}, above the budget of {budget:,}; "
                              f"{_WHAT_TO_CHANGE}")
