"""Any serial chain inside a real URDF (issue 12, item 1): fixed joints anywhere, the chain chosen by its
tip link, branches locked and merged, mimic and prismatic joints, meshes never read, limits and dynamics.

Every model is compared with Pinocchio built from the same URDF text: fixed joints are merged by
Pinocchio's parser too, and locked branches are locked with ``pin.buildReducedModel`` at zero; the tool
point is the tip link's frame.  M, C qd + G, G, the tool position and its Jacobian agree to 1e-9.
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from teleadapt.cli import main
from teleadapt.models.codegen import compile_function
from teleadapt.models.description import JointFriction, JointLimits, urdf_description
from teleadapt.models.pinocchio_ref import PinocchioReference
from teleadapt.models.urdf import URDFError, load_urdf
from teleadapt.scenarios.errors import ScenarioError
from teleadapt.scenarios.robots import robot_description

pin = pytest.importorskip("pinocchio")

TOL = 1e-9
GRAVITY = 9.81


def _inertial(mass, xyz="0 0 0", rpy="0 0 0", i=(0.004, 0.0003, 0.0, 0.005, 0.0002, 0.006)):
    return (
        f'<inertial><origin xyz="{xyz}" rpy="{rpy}"/><mass value="{mass}"/>'
        f'<inertia ixx="{i[0]}" ixy="{i[1]}" ixz="{i[2]}" iyy="{i[3]}" iyz="{i[4]}" izz="{i[5]}"/></inertial>'
    )


LIMIT = '<limit lower="-2.9" upper="2.9" effort="87" velocity="2.1"/>'


def _link(name, *inner):
    return f'<link name="{name}">{"".join(inner)}</link>'


def _joint(name, jtype, parent, child, xyz="0 0 0", rpy="0 0 0", axis="0 0 1", extra=""):
    if jtype in ("revolute", "prismatic") and "<limit" not in extra:
        extra += LIMIT  # urdfdom (Pinocchio's parser) needs one
    return (
        f'<joint name="{name}" type="{jtype}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>{extra}</joint>'
    )


def _robot(name, *parts):
    return f'<?xml version="1.0"?>\n<robot name="{name}">\n' + "\n".join(parts) + "\n</robot>\n"


#: (a) a fixed base frame with an offset, a fixed joint mid-chain with mass, a flange and a tool frame
FIXED = _robot(
    "fixed_anywhere",
    _link("world", _inertial(5.0)),
    _link("base", _inertial(2.0, "0 0 0.05")),
    _link("l1", _inertial(1.5, "0.05 0 0.1", "0.1 0 0")),
    _link("mid", _inertial(0.5, "0.02 0.01 0", "0 0.3 0")),
    _link("l2", _inertial(1.2, "0.15 0 0")),
    _link("l3", _inertial(0.8, "0.1 0.01 0", "0.2 -0.1 0.4")),
    _link("flange", _inertial(0.2, "0 0 0.01")),
    _link("tool"),
    _joint("base_joint", "fixed", "world", "base", "0.1 -0.2 0.3", "0.1 0.2 0.3"),
    _joint("j1", "revolute", "base", "l1", "0 0 0.1", axis="0 0 1", extra=LIMIT + '<dynamics damping="0.5"/>'),
    _joint("mid_joint", "fixed", "l1", "mid", "0.2 0 0.05", "0.3 -0.4 0.2"),
    _joint("j2", "revolute", "mid", "l2", "0.1 0 0", "0 0.2 0", "0 1 0", LIMIT),
    _joint(
        "j3",
        "continuous",
        "l2",
        "l3",
        "0.3 0 0",
        axis="1 0 1",
        extra='<limit effort="50" velocity="3"/><dynamics damping="0.1" friction="0.3"/>',
    ),
    _joint("flange_joint", "fixed", "l3", "flange", "0.1 0.02 0", "0 0 0.5"),
    _joint("tool_joint", "fixed", "flange", "tool", "0.05 0 0.01"),
)

#: (b) side branches with mass: a sensor on a fixed joint and a revolute branch (locked)
BRANCH = _robot(
    "branched",
    _link("base"),
    _link("l1", _inertial(1.5, "0 0 0.1")),
    _link("sensor", _inertial(0.3, "0.01 0 0", "0.2 0 0")),
    _link("l2", _inertial(1.2, "0.15 0 0", "0 0 0.3")),
    _link("aux_link", _inertial(0.4, "0.05 0.02 0", "0.3 0.1 0")),
    _link("l3", _inertial(0.8, "0.1 0 0")),
    _link("tool"),
    _joint("j1", "revolute", "base", "l1", axis="0 0 1"),
    _joint("sensor_joint", "fixed", "l1", "sensor", "0 0.1 0.05", "0.4 0 0.1"),
    _joint("j2", "revolute", "l1", "l2", "0 0 0.2", axis="0 1 0"),
    _joint("aux", "revolute", "l2", "aux_link", "0.1 0.05 0", "0.2 0 0", "1 0 0"),
    _joint("j3", "revolute", "l2", "l3", "0.3 0 0", axis="0 1 0"),
    _joint("tip_joint", "fixed", "l3", "tool", "0.2 0 0"),
)

#: (c) a hand with two prismatic fingers, the second a mimic of the first
GRIPPER = _robot(
    "gripper",
    _link("base"),
    _link("l1", _inertial(1.5, "0 0 0.1")),
    _link("l2", _inertial(1.2, "0.15 0 0")),
    _link("l3", _inertial(0.8, "0.1 0 0")),
    _link("hand", _inertial(0.6, "0 0 0.04", "0 0 0.2")),
    _link("leftfinger", _inertial(0.05, "0 0.01 0.02")),
    _link("rightfinger", _inertial(0.05, "0 -0.01 0.02")),
    _joint("j1", "revolute", "base", "l1", axis="0 0 1"),
    _joint("j2", "revolute", "l1", "l2", "0 0 0.2", axis="0 1 0"),
    _joint("j3", "revolute", "l2", "l3", "0.3 0 0", axis="0 1 0"),
    _joint("hand_joint", "fixed", "l3", "hand", "0.2 0 0", "0 1.5707963267948966 0"),
    _joint("finger_joint1", "prismatic", "hand", "leftfinger", "0 0 0.06", axis="0 1 0", extra=LIMIT),
    _joint(
        "finger_joint2",
        "prismatic",
        "hand",
        "rightfinger",
        "0 0 0.06",
        axis="0 -1 0",
        extra=LIMIT + '<mimic joint="finger_joint1"/>',
    ),
)


def _ours(desc):
    """Our compiled M, C qd + G, G, h and J at the description's nominal values."""
    arm = desc.build(GRAVITY)
    s, prm = arm.symbols, arm.parameters
    vals = desc.values()
    p = np.array([vals[str(x)] for x in prm])
    qa, qda = [("q", s.q), ("p", prm)], [("q", s.q), ("qd", s.qd), ("p", prm)]
    f = {
        "M": compile_function("M", qa, arm.M),
        "bias": compile_function("bias", qda, arm.C * sp.Matrix(s.qd) + arm.G),
        "G": compile_function("G", qa, arm.G),
        "h": compile_function("h", qa, arm.h),
        "J": compile_function("J", qa, arm.J),
    }
    return f, p


