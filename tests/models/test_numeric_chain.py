"""Known-geometry chains by recursive Newton-Euler (teleadapt.models.rnea, teleadapt.models.numeric_chain).

The URDFs of the ``example-robot-data`` package (a dependency of the test extra: the real files users have)
against Pinocchio built from the same file, and the numeric regressor against identities that could fail:

* ``teleadapt check-model`` passes on UR3, UR5, UR10, Panda (fingers locked), SO-100, SO-101, TwoDofs and
  the double pendulum: Y_d theta_d = M qddr + C qdr + G, Y_k theta_k = J qd - J_0 qd, skew-symmetry,
  and Pinocchio's M, C qd + G, G, h and J to 1e-9 (the compile time is printed);
* the full regressor is Pinocchio's joint-torque regressor column for column (its own ordering of the
  inertia entries), and the base-parameter count is the rank of Pinocchio's stacked regressors;
* ``C`` is the Christoffel one: ``C(q, a) b = C(q, b) a`` and ``M_dot - 2 C`` skew-symmetric;
* with an operator and a tool offset, ``Y_d theta_d(p) = M qddr + C qdr + G`` for random values ``p``
  (random offsets and inertial values), so every interaction monomial is right, not only at the nominal.
"""

from __future__ import annotations

import importlib.metadata
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import teleadapt as ta
from teleadapt.cli import main
from teleadapt.models.model import side_model
from teleadapt.models.rnea import full_regressor
from teleadapt.models.urdf import load_urdf
from teleadapt.robot import load_description

ROBOTS_DIR = Path(
    importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots")
)

#: (file, extra check-model arguments, base parameters of the robot alone under gravity)
CASES = {
    "ur3": ("ur_description/urdf/ur3_robot.urdf", ["--tip", "tool0"], 36),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", ["--tip", "tool0"], 36),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", ["--tip", "tool0"], 36),
    "panda": ("panda_description/urdf/panda.urdf", [], 43),
    # five arm joints: the gripper's jaw is not the arm's tip (it was: 6 joints, 38 parameters; issue 26)
    "so100": ("so_arm_description/urdf/so100.urdf", [], 31),
    "so101": ("so_arm_description/urdf/so101.urdf", [], 31),
    "twodofs": ("asr_twodof_description/urdf/TwoDofs.urdf", ["--task-axes", "xy"], 4),
    "double_pendulum": ("double_pendulum_description/urdf/double_pendulum.urdf", ["--task-axes", "yz"], 6),
}


def _path(name: str) -> Path:
    return ROBOTS_DIR / CASES[name][0]


@pytest.mark.parametrize("name", sorted(CASES))
def test_check_model_passes_on_the_example_robot_data_urdfs(name, capsys):
    file, extra, p_d = CASES[name]
    t0 = time.perf_counter()
    rc = main(["check-model", str(ROBOTS_DIR / file), *extra])
    seconds = time.perf_counter() - t0
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "all checks passed" in out and "Pinocchio: M" in out and "Pinocchio: J" in out
    assert f"{p_d} dynamic and" in out
    with capsys.disabled():
        print(f"\n  check-model {name}: {seconds:.2f} s ({out.splitlines()[2].strip()})")


def _pinocchio_model(path, locked=()):
    """Pinocchio's model of the URDF ``path`` with the joints ``locked`` (off our chain: the SO-100's jaw)
    locked at zero.  Its joints are renamed ``NAME__joint`` first: ``buildReducedModel`` refuses a joint
    named like a link (the SO-100's joint and link ``gripper``: "several frames match")."""
    import xml.etree.ElementTree as ET

    root = ET.parse(path).getroot()
    for j in root.iter("joint"):
        if j.get("name") is not None and j.find("parent") is not None:
            j.set("name", f"{j.get('name')}__joint")
    for m in root.iter("mimic"):
        m.set("joint", f"{m.get('joint')}__joint")
    model = pin.buildModelFromXML(ET.tostring(root, encoding="unicode"))
    if locked:
        ids = [model.getJointId(f"{j}__joint") for j in locked]
        model = pin.buildReducedModel(model, ids, pin.neutral(model))
    return model


