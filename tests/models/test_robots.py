"""Every built-in robot, checked by code written here rather than by :mod:`teleadapt.check`.

For each robot in :data:`~teleadapt.models.model.ROBOTS` the compiled :class:`SideModel` kernels must
satisfy, on seeded random states (``q`` in [-pi, pi], rates and references in [-1, 1]):

* Property 1: ``Y_d theta_d = M qddr + C qdr + G`` (exact identity, 1e-9 relative; base set),
* Property 3: ``Y_k theta_k = J qd`` (exact, 1e-9), and ``J_k``/``h_k`` at the true ``theta_k`` are ``J``/``h``,
* Property 2: ``M_dot - 2C`` skew-symmetric, with ``M_dot`` by five-point central differences here,
* ``J = dh/dq`` and ``J_dot = dJ/dt`` by differences,
* Property 4 on one combined model per robot (environment with mass, damping and stiffness): the
  regressor identity, and skew-symmetry of ``M_dot - 2C + 2 b J^T J`` (with damping ``M_dot - 2C``
  itself is not skew: its symmetric part is ``-2 b J^T J``), and the combination of Section 2.4 itself:
  ``M = M_q + m J^T J`` ...,
* ``check_model`` passes, Pinocchio (from a URDF written here with ``chain_to_urdf``) agrees to 1e-9,
* the base parameter set is identifiable (full column rank) and exact at any true values,
* the robot's free-motion scenario converges under both controllers, with ``V`` non-increasing.

Gravity is 9.81 m/s^2 along each robot's gravity direction (the rehabilitation robot is horizontal: 0).
"""

from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
import sympy as sp

from checks import along, assert_close
from teleadapt.analysis.metrics import lyapunov_check
from teleadapt.check import check_model, load_model
from teleadapt.models import cache as kernel_cache
from teleadapt.models.chain import InertialLink, RigidLink
from teleadapt.models.model import ROBOTS, side_model
from teleadapt.scenarios.catalog import ROBOT_SCENARIOS, builtin_path
from teleadapt.scenarios.schema import load_scenario
from teleadapt.sim.run import simulate

NAMES = list(ROBOTS)
CHAIN_NAMES = [n for n in NAMES if ROBOTS[n].chain is not None]
EXACT = 1e-9
# Five-point central differences with h = 1e-3 (checks.d5): truncation error h^4/30 |f^(5)|.  Every
# entry differentiated here is a trigonometric polynomial in q whose frequency along the direction
# qd (|qd_i| <= 1) is at most 6 (products J^T J of the combined three-joint models), so
# |f^(5)| <= 6^5 |f| and the truncation error is below 3e-10 |f|; round-off adds about eps |f| / h,
# 2e-13.  1e-7 keeps a margin of 300 over both, and a wrong C, J or J_dot gives O(1) residuals.
DERIVATIVE = 1e-7
ENVIRONMENT = {"m_e": 2.0, "b_e": 5.0, "k_e": 50.0}  # a representative environment (units of the task)
SAMPLES = 12


def gravity_of(desc) -> float:
    return 9.81 if desc.gravity_direction else 0.0


def states(n: int, count: int = SAMPLES, seed: int = 0):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-np.pi, np.pi, n), *(rng.uniform(-1.0, 1.0, n) for _ in range(3))) for _ in range(count)]


def scale(arrays) -> float:
    return max(float(np.max(np.abs(a))) for a in arrays)


class Case:
    """One compiled side model with its true parameter vector."""

    def __init__(self, desc, side, values):
        self.desc, self.side, self.values = desc, side, values
        self.p = side.parameter_vector(values)
        self.states = states(side.n)


@pytest.fixture(scope="module", params=NAMES)
def robot(request) -> Case:
    """The robot alone (free motion) under gravity, base parameterization: what ``load_model`` compiles."""
    desc = ROBOTS[request.param]
    side = side_model(
        desc, "environment", gravity=gravity_of(desc), active=(False, False, False), parameterization="base"
    )
    return Case(desc, side, desc.values())


COMBINED = {"kind": "environment", "active": (True, True, True), "parameterization": "base"}


