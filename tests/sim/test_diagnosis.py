"""Ill-conditioned starts: what validation rejects, and what the run-time failure says the cause is.

Rules under test
----------------
Validation (:mod:`teleadapt.scenarios.schema`) rejects

* a start pose where the true Jacobian ``J(q0)`` or the initial estimate ``J(q0, theta_hat_k0)`` is singular
  to working precision (condition number above ``START_JACOBIAN_CONDITION = 1e8``), naming ``master.x0`` /
  ``master.theta_hat_k0``.  A pose merely *near* a singularity — the arm stretched to 0.9999 of its reach,
  condition number 177 — is accepted: whether it can run depends on the gains, so it is left to run
  time, where the failure names the ill-conditioned Jacobian and ``x0``;
* a robot parameter outside the plausible range of its unit (``PLAUSIBLE_RANGES``: masses 1e-9..1e6 kg,
  lengths 1e-6..1e3 m, ...), naming the field and the range.

At run time (:func:`teleadapt.sim.diagnosis.diagnose_loop`) the singular master-slave loop is attributed
to (c) estimates that reproduce both plants, (a) an ill-conditioned Jacobian, (b) an ill-conditioned or
ill-scaled inertia, or (d) estimates driven fast by large gains; a diverged state is named as such.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from checks import expect_scenario_error, raw_scenario
from teleadapt.models.chain import RevoluteJoint, RigidLink
from teleadapt.models.description import DescriptionError, chain_description, urdf_description
from teleadapt.models.urdf import URDFError, load_urdf
from teleadapt.scenarios.schema import parse_scenario
from teleadapt.sim.build import build_loop
from teleadapt.sim.closed_loop import SimulationError
from teleadapt.sim.run import simulate

REACH = 1.0  # l1 + l2 of the two-link scenarios [m]
EXACT = "close to exact"


def _at_start(sc) -> str:
    """The message of the SimulationError the loop raises at t = 0."""
    loop, X0 = build_loop(sc, "proposed")
    with pytest.raises(SimulationError) as info:
        loop.rhs(0.0, X0)
    return str(info.value)


def _run_failure(sc, duration: float = 0.05) -> str:
    """Why a short run stopped, whether ``simulate`` raises or returns the failed partial run."""
    try:
        result = simulate(sc, "proposed", duration=duration)
    except SimulationError as exc:
        return str(exc)
    assert result.meta.get("status") == "failed", "the run was expected to fail"
    return result.meta["failure"]["reason"]


def _bypass(sc, tag: str, **fields):
    """``sc`` with fields of one side replaced after validation and resolution (what a caller of ClosedLoop
    may build); a new ``x0`` comes with its inverse kinematics ``q0``."""
    from teleadapt.models.model import initial_joints
    from teleadapt.sim.build import resolve_scenario

    sc = resolve_scenario(sc)
    side = getattr(sc, tag)
    if "x0" in fields:
        fields["q0"] = initial_joints(side.robot, fields["x0"], side.parameters, side.elbow)
    return dataclasses.replace(sc, **{tag: dataclasses.replace(side, **fields)})


# -- validation ------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "tag, x0", [("master", [0.0, 0.0]), ("slave", [REACH, 0.0])], ids=["folded onto the base", "fully stretched"]
)
def test_a_singular_start_pose_is_rejected_naming_x0(tag, x0):
    d = raw_scenario("free_motion")
    d[tag]["x0"] = x0
    expect_scenario_error(d, f"{tag}.x0", "is a singular pose of two_link_planar")
    expect_scenario_error(d, f"{tag}.x0", "a start pose needs <= 1e+08")


def test_a_singular_initial_kinematic_estimate_is_rejected():
    d = raw_scenario("free_motion")
    d["master"]["theta_hat_k0"] = [1.0, 0.0]  # l2 estimated 0: J_hat has a zero column
    expect_scenario_error(d, "master.theta_hat_k0", "makes the estimated Jacobian J(q0, theta_hat_k0) singular")


@pytest.mark.parametrize(
    "name, value, fragment",
    [
        ("m1", 1e300, "must be <= 1e+06 kg (the plausible range of a mass being [1e-09, 1e+06] kg), got 1e+300 kg"),
        ("l1", 1e-9, "must be >= 1e-06 m (the plausible range of a length being [1e-06, 1000] m)"),
    ],
)
def test_an_implausible_parameter_is_rejected_with_its_range(name, value, fragment):
    d = raw_scenario("free_motion")
    d["master"]["parameters"][name] = value
    expect_scenario_error(d, f"master.parameters.{name}", fragment)


# -- run time --------------------------------------------------------------------------------------------
def test_a_nearly_stretched_arm_is_accepted_and_fails_naming_the_jacobian():
    d = raw_scenario("free_motion")
    d["master"]["x0"] = list(0.9999 * REACH * np.array([0.6, 0.2]) / np.hypot(0.6, 0.2))
    reason = _run_failure(parse_scenario(d))
    assert "the true Jacobian J_m of the master is ill-conditioned at this pose (condition number 177" in reason
    assert "move master.x0 away from the workspace boundary" in reason
    assert EXACT not in reason


@pytest.mark.parametrize(
    "scenario, fragment",
    [
        ("free_motion", "the loop gain P_m P_s has reached an eigenvalue 1"),  # estimates run away in 6e-13 s
        ("contact_motion", "the state of the master is not finite"),  # overflows before the loop is singular
    ],
)
def test_huge_gains_are_named_not_exact_estimates(scenario, fragment):
    d = raw_scenario(scenario)
    d["gains"]["alpha"] = 0.25e6
    reason = _run_failure(parse_scenario(d))
    assert fragment in reason
    assert "the gains are too large" in reason and "alpha_m = 2.5e+05 1/s" in reason
    assert EXACT not in reason


def test_exact_estimates_on_both_sides_keep_the_exact_diagnosis():
    d = raw_scenario("free_motion")
    for tag in ("master", "slave"):  # Table 1: theta_d = [l2^2 m2, l1 l2 m2, l1^2 (m1 + m2)], theta_k = [l1, l2]
        d[tag]["theta_hat_d0"] = [0.575, 0.575, 1.725]
        d[tag]["theta_hat_k0"] = [0.5, 0.5]
    reason = _at_start(parse_scenario(d))
    assert "each side's loop gain J M^-1 M_hat J_hat^-1 is the identity" in reason
    assert EXACT in reason and "peer_acceleration = 'filtered'" in reason


def test_a_huge_mass_past_validation_is_named_an_inertia_problem(free_motion):
    sc = _bypass(free_motion, "master", parameters={**free_motion.master.parameters, "m1": 1e300})
    reason = _at_start(sc)
    assert "the true inertia is ill-conditioned or ill-scaled" in reason
    assert "the largest parameter is master.parameters.m1 = 1e+300" in reason
    assert EXACT not in reason


def test_a_singular_pose_past_validation_is_named_at_run_time(free_motion):
    reason = _at_start(_bypass(free_motion, "master", x0=(0.0, 0.0)))
    assert "the true Jacobian J_m of the master is ill-conditioned at this pose" in reason
    assert EXACT not in reason


def test_a_singular_kinematic_estimate_past_validation_is_told_from_a_singular_pose(free_motion):
    reason = _at_start(_bypass(free_motion, "master", theta_hat_k0=(1.0, 0.0)))
    assert "the estimated Jacobian J_hat_m of the master cannot be inverted" in reason
    assert "though the true one is not (2.2" in reason and "master.theta_hat_k0" in reason


# -- robot descriptions ----------------------------------------------------------------------------------
def _two_link_urdf(path, mass_b: str):
    inertial = (
        '<inertial><origin xyz="0.1 0 0"/><mass value="{}"/>'
        '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'
    )
    path.write_text(f"""<?xml version="1.0"?>