def _reference(text, tip, locked=()):
    """Pinocchio from the same URDF text, the ``locked`` joints locked at zero, the tool at link ``tip``."""
    model = pin.buildModelFromXML(text)
    if locked:
        model = pin.buildReducedModel(model, [model.getJointId(n) for n in locked], pin.neutral(model))
    return PinocchioReference(model, tool_frame=tip, gravity=(0.0, 0.0, -GRAVITY))


def _close(a, b, scale=1.0):
    b = np.asarray(b)
    assert np.abs(np.asarray(a) - b).max() <= TOL * max(scale, np.abs(b).max())


def _agree(desc, ref, states=6, seed=3):
    f, p = _ours(desc)
    assert ref.n == desc.n
    rng = np.random.default_rng(seed)
    for _ in range(states):
        q, qd = rng.uniform(-np.pi, np.pi, desc.n), rng.uniform(-2.0, 2.0, desc.n)
        _close(f["M"](q, p), ref.M(q))
        _close(f["bias"](q, qd, p), ref.bias(q, qd))
        _close(f["G"](q, p), ref.G(q))
        _close(f["h"](q, p), ref.tool_position(q))
        _close(f["J"](q, p), ref.tool_jacobian(q))


def _desc(tmp_path, text, name, uncertain, tip=None):
    path = tmp_path / f"{name}.urdf"
    path.write_text(text)
    return urdf_description(path, uncertain, tip=tip)


# (a) ----------------------------------------------------------------------------------------------------
def test_fixed_base_frame_mid_chain_and_flange_match_pinocchio(tmp_path):
    d = _desc(tmp_path, FIXED, "fixed", ["l1.mass", "l2.mass", "j2.x"])
    assert d.n == 3 and d.parameter_names == ("link1_mass", "j2_x", "link2_mass")
    assert "tip 'tool'" in d.summary and "base, mid, flange, tool" in d.summary
    _agree(d, _reference(FIXED, "tool"))