@pytest.fixture(scope="module")
def combined_in_kernel_cache():
    """Derive the combined models missing from the on-disk kernel cache in two worker processes.

    A combined model costs 1-30 s to derive (``combine`` simplifies every entry of ``J^T J`` ...; the
    three-joint robots take ~30 s each), ~95 s for all six in one process.  Two workers, longest first,
    halve that on a cold cache; the test process then loads the kernels from the cache.  Nothing runs
    when the cache already holds them, or when it is off (then the fixture below derives in-process).
    A worker that fails costs nothing but time: ``side_model`` derives what it cannot load.
    """
    if not kernel_cache.enabled():
        return
    todo = []
    for name in NAMES:
        desc = ROBOTS[name]
        config = (COMBINED["kind"], gravity_of(desc), COMBINED["active"], (), COMBINED["parameterization"])
        if not (kernel_cache.cache_dir() / f"{kernel_cache.entry_key(desc.key, config)}.json").exists():
            todo.append(name)
    if not todo:
        return
    order = ["spatial_three_dof", "planar_three_link", "two_link_tool", "two_link_camera"]
    todo.sort(key=lambda n: order.index(n) if n in order else len(order))

    def derive(name):
        code = (
            "import sys; from teleadapt.models.model import side_model, ROBOTS; d = ROBOTS[sys.argv[1]]; "
            f"side_model(d, {COMBINED['kind']!r}, gravity=9.81 if d.gravity_direction else 0.0, "
            f"active={COMBINED['active']!r}, parameterization={COMBINED['parameterization']!r})"
        )
        subprocess.run([sys.executable, "-c", code, name], capture_output=True, timeout=600, check=False)

    with ThreadPoolExecutor(max_workers=2) as pool:
        list(pool.map(derive, todo))


@pytest.fixture(scope="module", params=NAMES)
def combined(request, combined_in_kernel_cache) -> Case:
    """The slave/environment combined model (12) with mass, damping and stiffness terms."""
    desc = ROBOTS[request.param]
    side = side_model(
        desc,
        COMBINED["kind"],
        gravity=gravity_of(desc),
        active=COMBINED["active"],
        parameterization=COMBINED["parameterization"],
    )
    return Case(desc, side, {**desc.values(), **ENVIRONMENT})


# -- the identities, written against the kernels ------------------------------------------------------
def check_regressor(c: Case, p=None, what=""):
    p = c.p if p is None else p
    theta = c.side.theta_d(p)
    lhs = [c.side.Y_d(q, qd, qr, qqr) @ theta for q, qd, qr, qqr in c.states]
    rhs = [c.side.M(q, p) @ qqr + c.side.C(q, qd, p) @ qr + c.side.G(q, p) for q, qd, qr, qqr in c.states]
    assert_close(np.array(lhs), np.array(rhs), scale(rhs), EXACT, f"{c.desc.name}: Y_d theta_d {what}")


def check_skew(c: Case, damping: float = 0.0):
    """``M_dot - 2C + 2 b J^T J`` skew-symmetric (Property 2 for the robot, b = 0; Property 4 for the
    combined model: ``xi^T (M_dot - 2C) xi = -2 b xi^T J^T J xi``, the damping is dissipative)."""
    sym, refs = [], []
    for q, qd, x, _ in c.states:
        M_dot = along(lambda qq: c.side.M(qq, c.p), q, qd)
        J = c.side.J(q, c.p)
        S = M_dot - 2.0 * c.side.C(q, qd, c.p) + 2.0 * damping * J.T @ J
        sym.append(S + S.T)
        refs.append(M_dot)
        # the quadratic form, the way the stability proof uses it
        quad = x @ (M_dot - 2.0 * c.side.C(q, qd, c.p)) @ x
        assert abs(quad + 2.0 * damping * (J @ x) @ (J @ x)) <= DERIVATIVE * np.max(np.abs(M_dot)) * (x @ x) * c.side.n
    assert_close(
        np.array(sym),
        np.zeros_like(np.array(sym)),
        scale(refs),
        DERIVATIVE,
        f"{c.desc.name}: skew part of M_dot - 2C + 2 b J^T J",
    )


def check_inertia(c: Case):
    for q, *_ in c.states:
        M = c.side.M(q, c.p)
        assert_close(M, M.T, np.max(np.abs(M)), EXACT, f"{c.desc.name}: M symmetric")
        assert np.linalg.eigvalsh(M).min() > 0.0, f"{c.desc.name}: M not positive definite at q = {q}"


def test_property_1_regressor(robot):
    check_regressor(robot)


