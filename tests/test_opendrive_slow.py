"""Every MPC on both plants on both example OpenDRIVE roads (issue 14, slow: ~2.5 min).

Default tunings, speed_profile limit at 10 m/s: each run completes with max deviation at most
0.3 m, and the grade and bank the car felt (the MuJoCo car: the plane of its wheels' contact
normals) follow the file's within 0.5 % (rcvsim.opendrive.follow). docs/opendrive.md has the
numbers (tools/opendrive_runs.py).
"""

import pytest

from rcvsim.inputs.scenario import CONTROLLER_NAMES, PLANT_NAMES
from rcvsim.studies.opendrive_runs import DEVIATION_LIMIT_M, EXAMPLE_SCENARIOS, FEEL_LIMIT_PCT, drive


@pytest.mark.slow
@pytest.mark.parametrize("plant", PLANT_NAMES)
@pytest.mark.parametrize("controller", CONTROLLER_NAMES)
@pytest.mark.parametrize("scenario", EXAMPLE_SCENARIOS)
def test_example_roads_are_followed_and_felt(scenario, controller, plant):
    run = drive(scenario, controller=controller, plant=plant)
    assert run.status == "completed"
    assert run.max_deviation_m <= DEVIATION_LIMIT_M
    assert run.feel.rows > 500
    assert run.feel.max_grade_error_pct <= FEEL_LIMIT_PCT
    assert run.feel.max_bank_error_pct <= FEEL_LIMIT_PCT
    # The roads do have grade and bank to follow.
    assert run.feel.max_abs_grade_pct > 2.5 and run.feel.max_abs_bank_pct > 3.5