# (b) ----------------------------------------------------------------------------------------------------
def test_side_branches_are_locked_and_their_mass_counted(tmp_path):
    d = _desc(tmp_path, BRANCH, "branch", ["l1.mass", "l3.mass", "j3.x"], tip="tool")
    assert "locked at zero: aux;" in d.summary and d.summary.endswith(": sensor, aux_link, tool")
    _agree(d, _reference(BRANCH, "tool", locked=("aux",)))


def test_a_tip_before_the_end_locks_what_follows(tmp_path):
    """Tip ``l2`` of the fixed-joint arm: j3 and everything after it ride on l2, locked at zero."""
    text = FIXED.replace('"j3" type="continuous"', '"j3" type="revolute"')
    (tmp_path / "short.urdf").write_text(text)
    d = urdf_description(tmp_path / "short.urdf", ["l1.mass"], tip="l2", task_axes=(0, 2))
    assert d.n == 2 and d.m == 2 and "locked at zero: j3;" in d.summary
    ref = _reference(text, "l2", locked=("j3",))
    f, p = _ours(d)
    rng = np.random.default_rng(1)
    for _ in range(4):
        q, qd = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-2.0, 2.0, 2)
        _close(f["M"](q, p), ref.M(q))
        _close(f["bias"](q, qd, p), ref.bias(q, qd))
        _close(f["h"](q, p), ref.tool_position(q)[[0, 2]])
        _close(f["J"](q, p), ref.tool_jacobian(q)[[0, 2]])


# (c) ----------------------------------------------------------------------------------------------------
def test_gripper_fingers_locked_tip_the_hand(tmp_path):
    d = _desc(tmp_path, GRIPPER, "gripper", ["l1.mass", "l2.mass", "j3.x"], tip="hand")
    assert "finger_joint1, finger_joint2" in d.summary
    _agree(d, _reference(GRIPPER, "hand", locked=("finger_joint1", "finger_joint2")))


# (d) ----------------------------------------------------------------------------------------------------
def test_meshes_behind_package_uris_are_never_read(tmp_path):
    mesh = (
        '<visual><geometry><mesh filename="package://nowhere/meshes/link.dae"/></geometry></visual>'
        '<collision><geometry><mesh filename="package://nowhere/meshes/link.stl"/></geometry></collision>'
    )
    text = FIXED.replace("</inertial></link>", f"</inertial>{mesh}</link>").replace(
        '<link name="tool"></link>', f'<link name="tool">{mesh}</link>'
    )
    assert "package://" in text
    plain, meshed = tmp_path / "plain.urdf", tmp_path / "meshed.urdf"
    plain.write_text(FIXED)
    meshed.write_text(text)
    assert load_urdf(meshed) == load_urdf(plain)
    a, b = (urdf_description(p, ["l1.mass"]) for p in (plain, meshed))
    assert a.key == b.key


# (e) ----------------------------------------------------------------------------------------------------
def test_tip_selection(tmp_path, capsys):
    assert load_urdf("fixed.urdf", FIXED).tip == "tool"  # the only leaf: the longest chain
    with pytest.raises(URDFError, match=r"ambiguous: links 'aux_link', 'tool' each end a chain of 3") as err:
        load_urdf("branch.urdf", BRANCH)
    assert "\n" not in str(err.value)
    # fingers moved by a joint into a link named like a gripper's part: the arm ends at the hand they hang from
    assert load_urdf("gripper.urdf", GRIPPER).tip == "hand"
    with pytest.raises(URDFError, match=r"tip link 'toool' is not a link of branch.urdf; links: \[") as err:
        load_urdf("branch.urdf", BRANCH, tip="toool")
    assert "\n" not in str(err.value)
    # the tip picks the chain and is part of the key
    assert load_urdf("branch.urdf", BRANCH, tip="aux_link").joint_names == ("j1", "j2", "aux")
    path = tmp_path / "branch.urdf"
    path.write_text(BRANCH)
    keys = {urdf_description(path, ["l1.mass"], tip=t).key for t in ("tool", "l3", "aux_link")}
    assert len(keys) == 3
    # check-model --tip and a scenario's tip = "..."
    assert main(["check-model", str(path), "--tip", "toool", "--uncertain", "l1.mass"]) == 2
    out = capsys.readouterr().err.strip()
    assert "tip link 'toool' is not a link" in out and "\n" not in out
    assert main(["check-model", str(path), "--uncertain", "l1.mass"]) == 2
    assert "ambiguous" in capsys.readouterr().err
    d = robot_description("branch.urdf", "master.robot", tmp_path, ["l1.mass"], side="master", tip="l3")
    assert d.n == 3 and "tip 'l3'" in d.summary
    with pytest.raises(ScenarioError, match=r"master\.tip.*tip link 'nope'"):
        robot_description("branch.urdf", "master.robot", tmp_path, ["l1.mass"], side="master", tip="nope")
    with pytest.raises(ScenarioError, match=r"master\.tip.*for URDF robots"):
        robot_description("two_link_planar", "master.robot", tmp_path, side="master", tip="l3")