<robot name="r">
  <link name="base"/>
  <link name="a">{inertial.format("1")}</link>
  <link name="b">{inertial.format(mass_b)}</link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0.3 0 0"/><axis xyz="0 0 1"/></joint>
</robot>
""")
    return path


@pytest.mark.parametrize(
    "load", [load_urdf, lambda p: urdf_description(p, task_axes=(0, 1))], ids=["load_urdf", "urdf_description"]
)
def test_a_urdf_link_mass_of_1e300_is_reported_as_the_mass(tmp_path, load):
    path = _two_link_urdf(tmp_path / "heavy.urdf", "1e300")
    with pytest.raises(URDFError, match=r"link 'b' mass: must be <= 1e\+06 kg \(a plausible mass\), got 1e\+300 kg"):
        load(path)


def test_a_chain_link_mass_of_1e300_is_reported_as_the_mass():
    inertia = (0.01, 0.0, 0.0, 0.01, 0.0, 0.01)
    with pytest.raises(DescriptionError, match=r"links\[1\]\.mass: must be <= 1e\+06 kg") as info:
        chain_description(
            "heavy",
            [RevoluteJoint((0, 0, 0)), RevoluteJoint((0.3, 0, 0))],
            [RigidLink(1.0, (0.1, 0, 0), inertia), RigidLink(1e300, (0.1, 0, 0), inertia)],
            (0.3, 0, 0),
            (),
            (),
            task_axes=(0, 1),
        )
    assert info.value.field == "links[1].mass"


def test_estimates_that_drift_slowly_into_a_singular_loop_are_not_blamed_on_the_gains():
    """planar3 without joint damping: the null-space drift keeps theta_hat_d moving (time scale 0.035 s)
    until the loop gain reaches 1 at t = 0.117 s with the scenario's moderate gains."""
    d = raw_scenario("planar3_free_motion")
    d["gains"]["joint_damping"] = 0.0
    reason = _run_failure(parse_scenario(d), duration=0.2)
    assert "the loop gain P_m P_s has reached an eigenvalue 1" in reason
    assert "adapt more slowly (smaller L)" in reason
    assert "gains are too large" not in reason and EXACT not in reason


