"""Symbolic derivation of a manipulator and of the combined models (11)-(12).

Everything here is derived from first principles with SymPy; no printed matrix of the paper is
typed in.  A robot is described by the positions of its point masses and by its task map
``h(q)``; from these we form

* the inertia matrix ``M_q = sum_i m_i J_pi^T J_pi`` (kinetic energy of point masses),
* the Coriolis/centrifugal matrix ``C_q`` from the Christoffel symbols of the first kind, so that
  ``M_q_dot - 2 C_q`` is skew-symmetric (Property 2),
* the gravity vector ``G_q = dU/dq`` with ``U = -sum_i m_i g^T p_i``,
* the task Jacobian ``J = dh/dq`` and its time derivative ``J_dot = sum_k dJ/dq_k qd_k``,

and then the combined master/operator or slave/environment model of Section 2.4::

    M   = M_q + J^T M_i J
    C   = C_q + J^T B_i J + J^T M_i J_dot
    G   = G_q + J^T K_i h + sigma J^T f_i*

with ``sigma = -1`` for the operator (7) and ``sigma = +1`` for the environment (8), and ``M_i = m S``,
``B_i = b S``, ``K_i = k S`` with ``S`` the diagonal 0/1 selection of the task axes the impedance acts
along (``S = I``, the paper's isotropic case, unless the scenario names ``axes``).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

__all__ = [
    "ArmSymbols",
    "SymbolicArm",
    "Interaction",
    "CombinedModel",
    "christoffel_coriolis",
    "point_mass_arm",
    "inertia_arm",
    "combine",
]


@dataclass(frozen=True)
class ArmSymbols:
    """Joint-space symbols shared by every derived expression.

    ``q``/``qd`` are joint positions and velocities; ``qdr``/``qddr`` are the reference velocity and
    acceleration of the Slotine-Li regressor ``Y_d(q, qd, qdr, qddr)``.
    """

    q: tuple[sp.Symbol, ...]
    qd: tuple[sp.Symbol, ...]
    qdr: tuple[sp.Symbol, ...]
    qddr: tuple[sp.Symbol, ...]

    @classmethod
    def make(cls, n: int) -> ArmSymbols:
        def vec(stem: str) -> tuple[sp.Symbol, ...]:
            return tuple(sp.Symbol(f"{stem}{i + 1}", real=True) for i in range(n))

        return cls(q=vec("q"), qd=vec("qd"), qdr=vec("qdr"), qddr=vec("qddr"))

    @property
    def n(self) -> int:
        return len(self.q)


@dataclass(frozen=True)
class SymbolicArm:
    """A robot alone: equation (1)/(2) without the contact force, plus its kinematics (3)-(6)."""

    name: str
    symbols: ArmSymbols
    parameters: tuple[sp.Symbol, ...]  # physical parameters, in datasheet order
    kinematic_parameters: tuple[sp.Symbol, ...]  # theta_k: h is linear in these
    h: sp.Matrix  # (m, 1) task position
    J: sp.Matrix  # (m, n)
    J_dot: sp.Matrix  # (m, n)
    M: sp.Matrix  # (n, n)
    C: sp.Matrix  # (n, n), Christoffel
    G: sp.Matrix  # (n, 1)

    @property
    def n(self) -> int:
        return self.symbols.n

    @property
    def m(self) -> int:
        return self.h.shape[0]


def christoffel_coriolis(M: sp.Matrix, q, qd) -> sp.Matrix:
    """``C_kj = sum_i 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) qd_i`` (Christoffel, 1st kind).

    Each ``dM/dq_i`` is taken once (``n`` derivatives of the symmetric ``M``) and then combined; the
    triple sum only adds and multiplies.
    """
    n = len(q)
    dM = [M.diff(qi) for qi in q]
    C = sp.zeros(n, n)
    for k in range(n):
        for j in range(n):
            C[k, j] = sp.expand(sum((dM[i][k, j] + dM[j][k, i] - dM[k][i, j]) * qd[i] for i in range(n)) / 2)
    return C


def time_derivative(expr: sp.Matrix, q, qd) -> sp.Matrix:
    """``d/dt expr(q) = sum_k d expr/dq_k * qd_k`` along a joint trajectory."""
    return sp.expand(sum((sp.diff(expr, qk) * qdk for qk, qdk in zip(q, qd, strict=True)), sp.zeros(*expr.shape)))


def point_mass_arm(
    name: str,
    symbols: ArmSymbols,
    parameters,
    kinematic_parameters,
    masses,
    h: sp.Matrix,
    gravity: sp.Matrix,
) -> SymbolicArm:
    """Derive M, C, G, J, J_dot of an arm whose links are point masses.

    Parameters
    ----------
    masses
        Sequence of ``(m_i, p_i)``: a mass symbol [kg] and its position ``p_i(q)`` [m] in the base
        frame, same dimension as ``gravity``.
    h
        Task position ``h(q)`` [m], an ``(m, 1)`` matrix.
    gravity
        Gravitational acceleration vector in the base frame [m/s^2] (zero vector: no gravity).
    """
    qv = sp.Matrix(symbols.q)
    n = len(symbols.q)
    M = sp.zeros(n, n)
    U = sp.Integer(0)
    for m_i, p_i in masses:
        Jp = p_i.jacobian(qv)
        M += m_i * (Jp.T * Jp)
        U += -m_i * (gravity.T * p_i)[0, 0]
    M = M.applyfunc(lambda e: sp.expand(sp.trigsimp(sp.expand(e))))
    G = sp.Matrix([sp.expand(sp.diff(U, qk)) for qk in symbols.q])
    return inertia_arm(name, symbols, parameters, kinematic_parameters, M, h, G)


def inertia_arm(
    name: str,
    symbols: ArmSymbols,
    parameters,
    kinematic_parameters,
    M: sp.Matrix,
    h: sp.Matrix,
    G: sp.Matrix | None = None,
) -> SymbolicArm:
    """An arm given by its inertia matrix ``M(q)`` (e.g. identified constants) and task map ``h(q)``.

    ``C`` is still derived from ``M`` by the Christoffel symbols, so Property 2 holds by construction;
    ``G`` defaults to zero (a horizontal plane).
    """
    q, qd = symbols.q, symbols.qd
    n = len(q)
    M = M.applyfunc(sp.expand)
    if (M - M.T).applyfunc(sp.expand) != sp.zeros(n, n):
        raise ValueError(f"{name}: the inertia matrix must be symmetric")
    J = h.jacobian(sp.Matrix(q)).applyfunc(sp.expand)
    return SymbolicArm(
        name=name,
        symbols=symbols,
        parameters=tuple(parameters),
        kinematic_parameters=tuple(kinematic_parameters),
        h=h.applyfunc(sp.expand),
        J=J,
        J_dot=time_derivative(J, q, qd),
        M=M,
        C=christoffel_coriolis(M, q, qd),
        G=sp.zeros(n, 1) if G is None else G.applyfunc(sp.expand),
    )


@dataclass(frozen=True)
class Interaction:
    """Symbols of an LTI operator (7) or environment (8) with ``M_i = m S, B_i = b S, K_i = k S``.

    ``sigma`` is -1 for the operator (force f_h = f_h* - (...)) and +1 for the environment.  ``S`` is the
    diagonal 0/1 selection of the task rows ``axes`` (None: every row, ``S = I``); the exogenous force
    ``f*`` acts along its own axes regardless.
    """

    kind: str  # "operator" or "environment"
    m: sp.Expr  # a symbol, or 0 when the scenario has no such term
    b: sp.Expr
    k: sp.Expr
    f_star: tuple[sp.Expr, ...]  # one entry per task axis; 0 on axes with no exogenous force
    axes: tuple[int, ...] | None = None  # task rows the impedance acts along; None: all

    @property
    def selection(self) -> tuple[float, ...]:
        """The diagonal of ``S``: 1.0 on the task rows the impedance acts along, 0.0 elsewhere."""
        m = len(self.f_star)
        return tuple(1.0 if self.axes is None or r in self.axes else 0.0 for r in range(m))

    @property
    def sigma(self) -> int:
        return -1 if self.kind == "operator" else +1

    @property
    def parameters(self) -> tuple[sp.Symbol, ...]:
        """The active (symbolic) terms, in the order m, b, k, f*_1, f*_2, ..."""
        return tuple(e for e in (self.m, self.b, self.k, *self.f_star) if isinstance(e, sp.Symbol))

    @property
    def is_free(self) -> bool:
        return not self.parameters

    @classmethod
    def make(
        cls,
        kind: str,
        task_dim: int,
        *,
        mass: bool = True,
        damping: bool = True,
        stiffness: bool = True,
        force_axes: tuple[int, ...] = (),
        axes: tuple[int, ...] | None = None,
    ) -> Interaction:
        """Symbols ``m_h, b_h, k_h, f_h1_star, ...`` (operator) or ``m_e, ...`` (environment).

        A term that is switched off is the constant 0, so that it does not appear as a parameter.
        ``axes``: the task rows along which ``m, b, k`` act (None or every row: all, ``S = I``).
        """
        if kind not in ("operator", "environment"):
            raise ValueError(f"interaction kind must be 'operator' or 'environment', got {kind!r}")
        s = "h" if kind == "operator" else "e"
        bad = [a for a in force_axes if not 0 <= a < task_dim]
        if bad:
            raise ValueError(f"force_axes must lie in [0, {task_dim - 1}] (task dimension {task_dim}), got {bad}")
        if axes is not None:
            axes = tuple(sorted(set(int(a) for a in axes)))
            if not axes or any(not 0 <= a < task_dim for a in axes):
                raise ValueError(
                    f"impedance axes must be a non-empty subset of [0, {task_dim - 1}] (task dimension {task_dim}), "
                    f"got {axes}"
                )
            if len(axes) == task_dim:
                axes = None  # every axis: the isotropic model, the same expressions

        def sym(name: str, on: bool) -> sp.Expr:
            return sp.Symbol(name, real=True) if on else sp.Integer(0)

        return cls(
            kind=kind,
            m=sym(f"m_{s}", mass),
            b=sym(f"b_{s}", damping),
            k=sym(f"k_{s}", stiffness),
            f_star=tuple(sym(f"f_{s}{i + 1}_star", i in force_axes) for i in range(task_dim)),
            axes=axes,
        )


@dataclass(frozen=True)
class CombinedModel:
    """The combined model (11) or (12): ``M qdd + C qd + G = tau``."""

    arm: SymbolicArm
    interaction: Interaction
    M: sp.Matrix
    C: sp.Matrix
    G: sp.Matrix

    @property
    def parameters(self) -> tuple[sp.Symbol, ...]:
        """All symbols the combined model depends on: robot, then operator/environment."""
        return self.arm.parameters + self.interaction.parameters


def combine(arm: SymbolicArm, interaction: Interaction) -> CombinedModel:
    """Fold the operator or environment model into the robot model, Section 2.4."""
    J, Jd, h = arm.J, arm.J_dot, arm.h
    it = interaction
    if it.is_free:  # nothing to fold in: keep the arm's expressions as they are
        return CombinedModel(arm, it, arm.M, arm.C, arm.G)
    f_star = sp.Matrix(it.f_star)
    if it.axes is None:  # S = I: the paper's isotropic operator or environment
        JS = J.T
    else:  # J^T S: the columns of J^T (rows of J) the impedance acts along
        JS = J.T * sp.diag(*(sp.Integer(int(w)) for w in it.selection))
    M = arm.M + it.m * (JS * J)
    C = arm.C + it.b * (JS * J) + it.m * (JS * Jd)
    G = arm.G + it.k * (JS * h) + it.sigma * (J.T * f_star)
    numeric = any(isinstance(a, sp.Float) for a in M.atoms(sp.Number))

    # trigsimp keeps symbolic models readable but is very slow on floating-point entries (a URDF)
    def expand(e):
        return sp.expand(e) if numeric else sp.expand(sp.trigsimp(sp.expand(e)))

    return CombinedModel(arm, it, M.applyfunc(expand), C.applyfunc(expand), G.applyfunc(expand))
