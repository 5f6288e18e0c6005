"""The numeric robot API: a compiled robot with its parameter values, NumPy arrays in and out.

::

    import teleadapt as ta
    robot = ta.load_robot("planar_three_link")      # a built-in name, or a URDF path
    robot.M(q), robot.C(q, qd), robot.G(q), robot.fk(q), robot.jacobian(q)
    robot.Y_d(q, qd, qdr, qddr) @ robot.theta_d      # == M qddr + C qdr + G

:func:`load_model` (``teleadapt.load_robot``) compiles a description; :func:`teleadapt.check.check_model`
checks the result.  SI units throughout: joint angles [rad], joint rates [rad/s], lengths [m], masses
[kg], torques [N m] (task coordinates in [m], or [px] for a camera's image space).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .models.description import DescriptionError, RobotDescription, urdf_description
from .models.model import ROBOTS, SideModel, side_model

__all__ = ["RobotModel", "load_description", "load_model"]


def load_description(
    spec: str | Path | RobotDescription, uncertain=None, task_axes=None, tip: str | None = None
) -> RobotDescription:
    """The :class:`RobotDescription` for a built-in robot name, a URDF path (with ``uncertain`` value
    names, ``task_axes`` and ``tip``, as in :func:`load_model`), or a description (returned as is)."""
    if isinstance(spec, RobotDescription):
        return spec
    spec = str(spec)
    if spec in ROBOTS:
        if tip is not None:
            raise DescriptionError("tip", f"{spec} is a built-in robot with its own tool point; --tip is for URDFs")
        if uncertain:
            raise DescriptionError(
                "uncertain",
                f"{spec} is a built-in robot whose datasheet declares its uncertain "
                f"values {list(ROBOTS[spec].parameter_names)}; --uncertain is for URDFs",
            )
        return ROBOTS[spec]
    path = Path(spec)
    try:
        exists = path.exists()
    except OSError as exc:  # a name the file system refuses (too long, ...)
        raise DescriptionError("description", f"cannot use the path {path}: {exc.strerror or exc}") from None
    if path.suffix.lower() == ".urdf" or exists:
        if not exists:
            raise DescriptionError("description", f"file not found: {path}")
        return urdf_description(path, uncertain, task_axes=task_axes, tip=tip)
    raise DescriptionError("description", f"{spec!r} is neither a built-in robot ({sorted(ROBOTS)}) nor a URDF file")


@dataclass
class RobotModel:
    """A compiled robot with its parameter values: NumPy arrays in, NumPy arrays out.

    Made by :func:`load_model` (``teleadapt.load_robot``).  Every method takes joint angles ``q`` [rad]
    of shape ``(n,)`` and joint rates ``qd`` [rad/s] (``qdr`` [rad/s], ``qddr`` [rad/s^2] for the
    regressor's reference motion) and returns:

    ``fk(q)``
        ``(m,)`` task position [m] (image coordinates [px] for a camera's task space).
    ``jacobian(q)``, ``jacobian_dot(q, qd)``
        ``(m, n)`` task Jacobian ``dh/dq`` [m/rad] and its time derivative [m/(rad s)].
    ``M(q)``, ``C(q, qd)``, ``G(q)``
        ``(n, n)`` inertia [kg m^2], ``(n, n)`` Coriolis/centrifugal [kg m^2/s] and ``(n,)`` gravity
        torques [N m] of the model (the robot alone unless loaded with an active interaction).
    ``Y_d(q, qd, qdr, qddr)``
        ``(n, p_d)`` dynamic regressor: ``Y_d @ theta_d == M qddr + C qdr + G`` [N m].
    ``Y_k(q, qd)``
        ``(m, w)`` kinematic regressor: ``Y_k @ theta_k == J qd`` [m/s].

    Attributes
    ----------
    description : RobotDescription
        What was compiled (parameters, units, task labels).
    side : SideModel
        The compiled kernels (:mod:`teleadapt.models.model`).
    values : dict of str to float
        Parameter values, SI units (the datasheet's nominal values unless given to :func:`load_model`).
    gravity : float
        Gravitational acceleration [m/s^2] along the robot's gravity direction (0 for a horizontal robot).
    parameterization : str
        ``"paper"``, ``"grouped"`` or ``"base"`` (see :data:`teleadapt.models.model.PARAMETERIZATIONS`).
    theta_d, theta_k : numpy.ndarray
        Dynamic ``(p_d,)`` and kinematic ``(w,)`` parameter vectors at ``values`` (mixed SI units).
    """

    description: RobotDescription
    side: SideModel
    values: dict[str, float]
    gravity: float
    parameterization: str = "base"
    p: np.ndarray = field(init=False)

    def __post_init__(self):
        self.p = self.side.parameter_vector(self.values)

    @property
    def n(self) -> int:
        return self.side.n

    @property
    def m(self) -> int:
        return self.side.m

    @property
    def theta_d(self) -> np.ndarray:
        return self.side.theta_d(self.p)

    @property
    def theta_k(self) -> np.ndarray:
        return self.side.theta_k(self.p)

    # The compiled kernels return a one-column matrix as a vector (a 1-DOF arm's M is (1,)); these
    # methods always give the shapes documented above.
    def fk(self, q):
        return self.side.h(np.asarray(q, float), self.p).reshape(self.m)

    def jacobian(self, q):
        return self.side.J(np.asarray(q, float), self.p).reshape(self.m, self.n)

    def jacobian_dot(self, q, qd):
        return self.side.J_dot(np.asarray(q, float), np.asarray(qd, float), self.p).reshape(self.m, self.n)

    def M(self, q):
        return self.side.M(np.asarray(q, float), self.p).reshape(self.n, self.n)

    def C(self, q, qd):
        return self.side.C(np.asarray(q, float), np.asarray(qd, float), self.p).reshape(self.n, self.n)

    def G(self, q):
        return self.side.G(np.asarray(q, float), self.p).reshape(self.n)

    def Y_d(self, q, qd, qdr, qddr):
        return self.side.Y_d(*(np.asarray(a, float) for a in (q, qd, qdr, qddr))).reshape(self.n, self.side.p_d)

    def Y_k(self, q, qd):
        return self.side.Y_k(np.asarray(q, float), np.asarray(qd, float)).reshape(self.m, self.side.w)

    def base_parameters(self) -> list[str]:
        """Which physical combination each entry of ``theta_d`` is."""
        dyn = self.side.dynamic
        if hasattr(dyn, "describe"):
            return dyn.describe()
        return [f"theta_{i + 1} = {t}" for i, t in enumerate(dyn.theta)]


def load_model(
    spec,
    uncertain=None,
    *,
    gravity: float = 9.81,
    kind: str = "environment",
    active=(False, False, False),
    parameterization: str = "base",
    values: dict[str, float] | None = None,
    task_axes=None,
    tip: str | None = None,
) -> RobotModel:
    """Compile a robot into NumPy functions of ``q`` [rad] and ``qd`` [rad/s] (``teleadapt.load_robot``).

    Parameters
    ----------
    spec : str, pathlib.Path or RobotDescription
        A built-in robot name (``sorted(teleadapt.models.model.ROBOTS)``), a URDF file, or a description.
    uncertain : sequence of str, optional
        URDF only: which values are uncertain parameters (groups ``"inertial"``, ``"translations"``,
        ``"tool"``, or names ``"link2.mass"``, ``"elbow.x"``); default: every link's inertial parameters and
        the tool offset.  Every value the dynamics depend on must be uncertain.
    gravity : float, default 9.81
        Gravitational acceleration [m/s^2] along the robot's gravity direction; ignored (0) for a robot
        without one (a horizontal planar arm).
    kind : {"environment", "operator"}
        Which side's interaction terms the model carries (slave/environment or master/operator).
    active : tuple of 3 bool, default (False, False, False)
        Whether the interaction's mass, damping and stiffness terms are included; by default the robot
        alone.  Active terms take representative values: 2 kg, 5 N s/m, 50 N/m.
    parameterization : {"base", "grouped", "paper"}
        Which dynamic parameter vector ``theta_d`` the regressor ``Y_d`` multiplies.
    values : dict of str to float, optional
        Parameter values in SI units (m, kg, kg m^2, ...); missing ones are the datasheet's nominal values.
    task_axes : sequence of int, optional
        URDF only: tool coordinates forming the task space (0, 1, 2 for x, y, z); default all three.
    tip : str, optional
        URDF only: the link whose frame origin is the tool point (the chain runs from the root to it);
        default: the end of the longest chain of revolute joints.

    Returns
    -------
    RobotModel
        ``fk``, ``jacobian``, ``M``, ``C``, ``G``, ``Y_d``, ``Y_k``, ``theta_d``, ``theta_k``.

    Raises
    ------
    teleadapt.models.description.DescriptionError
        An unknown name, a missing file, or an inconsistent description (naming the offending field).

    Examples
    --------
    >>> import teleadapt as ta
    >>> robot = ta.load_robot("two_link_planar")
    >>> robot.M([0.3, 1.2]).shape
    (2, 2)
    """
    desc = load_description(spec, uncertain, task_axes, tip)
    if not desc.gravity_direction:
        gravity = 0.0  # a horizontal robot
    side = side_model(desc, kind, gravity=gravity, active=active, parameterization=parameterization)
    vals = desc.values(values)
    for name, v in zip(
        ("m_e", "b_e", "k_e") if kind == "environment" else ("m_h", "b_h", "k_h"), (2.0, 5.0, 50.0), strict=True
    ):
        vals.setdefault(name, v)  # a representative operator/environment when its terms are active
    return RobotModel(desc, side, vals, gravity, parameterization or "base")