def test_property_3_kinematic_regressor(robot):
    s, p = robot.side, robot.p
    theta_k = s.theta_k(p)
    assert_close(theta_k, robot.desc.theta_k_values(), np.max(np.abs(theta_k)), EXACT, "theta_k(p) vs description")
    lhs = [s.Y_k(q, qd) @ theta_k for q, qd, *_ in robot.states]
    rhs = [s.J(q, p) @ qd for q, qd, *_ in robot.states]
    assert_close(np.array(lhs), np.array(rhs), scale(rhs), EXACT, f"{robot.desc.name}: Y_k theta_k = J qd")
    for q, qd, *_ in robot.states:  # the controller's kernels at the true theta_k are the plant's
        assert_close(s.J_k(q, theta_k), s.J(q, p), np.max(np.abs(s.J(q, p))), EXACT, "J_k(theta_k) = J")
        assert_close(
            s.J_dot_k(q, qd, theta_k), s.J_dot(q, qd, p), np.max(np.abs(s.J(q, p))), EXACT, "J_dot_k(theta_k) = J_dot"
        )
        assert_close(s.h_k(q, theta_k), s.h(q, p), np.max(np.abs(s.h(q, p))), EXACT, "h_k(theta_k) = h")


def test_property_2_skew_symmetry(robot):
    check_skew(robot)
    check_inertia(robot)


def test_jacobian_is_dh_dq(robot):
    s, p = robot.side, robot.p
    n = s.n
    for q, *_ in robot.states:
        J = s.J(q, p)
        fd = np.column_stack([along(lambda qq: s.h(qq, p), q, e) for e in np.eye(n)])
        assert_close(J, fd, np.max(np.abs(J)), DERIVATIVE, f"{robot.desc.name}: J vs dh/dq")


def test_jacobian_dot_is_dJ_dt(robot):
    s, p = robot.side, robot.p
    for q, qd, *_ in robot.states:
        fd = along(lambda qq: s.J(qq, p), q, qd)
        assert_close(
            s.J_dot(q, qd, p), fd, max(np.max(np.abs(fd)), 1e-300), DERIVATIVE, f"{robot.desc.name}: J_dot vs dJ/dt"
        )


def test_gravity_is_switched_on(robot):
    """The models above are under gravity where the robot has a direction (so G is checked, not 0)."""
    G = np.array([robot.side.G(q, robot.p) for q, *_ in robot.states])
    if robot.desc.gravity_direction:
        assert np.max(np.abs(G)) > 0.1
    else:
        assert robot.desc.name == "rehab_quanser" and not np.any(G)


# -- Property 4: the combined model -------------------------------------------------------------------
def test_property_4_combined_model(combined):
    c = combined
    assert {"m_e", "b_e", "k_e"} <= set(c.side.parameter_names)
    check_regressor(c, what="(combined)")
    check_skew(c, damping=ENVIRONMENT["b_e"])
    check_inertia(c)


def test_combined_damping_breaks_plain_skew_symmetry(combined):
    """With b > 0, ``M_dot - 2C`` itself is *not* skew (its symmetric part is ``-2 b J^T J``): the
    damping term above is needed, and the finite-difference check can tell the difference."""
    c = combined
    q, qd, *_ = c.states[0]
    M_dot = along(lambda qq: c.side.M(qq, c.p), q, qd)
    S = M_dot - 2.0 * c.side.C(q, qd, c.p)
    J = c.side.J(q, c.p)
    assert_close(
        (S + S.T) / 2,
        -2.0 * ENVIRONMENT["b_e"] * J.T @ J,
        np.max(np.abs(M_dot)),
        DERIVATIVE,
        "symmetric part of M_dot - 2C",
    )
    assert np.max(np.abs(S + S.T)) > 1e3 * DERIVATIVE * np.max(np.abs(M_dot))


def test_combined_model_is_section_2_4(combined):
    """``M = M_q + m J^T J``, ``C = C_q + b J^T J + m J^T J_dot``, ``G = G_q + k J^T h`` (environment)."""
    s, p = combined.side, combined.p
    m, b, k = (ENVIRONMENT[k] for k in ("m_e", "b_e", "k_e"))
    for q, qd, *_ in combined.states:
        J, Jd, h = s.J(q, p), s.J_dot(q, qd, p), s.h(q, p)
        M = s.M(q, p)
        assert_close(M, s.M_q(q, p) + m * J.T @ J, np.max(np.abs(M)), EXACT, "combined M")
        C = s.C(q, qd, p)
        assert_close(C, s.C_q(q, qd, p) + b * J.T @ J + m * J.T @ Jd, np.max(np.abs(C)), EXACT, "combined C")
        G = s.G(q, p)
        assert_close(G, s.G_q(q, p) + k * J.T @ h, np.max(np.abs(G)), EXACT, "combined G")


def test_combined_base_parameters_full_rank(combined):
    assert rank_ratio(combined) > 1e-8