def test_a_singular_loop_between_arms_of_different_joint_counts_reads_as_one_line():
    """Issue 26, item 2: a 7-joint master and a 6-joint slave (the Panda-UR5 study) whose loop is singular
    at the start.  The master believes its inertia 1.5 times too heavy, the slave 1.5 times too light,
    both kinematics exact: ``P_m = 1.5 I``, ``P_s = I / 1.5``, so ``P_m P_s = I`` — singular, though neither
    side's estimates are exact.  The diagnosis builds ``diag(M_m, M_s)`` of 7 + 6 joints (it stacked two
    blocks of the master's size and died in ``np.block``) and says why in one line."""
    import teleadapt as ta
    from teleadapt.sim.build import resolve_scenario, side_models

    sc = resolve_scenario(ta.load_scenario(ta.builtin_scenario("panda_ur5")))
    sc = dataclasses.replace(
        sc,
        timing=dataclasses.replace(sc.timing, policy="continuous"),
        simulation=dataclasses.replace(sc.simulation, peer_acceleration="exact"),
    )
    fields = {}
    sides = zip((sc.master, sc.slave), side_models(sc), ("master", "slave"), (1.5, 1 / 1.5), strict=True)
    for spec, model, tag, scale in sides:
        theta_d = model.theta_d(model.parameter_vector(spec.robot.values(spec.parameters)))
        fields[tag] = dict(
            theta_hat_d0=tuple(scale * theta_d),
            theta_hat_k0=tuple(spec.robot.theta_k_values(spec.parameters)),
        )
    for tag, f in fields.items():
        sc = _bypass(sc, tag, **f)
    assert (sc.master.robot.n, sc.slave.robot.n) == (7, 6)
    message = _at_start(sc)
    assert "\n" not in message and "Traceback" not in message
    assert "the loop gain P_m P_s has reached an eigenvalue 1" in message, message
    assert "cond(diag(M_m, M_s))" in message, message


def _sampled_free_motion(**master):
    """The free-motion study at 1 kHz (the compiled engine's timing), the master's table edited."""
    d = raw_scenario("free_motion")
    d["master"].update(master)
    d["timing"] = {"policy": "sampled", "dt": 0.001, "substeps": 1}
    d["simulation"]["peer_acceleration"] = "filtered"
    return parse_scenario(d)


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_a_sampled_run_diverging_on_stiff_friction_says_which_signal_side_and_why(engine):
    """Issue 26, item 16: a sampled run whose state overflowed said only "the state of side 'm' became
    non-finite".  Viscous joint friction of 1e4 N m s/rad on the two-link arm is a mode of ~1e5 1/s, far
    beyond what RK4 at h = 1 ms integrates (lambda h <= 2.785; the xArm7's published <dynamics> on its
    1e-4 kg m^2 wrist did the same).  The failure names the signals, the master's plant mode, the
    friction that makes it and the substeps that would do."""
    sc = _sampled_free_motion(friction={"viscous": [1e4, 1e4], "coulomb": [0.0, 0.0]})
    with pytest.raises(SimulationError) as info:
        simulate(sc, "proposed", duration=0.2, engine=engine)
    message = str(info.value)
    assert "\n" not in message, message
    assert re.search(r"\bqd?_m\b.* became non-finite", message), message
    assert "the master's plant has a mode of" in message and "RK4" in message, message
    assert "master.friction" in message and "raise timing.substeps to at least" in message, message
    assert "slave's plant" not in message, message  # the slave has no friction: it is not blamed


def test_a_sampled_run_diverging_on_gains_too_large_for_the_sample_names_the_velocity_loop():
    """Gains a thousand times the study's: the velocity loop runs at ~1e5 1/s, r dt ~ 100 at 1 kHz."""
    d = raw_scenario("free_motion")
    d["gains"].update(K_m=2e5, K_s=2e5)
    d["timing"] = {"policy": "sampled", "dt": 0.001, "substeps": 1}
    d["simulation"]["peer_acceleration"] = "filtered"
    with pytest.raises(SimulationError) as info:
        simulate(parse_scenario(d), "proposed", duration=0.2)
    message = str(info.value)
    assert "velocity loop" in message and "too fast for the sample" in message and "reduce K_" in message, message
