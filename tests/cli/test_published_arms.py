"""``teleadapt init-scenario`` on every arm URDF that example-robot-data ships (issue 26, item 1).

Before, two published arms failed at every start pose: the xArm7 and the Unitree Z1, whose URDFs give
joint friction (``<dynamics>``: viscous 1-10 N m s/rad, Coulomb 1-2 N m) that the true plants took as
theirs; smoothed over 1 mrad/s it gives their 1e-4 kg m^2 wrist links modes of ~7e6 1/s, beyond RK4 at
1 kHz and an explicit solver's step budget (the singular loops and estimates in the hundreds were its
consequences).  Now init-scenario leaves a URDF's friction out by default, as it leaves gravity, and every
arm either converges, in continuous time and at 1 kHz, or is refused with its reason in one line.

The runs are those of ``examples/published_arms.py`` (which writes docs/published-arms.md at the default
20 s), over 5 s: enough for the 2 %-of-reach start error to fall below 1 mm (the slowest arms settle at
3.2 s).  URDFs whose chain equals another's (joint-limited variants: limits are not part of the model)
are checked for that equality instead of being run again.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from teleadapt.models.urdf import load_urdf

_spec = importlib.util.spec_from_file_location(
    "published_arms", Path(__file__).resolve().parents[2] / "examples" / "published_arms.py"
)
arms = importlib.util.module_from_spec(_spec)
sys.modules["published_arms"] = arms
_spec.loader.exec_module(arms)

#: Arms init-scenario refuses, and the reason it must give in one line.
REFUSED = {
    # the tip link's origin lies on the second joint's axis: that joint never moves the tool point
    "double_pendulum_description/urdf/double_pendulum.urdf": "lies on the axis of joint 2",
    "double_pendulum_description/urdf/double_pendulum_continuous.urdf": "lies on the axis of joint 2",
    # an empty document (an unexpanded xacro)
    "ur_description/urdf/ur3.urdf": "has no <link>",
}
#: URDFs whose chain is another's (its joint limits differ; limits are not part of the model).
SAME_CHAIN = {
    "ur_description/urdf/ur3_joint_limited_robot.urdf": "ur_description/urdf/ur3_robot.urdf",
    "ur_description/urdf/ur5_joint_limited_robot.urdf": "ur_description/urdf/ur5_robot.urdf",
    "ur_description/urdf/ur10_joint_limited_robot.urdf": "ur_description/urdf/ur10_robot.urdf",
}
DURATION = 5.0


@pytest.mark.parametrize("file", sorted(set(arms.ARMS) - set(SAME_CHAIN)))
def test_init_scenario_converges_or_refuses_in_one_line(tmp_path, file):
    # one arm per test, in its own process: the suite's workers (pytest-xdist) share the arms out
    r = arms.run_arm(file, DURATION, tmp_path)
    assert "Traceback" not in r.stderr, r.stderr
    if file in REFUSED:
        assert r.code == 2 and REFUSED[file] in r.stderr and "\n" not in r.stderr.strip(), r.stderr
        return
    assert r.code == 0, r.stderr
    errors = r.final_errors()
    assert len(errors) == 2 and max(errors) < 1e-3, r.checked  # continuous time and 1 kHz
    assert any(c.startswith("the proposed scheme against [6]") for c in r.checked), r.checked


@pytest.mark.parametrize("file", sorted(SAME_CHAIN))
def test_a_joint_limited_variant_is_the_same_chain(file):
    tip = dict(zip(arms.ARMS[file][::2], arms.ARMS[file][1::2], strict=True)).get("--tip")
    assert load_urdf(arms.ROBOTS / file, tip=tip) == load_urdf(arms.ROBOTS / SAME_CHAIN[file], tip=tip)
