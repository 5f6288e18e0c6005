"""Check a compiled model before trusting it: identities on random samples and an independent engine.

Python API::

    import teleadapt as ta
    model = ta.load_robot("planar_three_link")           # a built-in name, or a URDF path (teleadapt.robot)
    model.M(q), model.C(q, qd), model.G(q), model.fk(q), model.jacobian(q)
    model.Y_d(q, qd, qdr, qddr) @ model.theta_d        # == M qddr + C qdr + G
    report = ta.check_model(model)                       # what ``teleadapt check-model`` prints
    assert report.ok

Every identity is evaluated on seeded random states (``q`` uniform in [-pi, pi], velocities and
accelerations uniform in [-1, 1]) at the nominal parameter values.  Residuals are relative to the
largest magnitude of the reference quantity over all samples.  Derivatives (``J = dh/dq``,
``J_dot = d/dt J``, ``M_dot`` in the skew-symmetry test) are compared with 4th-order central differences,
whose truncation and round-off error sets their tolerance (1e-7); the exact identities must hold to
1e-9, and so must Pinocchio's M, C qd + G, G and J, rebuilt from a URDF written for the same robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .models.model import ROBOTS as ROBOTS  # re-exported: one registry, the models' own
from .robot import RobotModel, load_description, load_model  # re-exported: the numeric API lives in robot.py

__all__ = [
    "RobotModel",
    "CheckLine",
    "CheckReport",
    "load_description",
    "load_model",
    "check_model",
    "EXACT_TOL",
    "DERIVATIVE_TOL",
]

EXACT_TOL = 1e-9
DERIVATIVE_TOL = 1e-7


@dataclass(frozen=True)
class CheckLine:
    name: str
    worst: float | None  # worst relative residual; None when skipped
    tolerance: float
    status: str  # "pass", "FAIL" or "skip"
    detail: str = ""

    def format(self) -> str:
        worst = "       -" if self.worst is None else f"{self.worst:8.1e}"
        return f"{self.status:4s}  {worst}  (tol {self.tolerance:.0e})  {self.name}" + (
            f"  [{self.detail}]" if self.detail else ""
        )


@dataclass(frozen=True)
class CheckReport:
    robot: str
    lines: tuple[CheckLine, ...]
    header: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return all(line.status != "FAIL" for line in self.lines)

    def format(self) -> str:
        return "\n".join(
            [
                *self.header,
                *(line.format() for line in self.lines),
                "all checks passed" if self.ok else "SOME CHECKS FAILED",
            ]
        )


def _rel(errors, refs) -> float:
    scale = max(max(float(np.max(np.abs(r))) for r in refs), 1e-300)
    return max(float(np.max(np.abs(e))) for e in errors) / scale


def _line(name, worst, tol, detail=""):
    return CheckLine(name, worst, tol, "pass" if worst <= tol else "FAIL", detail)


def _d(f, x, v, eps=1e-4):
    """Directional derivative of ``f`` at ``x`` along ``v``, 4th-order central differences."""
    return (-f(x + 2 * eps * v) + 8 * f(x + eps * v) - 8 * f(x - eps * v) + f(x - 2 * eps * v)) / (12 * eps)


def check_model(model: RobotModel, *, samples: int = 20, seed: int = 0, pinocchio: bool = True) -> CheckReport:
    """Worst residual of every identity, and agreement with Pinocchio where the robot is a rigid chain.

    Parameters
    ----------
    model : RobotModel
        From ``teleadapt.load_robot``.
    samples : int, default 20
        Random states: ``q`` [rad] uniform in [-pi, pi], ``qd`` [rad/s], ``qdr`` [rad/s] and ``qddr``
        [rad/s^2] uniform in [-1, 1].
    seed : int, default 0
        Seed of those states.
    pinocchio : bool, default True
        Also compare ``M``, ``C qd + G``, ``G`` and ``J`` with Pinocchio (skipped when Pinocchio is absent
        or the robot is not a rigid chain).

    Returns
    -------
    CheckReport
        One line per identity with its worst relative residual (dimensionless; tolerance
        :data:`EXACT_TOL` for exact identities, :data:`DERIVATIVE_TOL` for finite differences);
        ``report.ok`` is False when one fails, ``report.format()`` is what ``teleadapt check-model``
        prints.
    """
    rng = np.random.default_rng(seed)
    n, m = model.n, model.m
    states = [(rng.uniform(-np.pi, np.pi, n), *(rng.uniform(-1, 1, n) for _ in range(3))) for _ in range(samples)]
    lines = []
    # Property 1 (and 4 on a combined model)
    lhs = [model.Y_d(q, qd, qr, qqr) @ model.theta_d for q, qd, qr, qqr in states]
    rhs = [model.M(q) @ qqr + model.C(q, qd) @ qr + model.G(q) for q, qd, qr, qqr in states]
    lines.append(
        _line("Y_d theta_d = M qddr + C qdr + G", _rel([a - b for a, b in zip(lhs, rhs, strict=True)], rhs), EXACT_TOL)
    )
    # Property 3; where J also has a known part J_0 (a tool offset on a known chain), J qd = J_0 qd + Y_k theta_k
    th_k = model.theta_k
    known = [model.jacobian(q) - model.side.J_k(q, np.zeros_like(th_k)).reshape(m, n) for q, *_ in states]
    lhs = [model.Y_k(q, qd) @ th_k for q, qd, *_ in states]
    rhs = [model.jacobian(q) @ qd for q, qd, *_ in states]
    affine = any(np.any(model.jacobian(q) - k) for (q, *_), k in zip(states, known, strict=True))
    if affine:
        part = [k @ qd for (_q, qd, *_), k in zip(states, known, strict=True)]
        err = [a - b for a, b in zip(lhs, part, strict=True)]
        lines.append(_line("Y_k theta_k = J qd - J_0 qd (J_0: the known part)", _rel(err, rhs), EXACT_TOL))
    else:
        lines.append(_line("Y_k theta_k = J qd", _rel([a - b for a, b in zip(lhs, rhs, strict=True)], rhs), EXACT_TOL))
    dJ = [model.side.dJ_k(q, th_k).reshape(m, n) for q, *_ in states]
    lines.append(
        _line(
            "dJ_k(theta_k) = J - J_0 (J's share of theta_k)",
            _rel([a - b for a, b in zip(dJ, known, strict=True)], [model.jacobian(q) for q, *_ in states]),
            EXACT_TOL,
        )
    )
    # Property 2 (robot) / 4 (combined): M_dot - 2C skew-symmetric; on a combined model with damping b
    # its symmetric part is -2 b J^T J (docs/paper-errata.md, entry 8), which is taken out first
    b = next((model.values[k] for k in ("b_e", "b_h") if k in model.side.parameter_names), 0.0)
    skew, Ms = [], []
    for q, qd, _x, _ in states:
        Md = _d(model.M, q, qd)
        J = model.jacobian(q)
        S = Md - 2 * model.C(q, qd) + 2 * b * J.T @ J
        skew.append(S + S.T)
        Ms.append(Md)
    label = "M_dot - 2C skew-symmetric" if b == 0.0 else "M_dot - 2C + 2 b J^T J skew-symmetric (damping b)"
    sizes = [np.array([np.abs(model.M(q)).max() * np.abs(qd).max()]) for q, qd, *_ in states]  # ~ |M_dot|
    if _rel(Ms, sizes) <= DERIVATIVE_TOL:  # M does not depend on q (one joint): M_dot is the differences'
        # round-off, so the residual is measured against the size |M| |qd| an M_dot would have
        lines.append(_line(label, _rel(skew, sizes), DERIVATIVE_TOL, "M constant: relative to |M| |qd|"))
    else:
        lines.append(_line(label, _rel(skew, Ms), DERIVATIVE_TOL, "M_dot by differences"))
    eig = min(float(np.linalg.eigvalsh(model.M(q)).min()) for q, *_ in states)
    asym = _rel([model.M(q) - model.M(q).T for q, *_ in states], [model.M(q) for q, *_ in states])
    lines.append(
        CheckLine(
            "M symmetric positive definite",
            asym,
            EXACT_TOL,
            "pass" if eig > 0 and asym <= EXACT_TOL else "FAIL",
            f"min eigenvalue {eig:.3g}",
        )
    )
    # J = dh/dq and J_dot = dJ/dt
    err, ref = [], []
    for q, qd, *_ in states:
        err.append(model.jacobian(q) @ qd - _d(model.fk, q, qd))
        ref.append(model.jacobian(q) @ qd)
    lines.append(_line("J = dh/dq", _rel(err, ref), DERIVATIVE_TOL, "differences of h"))
    err, ref = [], []
    for q, qd, *_ in states:
        err.append(model.jacobian_dot(q, qd) - _d(model.jacobian, q, qd))
        ref.append(model.jacobian_dot(q, qd))
    lines.append(_line("J_dot = d/dt J", _rel(err, ref), DERIVATIVE_TOL, "differences of J"))
    # the dynamic parameter vector: full column rank
    Y = np.vstack([model.Y_d(*st) for st in states])
    sv = np.linalg.svd(Y / np.maximum(np.linalg.norm(Y, axis=0), 1e-300), compute_uv=False)
    ratio = float(sv[-1] / sv[0])
    lines.append(
        CheckLine(
            f"Y_d columns full rank ({Y.shape[1]} parameters)",
            ratio,
            1e-8,
            "pass" if ratio > 1e-8 else "FAIL",
            f"smallest/largest singular value of the scaled stack; {model.parameterization} set",
        )
    )
    lines.extend(
        _pinocchio_lines(model, states)
        if pinocchio
        else [CheckLine("Pinocchio agreement", None, EXACT_TOL, "skip", "not requested")]
    )
    header = (
        f"{model.description.name}: n = {n} joints, m = {m} task axes, {model.side.p_d} dynamic and "
        f"{model.side.w} kinematic parameters, gravity {model.gravity:g} m/s^2",
        *((model.description.summary,) if model.description.summary else ()),
        f"compiled in {model.side.build_seconds:.2f} s" + (" (kernel cache)" if model.side.from_cache else ""),
    )
    return CheckReport(model.description.name, tuple(lines), header)


def _pinocchio_lines(model: RobotModel, states) -> list[CheckLine]:
    name = "Pinocchio: M, C qd + G, G, J"
    chain = model.description.chain
    if chain is None:
        return [CheckLine(name, None, EXACT_TOL, "skip", "not a serial chain of rigid bodies")]
    if set(model.side.parameter_names) & {"m_h", "b_h", "k_h", "m_e", "b_e", "k_e"}:
        return [CheckLine(name, None, EXACT_TOL, "skip", "compares the robot alone, not a combined model")]
    try:
        from .models.pinocchio_ref import PinocchioReference
        from .models.urdf_writer import chain_to_urdf, rigid_link

        vals = model.values
        text = chain_to_urdf(
            model.description.name, chain.joints, [rigid_link(ln, vals) for ln in chain.links], chain.tool_xyz, vals
        )
        gvec = model.gravity * np.array(chain.gravity_direction, float)
        ref_engine = PinocchioReference.from_urdf_string(text, gravity=gvec)
    except ImportError as exc:
        return [CheckLine(name, None, EXACT_TOL, "skip", str(exc))]
    S, offset = chain.task_map(vals)
    out = []
    for label, ours, theirs in (
        ("M", lambda st: model.M(st[0]), lambda st: ref_engine.M(st[0])),
        (
            "C qd + G",
            lambda st: model.C(st[0], st[1]) @ st[1] + model.G(st[0]),
            lambda st: ref_engine.bias(st[0], st[1]),
        ),
        ("G", lambda st: model.G(st[0]), lambda st: ref_engine.G(st[0])),
        ("task position h", lambda st: model.fk(st[0]), lambda st: S @ ref_engine.tool_position(st[0]) + offset),
        ("J", lambda st: model.jacobian(st[0]), lambda st: S @ ref_engine.tool_jacobian(st[0])),
    ):
        a = [ours(st) for st in states]
        b = [theirs(st) for st in states]
        if label == "G" and max(float(np.max(np.abs(x))) for x in b) == 0.0:
            out.append(
                CheckLine(f"Pinocchio: {label}", 0.0, EXACT_TOL, "pass", "zero (no gravity)")
                if all(np.all(x == 0) for x in a)
                else CheckLine(f"Pinocchio: {label}", float("inf"), EXACT_TOL, "FAIL", "ours is non-zero")
            )
            continue
        out.append(_line(f"Pinocchio: {label}", _rel([x - y for x, y in zip(a, b, strict=True)], b), EXACT_TOL))
    return out