# (f) ----------------------------------------------------------------------------------------------------
def test_mimic_and_prismatic_on_the_chain_are_refused_by_name():
    with pytest.raises(
        URDFError,
        match=r"^joint 'finger_joint2' mimics 'finger_joint1': mimic joints on the chain to the tip are not supported$",
    ):
        load_urdf("gripper.urdf", GRIPPER, tip="rightfinger")
    with pytest.raises(URDFError, match=r"^joint 'finger_joint1' is prismatic: prismatic joints on the chain"):
        load_urdf("gripper.urdf", GRIPPER, tip="leftfinger")
    bad = BRANCH.replace('"aux" type="revolute"', '"aux" type="hinge"')
    with pytest.raises(URDFError, match=r"^joint 'aux': type 'hinge' is not a URDF joint type"):
        load_urdf("bad.urdf", bad, tip="tool")


# (g) ----------------------------------------------------------------------------------------------------
def test_limits_and_dynamics_are_read_per_chain_joint(tmp_path):
    ch = load_urdf("fixed.urdf", FIXED)
    assert ch.damping == (0.5, 0.0, 0.1) and ch.friction == (0.0, 0.0, 0.3)
    assert ch.lower == (-2.9, -2.9, None) and ch.upper == (2.9, 2.9, None)  # j3 is continuous
    assert ch.effort == (87.0, 87.0, 50.0) and ch.velocity == (2.1, 2.1, 3.0)
    d = _desc(tmp_path, FIXED, "fixed", ["l1.mass"])
    assert d.joint_limits == (JointLimits(-2.9, 2.9, 87.0, 2.1),) * 2 + (JointLimits(None, None, 50.0, 3.0),)
    assert d.joint_friction == (JointFriction(0.5, 0.0), JointFriction(), JointFriction(0.1, 0.3))
    with pytest.raises(URDFError, match=r"^joint 'j1' dynamics damping: must be >= 0"):
        load_urdf("x.urdf", FIXED.replace('damping="0.5"', 'damping="-1"'))
    with pytest.raises(URDFError, match=r"^joint 'j1' limit: lower 3.0 is above upper 2.9"):
        load_urdf("x.urdf", FIXED.replace('lower="-2.9"', 'lower="3.0"', 1))


def test_check_model_runs_a_chosen_tip_end_to_end(tmp_path, capsys):
    """check-model --tip: the merged chain passes every identity and Pinocchio's agreement."""
    path = tmp_path / "gripper.urdf"
    path.write_text(GRIPPER)
    assert main(["check-model", str(path), "--tip", "hand", "--samples", "2"]) == 0
    out = capsys.readouterr().out
    assert "all checks passed" in out and "locked at zero: finger_joint1, finger_joint2" in out


@pytest.mark.parametrize("rpy", ["0.3 1.5707963267948966 0.2", "0.3 -1.5707963267948966 -0.7", "3.0 0.1 -3.1"])
def test_fixed_rotations_at_gimbal_lock_compose_exactly(tmp_path, rpy):
    """A mid-chain fixed joint at pitch +-pi/2: the composed origin's rpy still reproduces the rotation."""
    text = FIXED.replace('"0.2 0 0.05" rpy="0.3 -0.4 0.2"', f'"0.2 0 0.05" rpy="{rpy}"')
    assert rpy in text
    _agree(_desc(tmp_path, text, "gimbal", ["l1.mass", "l2.mass", "j2.x"]), _reference(text, "tool"), states=3)