# -- check_model --------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_check_model_passes(name):
    report = check_model(load_model(name))
    assert report.ok, report.format()
    for line in report.lines:
        if line.name.startswith("Pinocchio") and name == "rehab_quanser":
            assert line.status == "skip", line.format()  # not a serial chain of rigid bodies
        else:
            assert line.status == "pass", line.format()
    assert any(line.name.startswith("Pinocchio") for line in report.lines)
    assert report.format().endswith("all checks passed")


def test_check_model_on_a_combined_model_with_damping():
    # the same model as the `combined` fixture (correct: test_property_4_combined_model passes on it)
    model = load_model("two_link_planar", kind="environment", active=(True, True, True))
    report = check_model(model, pinocchio=False)
    skew = next(line for line in report.lines if "skew" in line.name)
    assert skew.status == "pass", skew.format()
    assert report.ok


# -- Pinocchio, from a URDF written here ---------------------------------------------------------------
def rigid_link(link, values: dict) -> RigidLink:
    """A numeric :class:`RigidLink` (centre of mass, inertia about it) from either link form."""
    env = {sp.Symbol(k, real=True): v for k, v in values.items()}

    def num(e):
        return float(sp.sympify(e).xreplace(env))

    if isinstance(link, RigidLink):
        return RigidLink(num(link.mass), tuple(num(v) for v in link.com), tuple(num(v) for v in link.inertia))
    assert isinstance(link, InertialLink), type(link)
    m = num(link.mass)
    c = np.array([num(v) for v in link.first_moment]) / m
    ixx, ixy, ixz, iyy, iyz, izz = (num(v) for v in link.inertia)
    I_c = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]) - m * (c @ c * np.eye(3) - np.outer(c, c))
    return RigidLink(m, tuple(c), (I_c[0, 0], I_c[0, 1], I_c[0, 2], I_c[1, 1], I_c[1, 2], I_c[2, 2]))


def test_every_robot_but_rehab_is_a_chain():
    assert set(NAMES) - set(CHAIN_NAMES) == {"rehab_quanser"}
    # the built-in chains are all written with RigidLink; rigid_link also takes InertialLink (URDF form)
    assert all(isinstance(ln, RigidLink) for n in CHAIN_NAMES for ln in ROBOTS[n].chain.links)


@pytest.mark.parametrize("name", CHAIN_NAMES)
def test_rigid_link_inverts_the_parallel_axis_theorem(name):
    values = ROBOTS[name].values()
    for ln in ROBOTS[name].chain.links:
        direct = rigid_link(ln, values)
        back = rigid_link(InertialLink.from_rigid(ln), values)
        assert back.mass == pytest.approx(direct.mass, rel=1e-15)
        assert_close(back.com, direct.com, max(np.max(np.abs(direct.com)), 1e-300), 1e-12, "com")
        # round-off is relative to the parallel-axis term m |c|^2 subtracted back (point masses: I_c = 0)
        ref = max(np.max(np.abs(direct.inertia)), direct.mass * float(np.dot(direct.com, direct.com)))
        assert_close(back.inertia, direct.inertia, ref, 1e-12, "inertia about the COM")


@pytest.mark.parametrize("name", CHAIN_NAMES)
def test_pinocchio_from_written_urdf(name, tmp_path):
    pytest.importorskip("pinocchio")
    from teleadapt.models.pinocchio_ref import PinocchioReference
    from teleadapt.models.urdf_writer import chain_to_urdf

    desc = ROBOTS[name]
    chain = desc.chain
    values = desc.values()
    side = side_model(desc, "environment", gravity=9.81, active=(False, False, False), parameterization="base")
    p = side.parameter_vector(values)
    links = [rigid_link(ln, values) for ln in chain.links]
    path = tmp_path / f"{name}.urdf"
    path.write_text(chain_to_urdf(name, chain.joints, links, chain.tool_xyz, values))
    ref = PinocchioReference.from_urdf(path, gravity=9.81 * np.array(chain.gravity_direction, float))
    assert ref.n == side.n
    S, offset = chain.task_map(values)
    assert S.shape == (side.m, 3)
    sts = states(side.n, seed=7)
    for label, ours, theirs in (
        ("M", lambda q, qd: side.M(q, p), lambda q, qd: ref.M(q)),
        ("C qd + G", lambda q, qd: side.C(q, qd, p) @ qd + side.G(q, p), lambda q, qd: ref.bias(q, qd)),
        ("G", lambda q, qd: side.G(q, p), lambda q, qd: ref.G(q)),
        ("h", lambda q, qd: side.h(q, p), lambda q, qd: S @ ref.tool_position(q) + offset),
        ("J", lambda q, qd: side.J(q, p), lambda q, qd: S @ ref.tool_jacobian(q)),
    ):
        a = np.array([ours(q, qd) for q, qd, *_ in sts])
        b = np.array([theirs(q, qd) for q, qd, *_ in sts])
        assert np.max(np.abs(b)) > 0.0, f"{name}: Pinocchio's {label} is zero"
        assert_close(a, b, np.max(np.abs(b)), EXACT, f"{name}: {label} vs Pinocchio")