def _pinocchio_regressor(model, data, q, v, a):
    Y = pin.computeJointTorqueRegressor(model, data, q, v, a)
    # Pinocchio orders each body's inertia entries xx, xy, yy, xz, yz, zz; ours xx, xy, xz, yy, yz, zz
    perm = [0, 1, 2, 3, 4, 5, 7, 6, 8, 9]
    return np.hstack([Y[:, 10 * j : 10 * j + 10][:, perm] for j in range(Y.shape[1] // 10)])


@pytest.mark.parametrize("name", ["ur5", "so100", "double_pendulum"])
def test_the_regressor_is_pinocchios_and_the_base_count_its_rank(name):
    file, extra, p_d = CASES[name]
    tip = extra[1] if extra[:1] == ["--tip"] else None
    axes = [("xyz".index(c)) for c in extra[1]] if extra[:1] == ["--task-axes"] else None
    desc = load_description(_path(name), task_axes=axes, tip=tip)
    side = side_model(desc, "environment", gravity=9.81, active=(False, False, False))
    assert side.method == "rnea" and side.p_d == p_d
    A = side.chain_arrays
    model = _pinocchio_model(_path(name), load_urdf(_path(name), tip=tip).locked)
    assert model.nv == desc.n
    data = model.createData()
    rng = np.random.default_rng(3)
    ours, theirs = [], []
    for _ in range(12):
        q, v, a = (rng.uniform(-np.pi, np.pi, desc.n), *(rng.uniform(-1.5, 1.5, desc.n) for _ in range(2)))
        out = np.empty(desc.n * 10 * desc.n)
        full_regressor(
            A.rot, A.trans, A.axis, A.gvec, A.task, A.tool0, A.tool_k, A.sigma, A.mono, A.iw, q, v, v, a, out
        )
        ours.append(out.reshape(desc.n, -1))
        theirs.append(_pinocchio_regressor(model, data, q, v, a))
    ours, theirs = np.vstack(ours), np.vstack(theirs)
    assert np.max(np.abs(ours - theirs)) <= 1e-10 * np.max(np.abs(theirs))
    sv = np.linalg.svd(theirs / np.maximum(np.linalg.norm(theirs, axis=0), 1e-300), compute_uv=False)
    assert int(np.sum(sv > 1e-9 * sv[0])) == side.p_d


def test_a_compiled_side_module_is_renamed_when_the_rnea_code_changes():
    """Numba's cache of a generated kernel holds the rnea functions it calls compiled in, and notices changes
    of the kernel's own file only: the module's text (so its name) carries the hash of rnea's source."""
    import hashlib

    from teleadapt.fast.codegen import module_name, side_module_source
    from teleadapt.models import rnea

    desc = load_description(_path("double_pendulum"), task_axes=[1, 2])
    side = side_model(desc, "environment", gravity=9.81, active=(False, False, False))
    text = side_module_source(side)
    digest = hashlib.sha256(Path(rnea.__file__).read_bytes()).hexdigest()[:16]
    assert f"# teleadapt.models.rnea {digest}" in text
    edited = text.replace(digest, "0" * 16)
    assert module_name("side", edited) != module_name("side", text)


def test_coriolis_is_christoffel_and_skew_on_a_seven_joint_arm():
    r = ta.load_robot(_path("panda"))
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, a, b, qd = (rng.uniform(-2, 2, 7) for _ in range(4))
        C = r.C(q, a) @ b
        assert np.max(np.abs(C - r.C(q, b) @ a)) <= 1e-12 * max(1.0, np.max(np.abs(C)))
        eps = 1e-5
        M_dot = (r.M(q + eps * qd) - r.M(q - eps * qd)) / (2 * eps)
        S = M_dot - 2 * r.C(q, qd)
        assert np.max(np.abs(S + S.T)) <= 1e-7 * np.max(np.abs(M_dot))


def test_the_interaction_monomials_hold_at_random_values_and_tool_offsets():
    desc = load_description(_path("ur5"), tip="tool0")
    side = side_model(desc, "operator", gravity=9.81, active=(True, True, True), force_axes=(0, 2))
    assert {"b_h*tool_x*tool_y", "k_h*tool_z", "f_h1_star*tool_x"} <= {n.split(" ")[0] for n in side.theta_d_names}
    rng = np.random.default_rng(9)
    n = desc.n
    for _ in range(5):
        p = rng.uniform(-1.0, 1.0, len(side.parameter_names))
        q, qd, qdr, qddr = (rng.uniform(-np.pi, np.pi, n), *(rng.uniform(-1, 1, n) for _ in range(3)))
        lhs = side.Y_d(q, qd, qdr, qddr) @ side.theta_d(p)
        rhs = side.M(q, p) @ qddr + side.C(q, qd, p) @ qdr + side.G(q, p)
        assert np.max(np.abs(lhs - rhs)) <= 1e-10 * np.max(np.abs(rhs))
        # and the combined model is the robot's plus the operator's, J^T (m J qddr + ...) at that offset
        J = side.J(q, p)
        m_h = p[side.parameter_names.index("m_h")]
        np.testing.assert_allclose(side.M(q, p), side.M_q(q, p) + m_h * J.T @ J, atol=1e-12)
        # Y_M is the regressor of M: M_hat[:, j] = Y_M[j] theta
        Y_M = side.Y_M(q)
        M_hat = np.stack([Y_M[j] @ side.theta_d(p) for j in range(n)], axis=1)
        np.testing.assert_allclose(M_hat, side.M(q, p), atol=1e-12)


@pytest.mark.parametrize("active", [(False, False, False), (True, True, True)])
def test_the_recursive_regressor_products_equal_those_of_the_regressor(active):
    """The compiled step's ``Y_d theta`` and ``Y_d^T s`` by recursions (rnea.regressor_apply) against the
    regressor itself, with and without an operator's interaction columns, at random states."""
    from teleadapt.models.rnea import regressor, regressor_apply, work_size

    desc = load_description(_path("ur5"), tip="tool0")
    side = side_model(desc, "operator", gravity=9.81, active=active, force_axes=(0, 2))
    A, n, p_d = side.chain_arrays, desc.n, side.p_d
    assert A.mono.shape[0] > 0  # interaction columns: the operator force f* (both cases), m, b, k (active)
    work = np.full(work_size(n, desc.m, A.mono.shape[0]), np.nan)  # scratch: its contents do not matter
    rng = np.random.default_rng(4)
    for _ in range(8):
        q, qd, qdr, qddr, s = (rng.uniform(-np.pi, np.pi, n), *(rng.uniform(-1.5, 1.5, n) for _ in range(4)))
        theta = rng.uniform(-1.0, 1.0, p_d)
        Y = np.empty(n * p_d)
        geometry = (A.rot, A.trans, A.axis, A.gvec, A.task, A.tool0, A.tool_k, A.sigma, A.mono, A.cols, A.iw)
        regressor(*geometry, 0, q, qd, qdr, qddr, Y, work)
        Y = Y.reshape(n, p_d)
        tau, grad = np.empty(n), np.empty(p_d)
        regressor_apply(*geometry, q, qd, qdr, qddr, theta, s, tau, grad, work)
        assert np.max(np.abs(tau - Y @ theta)) <= 1e-13 * np.max(np.abs(Y @ theta))
        assert np.max(np.abs(grad - Y.T @ s)) <= 1e-13 * np.max(np.abs(Y.T @ s))


@pytest.mark.parametrize("kind,active", [("operator", (True, True, True)), ("environment", (False, False, False))])
def test_the_plant_bias_by_one_recursion_is_c_qd_plus_g(kind, active):
    """The compiled plant's ``C(q, qd) qd + G(q)`` by one recursion (rnea.dynamics mode 3, ``k_bias``)
    against ``C`` and ``G`` of the side model, with an operator's m, b, k and force and without."""
    from teleadapt.models.rnea import dynamics, work_size

    desc = load_description(_path("ur5"), tip="tool0")
    side = side_model(desc, kind, gravity=9.81, active=active, force_axes=(0, 2) if kind == "operator" else ())
    A, n = side.chain_arrays, desc.n
    work = np.full(work_size(n, desc.m, A.mono.shape[0]), np.nan)
    plant = (A.rot, A.trans, A.axis, A.gvec, A.task, A.tool0, A.tool_p, A.pi_p, A.inter, A.sigma, A.iw)
    rng = np.random.default_rng(5)
    for _ in range(8):
        p = rng.uniform(0.1, 1.0, len(side.parameter_names))
        q, qd = rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.5, 1.5, n)
        bias = np.empty(n)
        dynamics(*plant, 3, 0, q, qd, p, bias, work)
        ref = side.C(q, qd, p) @ qd + side.G(q, p)
        assert np.max(np.abs(bias - ref)) <= 1e-12 * np.max(np.abs(ref)), kind


def test_the_mass_matrix_with_rotations_computed_once_is_the_column_by_column_rnea():
    """rnea._mass_matrix (the plant's M) against n recursions of rnea._rnea at rest with unit accelerations,
    the computation it replaces: the same numbers, at random poses of the UR5 and the Panda."""
    from teleadapt.models.rnea import _inertial_values, _mass_matrix, _rnea, work_size

    rng = np.random.default_rng(6)
    for name, tip in (("ur5", "tool0"), ("panda", None)):
        desc = load_description(_path(name), tip=tip)
        side = side_model(desc, "environment", gravity=9.81, active=(False, False, False))
        A, n = side.chain_arrays, desc.n
        work = np.full(work_size(n, desc.m, A.mono.shape[0]), np.nan)
        for _ in range(5):
            p = rng.uniform(0.1, 1.0, len(side.parameter_names))
            pi = np.empty((n, 10))
            _inertial_values(A.pi_p, p, pi)
            q = rng.uniform(-np.pi, np.pi, n)
            M = np.empty((n, n))
            _mass_matrix(A.rot, A.trans, A.axis, pi, q, M, work)
            ref, tau, z = np.empty((n, n)), np.empty(n), np.zeros(n)
            for j in range(n):
                _rnea(A.rot, A.trans, A.axis, pi, q, z, z, np.eye(n)[j], np.zeros(3), tau, work)
                ref[:, j] = tau
            np.testing.assert_array_equal(M, ref)
            np.testing.assert_allclose(M, side.M(q, p), rtol=0, atol=0)  # the side model's kernel uses it


def test_the_kinematic_estimate_is_affine_in_the_tool_offset():
    desc = load_description(_path("panda"))
    side = side_model(desc, "environment", gravity=0.0, active=(False, False, False))
    assert side.theta_k_names == ("tool_x", "tool_y", "tool_z")
    rng = np.random.default_rng(2)
    for _ in range(5):
        q, qd = rng.uniform(-2, 2, 7), rng.uniform(-1, 1, 7)
        t1, t2 = rng.uniform(-0.2, 0.2, 3), rng.uniform(-0.2, 0.2, 3)
        dJ = side.J_k(q, t1) - side.J_k(q, t2)
        np.testing.assert_allclose(side.dJ_k(q, t1 - t2), dJ, atol=1e-14)
        np.testing.assert_allclose(side.Y_k(q, qd) @ (t1 - t2), dJ @ qd, atol=1e-14)
        eps = 1e-6
        fd = (side.h_k(q + eps * qd, t1) - side.h_k(q - eps * qd, t1)) / (2 * eps)
        np.testing.assert_allclose(side.J_k(q, t1) @ qd, fd, atol=1e-8)


# -- the built-in Panda master / UR5 slave (7 and 6 joints, one 3-D position task) --------------------------
def test_the_panda_ur5_scenario_converges_below_1_mm_at_1_khz_and_the_engines_agree():
    """The built-in study: the compiled engine runs it as written (1 kHz, 2^20-count encoders, 10 s), both
    controllers; the NumPy engine gives the same trajectory to 1e-9 over its first second with exact
    sensors (with encoders a rounding difference moves a count and the runs part by a quantum)."""
    import dataclasses

    from teleadapt.scenarios.catalog import builtin_path

    sc = ta.load_scenario(builtin_path("panda_ur5"))
    assert (sc.master.robot.n, sc.slave.robot.n, sc.master.robot.m) == (7, 6, 3)
    assert sc.timing.policy == "sampled" and sc.timing.dt == pytest.approx(1e-3)
    for controller in ("proposed", "baseline"):
        r = ta.simulate(sc, controller, engine="compiled")
        e = r.position_error
        assert np.all(np.isfinite(e)) and e[0] > 0.01, controller
        assert e[-1] < 1e-3 and e[r.t >= 0.8 * r.t[-1]].max() < 1e-3, (controller, e[-1])
        print(f"panda_ur5 compiled {controller}: |x_m - x_s| {e[0]:.3g} -> {e[-1]:.3g} m")
    exact = dataclasses.replace(sc, sensors=dataclasses.replace(sc.sensors, encoder_counts=None))
    ref = ta.simulate(exact, "proposed", duration=1.0)
    fast = ta.simulate(exact, "proposed", duration=1.0, engine="compiled")
    for key in ("q_m", "q_s", "x_m", "x_s", "tau_m", "tau_s", "theta_hat_md", "theta_hat_sk"):
        np.testing.assert_allclose(fast.signals[key], ref.signals[key], rtol=0, atol=1e-9, err_msg=key)


def test_the_compiled_rnea_step_and_plant_allocate_nothing():
    """The RNEA kernels take their scratch from the side buffer (the ``rnea_work`` slot): a compiled controller
    step, an RK4 step of the plant (M, C, G at each stage) and the true task signals allocate nothing, counted
    by Numba's allocation statistics over 50 samples of the UR5 of ``panda_ur5`` (the operator's side: tool
    offset and interaction terms)."""
    from numba import njit
    from numba.core.runtime import _nrt_python, rtsys

    from teleadapt.fast import as_sampled
    from teleadapt.fast.engine import side_buffer, side_module
    from teleadapt.models.rnea import work_size
    from teleadapt.scenarios.catalog import builtin_path
    from teleadapt.sim.build import build_sampled, initial_state

    if not hasattr(_nrt_python, "memsys_enable_stats"):
        pytest.skip("this Numba has no switch for its allocation statistics")
    sc = as_sampled(ta.load_scenario(builtin_path("panda_ur5")))
    _, slave, _, ctrl = build_sampled(sc, "proposed")
    x0 = initial_state(sc)
    mod = side_module(slave.model)
    A = slave.model.chain_arrays
    assert mod.LAYOUT["rnea_work"][1] == work_size(6, 3, A.mono.shape[0]) > 0
    b = side_buffer(mod, slave.plant, ctrl, x0["q_s"], x0["theta_hat_sd"], x0["theta_hat_sk"])
    n, m, dt = mod.N, mod.MT, sc.timing.dt
    true_task, controller_init, controller_step, advance = (
        mod.true_task,
        mod.controller_init,
        mod.controller_step,
        mod.advance,
    )
    Q, X_T, M_Q, M_X, M_XP = mod.Q, mod.X_T, mod.M_Q, mod.M_X, mod.M_XP

    @njit
    def run(b, samples):  # the slave against a peer that holds still 1 cm away
        ok = True
        for k in range(samples):
            true_task(b, k * dt)
            for i in range(n):
                b[M_Q + i] = b[Q + i]
            for i in range(m):
                b[M_X + i] = b[X_T + i]
            if k == 0:
                controller_init(b)
                for i in range(m):
                    b[M_XP + i] = b[X_T + i] + 0.01
            ok &= controller_step(b)
            ok &= advance(b, k * dt, dt, 1)
        return ok

    assert run(b.copy(), 2)  # compiles
    was_on = _nrt_python.memsys_stats_enabled()
    _nrt_python.memsys_enable_stats()
    try:
        before = rtsys.get_allocation_stats().alloc
        ok = run(b, 50)
        allocations = rtsys.get_allocation_stats().alloc - before
    finally:
        if not was_on:
            _nrt_python.memsys_disable_stats()
    assert ok and np.all(np.isfinite(b))
    assert allocations <= 1, allocations  # 1: unboxing the buffer (a call from Python), none per sample


def test_a_symbolic_derivation_of_a_large_chain_is_announced_with_its_cost():
    from teleadapt.models.numeric_chain import symbolic_cost_note

    assert symbolic_cost_note(load_description(_path("ur5"), tip="tool0")) is None  # numeric: seconds
    slow = load_description(_path("ur5"), ["inertial", "translations", "tool"], tip="tool0")
    note = symbolic_cost_note(slow)
    assert note is not None and "6 joints" in note and "uncertain joint translations" in note


def test_init_scenario_writes_a_converging_scenario_for_a_published_urdf(tmp_path, capsys):
    """A UR5 as published, master and slave, with its tool flange as the tip: the check init-scenario runs
    (continuous, and 1 kHz with encoders) converges, and the start lies within the URDF's joint limits."""
    out = tmp_path / "ur5.toml"
    args = ["init-scenario", str(_path("ur5")), "--tip", "tool0", "--duration", "8", "--out", str(out)]
    assert main(args) == 0, capsys.readouterr().err
    checked = [ln for ln in out.read_text().splitlines() if ln.startswith("# checked: ")]
    assert len(checked) == 4 and "[6]" in checked[2] and "against [6]" in checked[3]  # [6] and how far apart
    for line in checked[:2]:
        assert float(line.split(" to ")[1].split(" m in ")[0]) < 1e-3, line
    sc = ta.resolve_scenario(ta.load_scenario(out))
    for spec in (sc.master, sc.slave):
        for q, lim in zip(spec.q0, spec.robot.joint_limits, strict=True):
            assert lim.lower - 1e-9 <= q <= lim.upper + 1e-9