# (g) the default tip: the package's SRDF, else not a gripper's finger or jaw (issue 26, item 3) ---------------
#: a 3-joint arm whose gripper has a revolute jaw: the longest chain runs into the jaw
JAW = _robot(
    "jawed",
    _link("base"),
    _link("l1", _inertial(1.5, "0 0 0.1")),
    _link("l2", _inertial(1.2, "0.15 0 0")),
    _link("l3", _inertial(0.8, "0.1 0 0")),
    _link("gripper_body", _inertial(0.3, "0.02 0 0")),
    _link("moving_jaw", _inertial(0.05, "0.03 0 0")),
    _joint("j1", "revolute", "base", "l1", axis="0 0 1"),
    _joint("j2", "revolute", "l1", "l2", "0 0 0.2", axis="0 1 0"),
    _joint("j3", "revolute", "l2", "l3", "0.3 0 0", axis="0 1 0"),
    _joint("mount", "fixed", "l3", "gripper_body", "0.2 0 0"),
    _joint("jaw_joint", "revolute", "gripper_body", "moving_jaw", "0.05 0 0", axis="0 0 1"),
)

SRDF = """<?xml version="1.0"?>
<robot name="jawed">
  <group name="arm"><joint name="j1"/><joint name="j2"/><joint name="j3"/>
    <chain base_link="base" tip_link="moving_jaw"/></group>
  <end_effector name="ee" parent_link="moving_jaw" group="arm"/>
</robot>
"""


def test_a_gripper_jaw_does_not_become_the_arms_last_joint(tmp_path):
    """Without an SRDF the jaw's joint would be the chain's fourth joint (the longest chain runs into it);
    a moving joint into a finger or jaw ends the arm at the link the gripper hangs from, the jaw locked."""
    ch = load_urdf("jawed.urdf", JAW)
    assert ch.tip == "gripper_body" and ch.joint_names == ("j1", "j2", "j3") and ch.locked == ("jaw_joint",)
    assert ch.tip_source == "the end of the longest chain"
    # the same through an SRDF whose chain runs to the jaw (only its list of joints stops before it)
    (tmp_path / "robots").mkdir()
    (tmp_path / "srdf").mkdir()
    (tmp_path / "robots" / "jawed.urdf").write_text(JAW)
    (tmp_path / "srdf" / "jawed.srdf").write_text(SRDF)
    by_srdf = load_urdf(tmp_path / "robots" / "jawed.urdf")
    assert by_srdf.tip == "gripper_body" and len(by_srdf.joints) == 3
    assert by_srdf.tip_source == "the arm's end in jawed.srdf"
    # a tip given is taken as given: the jaw's joint is then the fourth joint
    assert len(load_urdf(tmp_path / "robots" / "jawed.urdf", tip="moving_jaw").joints) == 4


def test_the_srdf_end_effector_breaks_a_tie(tmp_path):
    """The branched arm's two leaves tie (3 joints each); an SRDF beside it naming its end effector picks."""
    (tmp_path / "branch.urdf").write_text(BRANCH)
    (tmp_path / "branch.srdf").write_text(
        '<robot name="branched"><group name="arm"><chain base_link="base" tip_link="tool"/></group>'
        '<end_effector name="ee" parent_link="tool" group="arm"/></robot>'
    )
    ch = load_urdf(tmp_path / "branch.urdf")
    assert ch.tip == "tool" and ch.joint_names == ("j1", "j2", "j3") and "branch.srdf" in ch.tip_source


ROBOTS = importlib.metadata.distribution("example-robot-data").locate_file(
    "cmeel.prefix/share/example-robot-data/robots"
)


@pytest.mark.parametrize(
    "file, tip, joints, why",
    [
        ("z1_description/urdf/z1.urdf", "gripperStator", 6, "z1.srdf"),  # its SRDF's chain runs to the jaw
        ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector", 6, "kinova.srdf"),  # tie with fingers
        ("panda_description/urdf/panda_collision.urdf", "panda_hand_tcp", 7, "panda.srdf"),  # the package's SRDF
        ("xarm_description/urdf/xarm7.urdf", "link_eef", 7, "xarm7.srdf"),  # a group without an end effector
        ("talos_data/robots/talos_left_arm.urdf", "wrist_left_ft_tool_link", 6, "talos.srdf"),  # a chain's tip
        ("so_arm_description/urdf/so100.urdf", "gripper", 5, "longest chain"),  # no SRDF: the jaw is the gripper's
    ],
)
def test_the_default_tip_of_published_arms_is_the_arms_end(file, tip, joints, why):
    """Issue 26, item 3: the default tip of the published arms of example-robot-data, as a user would pick
    it.  Before, z1's and the SO-100's were their grippers' moving jaws (the jaw joint the chain's last),
    and the Kinova's a tie with its finger tips."""
    ch = load_urdf(Path(str(ROBOTS)) / file)
    assert (ch.tip, len(ch.joints)) == (tip, joints) and why in ch.tip_source, ch