# -- base parameters ----------------------------------------------------------------------------------
def rank_ratio(c: Case, count: int = 30) -> float:
    """Smallest/largest singular value of the column-normalised stack of Y_d."""
    Y = np.vstack([c.side.Y_d(*st) for st in states(c.side.n, count, seed=3)])
    norms = np.linalg.norm(Y, axis=0)
    # normalising would make a column of pure round-off look independent: no column may vanish
    # (legitimate columns differ by units, e.g. px^2 against kg m^2, by far less than 1e12)
    assert norms.min() > 1e-12 * norms.max(), dict(zip(c.side.theta_d_names, norms, strict=True))
    sv = np.linalg.svd(Y / norms, compute_uv=False)
    return float(sv[-1] / sv[0])


def test_base_parameters_full_column_rank(robot):
    assert robot.side.p_d == len(robot.side.theta_d_names) >= 1
    assert rank_ratio(robot) > 1e-8


def test_base_parameters_exact_at_other_true_values(robot):
    """theta_base(p) reproduces the torques at perturbed true values too, and is what least squares
    identifies from (Y_d, tau) data: with full column rank the solution is unique."""
    rng = np.random.default_rng(11)
    given = {k: v * rng.uniform(0.7, 1.3) for k, v in robot.desc.nominal().items()}
    p = robot.side.parameter_vector(robot.desc.values(given))
    assert not np.allclose(p, robot.p)
    check_regressor(robot, p, "(perturbed values)")
    theta = robot.side.theta_d(p)
    sts = states(robot.side.n, 30, seed=5)
    Y = np.vstack([robot.side.Y_d(*st) for st in sts])
    tau = np.concatenate(
        [robot.side.M(q, p) @ qqr + robot.side.C(q, qd, p) @ qr + robot.side.G(q, p) for q, qd, qr, qqr in sts]
    )
    # scale the columns so that the conditioning, not the units, decides the accuracy
    w = np.linalg.norm(Y, axis=0)
    theta_ls = np.linalg.lstsq(Y / w, tau, rcond=None)[0] / w
    assert_close(theta_ls, theta, np.max(np.abs(theta)), 1e-7, f"{robot.desc.name}: identified theta_base")


# -- the robots' scenarios ----------------------------------------------------------------------------
DURATION = 1.0  # [s]; each run takes 0.5-2.5 s of wall time at this length (planar3 is the slowest)


@pytest.fixture(scope="module")
def scenarios():
    return {name: load_scenario(builtin_path(name)) for name in ROBOT_SCENARIOS}


def test_robot_scenarios_cover_the_new_robots(scenarios):
    assert {sc.robot for sc in scenarios.values()} == set(NAMES) - {"two_link_planar", "rehab_quanser"}
    for sc in scenarios.values():
        assert set(sc.controllers) == {"proposed", "baseline"}


@pytest.mark.parametrize("controller", ["proposed", "baseline"])
@pytest.mark.parametrize("name", ROBOT_SCENARIOS)
def test_robot_scenario_converges(scenarios, name, controller):
    sc = scenarios[name]
    r = simulate(sc, controller, duration=DURATION)
    assert r.t[-1] == pytest.approx(DURATION)
    lyap = lyapunov_check(r)
    assert lyap["non_increasing"], lyap
    assert lyap["V_end"] < lyap["V_0"]
    e = r.position_error
    # With s = 0 the PEB law makes the task error decay like exp(-alpha t); all four scenarios start
    # at rest with alpha = 0.25 1/s, so one second can shrink it by at most ~exp(-0.25) = 0.78 (what
    # the runs show).  Ask for at least three quarters of that rate, and no transient growth.
    alpha = min(sc.gains["alpha_m"], sc.gains["alpha_s"])
    assert e[0] > 0.0
    assert e[-1] <= np.exp(-0.75 * alpha * DURATION) * e[0], (e[0], e[-1])
    assert e.max() <= 1.001 * e[0]
