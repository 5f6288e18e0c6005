"""One live teleoperation run that a person drives: the compiled loop, advanced in chunks, with a hand.

A :class:`LiveSession` owns the compiled buffers of a sampled scenario (:mod:`teleadapt.fast.engine`)
and advances them with the loop's resumable ``live_advance`` (the same sample as a batch run).  The
mouse puts the person's hand at ``x_hand``; the hand holds the master's tool through a spring-damper,
``f_hand = k_hand (x_hand - x_m) - b_hand xd_m`` [N], applied to the true master as ``J^T f_hand`` at
every integration stage.  It is a spring of the arm's own space (300 N/m by default): a task measured in
another unit (a camera's pixels) gets the same spring in that unit (:func:`task_scale`).  The controllers
do not model it: to them it is the operator's exogenous force ``f_h*`` of (7) (the scenario's own
operator impedance, if any, stays in the model and the plant; its scripted ``f_h*(t)`` is left out).
Reading the mouse as the intent ``f_h* = k_h x_hand`` of a *modelled* operator spring instead makes the
master overshoot the hand: the law compensates the operator's spring it has estimated, so the hand's
pull meets almost no restoring force (measured: a 5 cm move of the hand carried both arms 15 cm).

Everything the page may change goes through :meth:`LiveSession.apply`, which validates it
(:class:`PlayError` names the field and the allowed range) before anything changes: the controller
(rewritten into the law's slots, the estimates kept), the one-way delay, the gains ``alpha``, ``K``
(both sides) and the kinematic adaptation gain ``L_k``.  Pacing against the wall clock is the server's
(:mod:`teleadapt.play.server`); this class knows only samples.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from ..interaction.forces import ZeroForce
from ..scenarios.catalog import BUILTIN_SCENARIOS, builtin_path
from ..scenarios.schema import ScenarioError, load_scenario
from ..sim.result import force_unit
from .geometry import ArmDrawing

__all__ = [
    "CONTROLLERS",
    "LIMITS",
    "LiveSession",
    "PlayError",
    "Unscripted",
    "default_scenario_path",
    "load_play_scenario",
    "task_scale",
]

#: The controllers a page may select.
CONTROLLERS = ("proposed", "baseline", "delay_robust")
#: What the page may set: ``(low, high)``, inclusive, in the units named.
LIMITS = {
    "delay_ms": (0.0, 500.0),  # one-way delay of each direction [ms]
    "alpha": (0.05, 20.0),  # [1/s]
    "K": (1.0, 2000.0),  # feedback gain, both sides [N m s/rad per task unit, as gains.K_m]
    "L_k": (0.0, 100.0),  # kinematic adaptation gain, both sides
}
#: Largest distance [task unit] between master and slave before a run is called diverged (stopped and
#: reported; reset starts it again), for a robot drawn without a chain; with one it is the arm's reach.
DIVERGED_ERROR = 10.0
HAND_K, HAND_B = 300.0, 10.0  # the hand's spring [N/m] and damper [N s/m] by default, in the arm's space
#: The force [N] the page draws as an arrow 30 % of the view's half width.
FORCE_FULL = 50.0
_RING = 1024  # messages kept per sender: more than the largest delay in samples (500 ms at 1 kHz)
_SHOWN = 60  # characters of a refused value quoted back to the page


def _shown(value) -> str:
    """``repr(value)``, cut to :data:`_SHOWN` characters: an error quotes what it refused, boundedly."""
    text = repr(value)
    return text if len(text) <= _SHOWN else text[: _SHOWN - 3] + "..."


def _finite(obj):
    """``obj`` (dicts, lists, numbers) with every NaN or infinity replaced by None."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


class PlayError(ValueError):
    """A value from the page that cannot be used: ``field`` and a message with the allowed range."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field, self.message = field, message


def default_scenario_path() -> Path:
    """The playground's own scenario: two planar arms, the slave before a wall (``play/data``)."""
    return Path(__file__).parent / "data" / "playground.toml"


def load_play_scenario(name_or_file: str | None):
    """The scenario ``teleadapt play --scenario`` names: a built-in name, a TOML file, or the default."""
    if name_or_file is None:
        return load_scenario(default_scenario_path())
    if name_or_file in BUILTIN_SCENARIOS:
        return load_scenario(builtin_path(name_or_file))
    path = Path(name_or_file)
    if not path.is_file():
        raise ScenarioError(
            "--scenario", f"{name_or_file!r} is neither a built-in scenario {list(BUILTIN_SCENARIOS)} nor a file"
        )
    return load_scenario(path)


@dataclasses.dataclass(frozen=True)
class Unscripted(ZeroForce):
    """The operator's exogenous force once a person is the operator: nothing scripted (the plant's hand
    spring is the person), but along the axes ``along`` that the scenario scripted a push on.  The side
    model keeps its ``f_h*`` parameters there (the entries ``f_h* l_j`` of ``theta_d``), so the scenario's
    parameterization and its ``theta_hat_d0`` stand, and the law estimates the hand's steady pull as it
    estimated the script's."""

    along: tuple[int, ...] = ()

    @property
    def axes(self) -> tuple[int, ...]:
        return self.along


def _playable(sc):
    """``sc`` as the playground runs it: sampled at its rate, on the analytic plant, resolved; ScenarioError
    naming what the playground cannot drive."""
    from ..fast.engine import as_sampled
    from ..sim.build import resolve_scenario

    if sc.plant.kind != "analytic":  # the compiled engine integrates the analytic plant (a wall stays a wall)
        sc = dataclasses.replace(sc, plant=dataclasses.replace(sc.plant, kind="analytic"))
    # the person is the operator: the file's own f_h*(t) (a push the paper's studies script) is left out
    # of the plant, not of the model (its axes stay: the same parameters, the same theta_hat_d0)
    scripted = sc.master.interaction.force
    it = dataclasses.replace(sc.master.interaction, force=Unscripted(sc.master.robot.m, scripted.axes))
    sc = dataclasses.replace(sc, master=dataclasses.replace(sc.master, interaction=it))
    return resolve_scenario(as_sampled(sc))


def task_scale(drawing: ArmDrawing | None) -> float:
    """Task units per metre of the arm's space [task unit/m]: the geometric mean of the singular values of
    the task map ``S`` (1 for a task in metres; Example 3's camera: ``f beta / (z - f)`` = 806 px/m).

    The hand is a spring of the arm's space: ``k`` [N/m] there is ``k / s^2`` per task unit squared (and
    its damper ``b / s^2``), the same spring measured in pixels, since a task force is the arm's force
    divided by ``s`` and a task displacement the arm's times ``s`` (the camera scenario's gains are scaled
    the same way).  That is exact for a map that scales every direction alike (a camera with
    ``beta1 = beta2``); for another it is the spring of the mean scale.  A fixed default per unit would
    not know the camera (its scale is a parameter of the scenario).  A robot drawn without a chain:
    1, its task taken as metres."""
    if drawing is None:
        return 1.0
    sv = np.linalg.svd(drawing.S, compute_uv=False)
    return float(np.exp(np.mean(np.log(sv))))


@dataclasses.dataclass
class Settings:
    """What the page has set (SI units but ``delay_ms``)."""

    controller: str
    delay_ms: float
    alpha: float
    K: float
    L_k: float


class LiveSession:
    """A live run of scenario ``sc`` under the controllers of :data:`CONTROLLERS`.

    ``advance(steps)`` runs ``steps`` samples of ``dt`` [s]; ``frame()`` is what the page draws.  After a
    failure (singular ``J_hat``, a non-finite state, or master and slave further apart than the arm's
    reach) ``status`` is ``"failed"`` and ``failure`` says when and why; :meth:`reset` starts again.
    ``hand_k`` [N/m] and ``hand_b`` [N s/m] are the hand's spring and damper in the master's space;
    ``hand_k_task``, ``hand_b_task`` the same in the task's unit (:func:`task_scale`).
    The scenario's own gains stay as they are (matrices, per side) until the page sets one; a gain set
    from the page is ``value * I`` on both sides.
    """

    def __init__(self, sc, controller: str = "proposed", hand_k: float = HAND_K, hand_b: float = HAND_B):
        from ..fast.engine import _prepare

        self.scenario = _playable(sc)
        sc = self.scenario
        self.dt = sc.timing.dt
        self.substeps = sc.timing.substeps
        for name, v in (("hand_k", hand_k), ("hand_b", hand_b)):
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
                raise PlayError(name, f"must be a finite number >= 0, got {_shown(v)}")
        self.hand_k, self.hand_b = float(hand_k), float(hand_b)
        self._prepared: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._set_by_page: set[str] = set()  # the gains the page has set (written into every reset)
        self.settings = Settings(
            controller=self._check_controller(controller),
            delay_ms=0.0,
            alpha=float(sc.gains["alpha_m"]),
            K=float(np.mean(np.diag(np.atleast_2d(sc.gains["K_m"])))),
            L_k=float(np.mean(np.diag(np.atleast_2d(sc.gains["L_mk"])))),
        )
        self._drawings = []
        for spec in (sc.master, sc.slave):
            chain = spec.robot.chain
            self._drawings.append(None if chain is None else ArmDrawing(chain, spec.robot.values(spec.parameters)))
        self.reach = max([d.reach for d in self._drawings if d is not None], default=DIVERGED_ERROR)
        self.task_scale = task_scale(self._drawings[0])  # [task unit/m] of the master, whom the hand holds
        self.hand_k_task = self.hand_k / self.task_scale**2  # [N/m / (task unit/m)^2]
        self.hand_b_task = self.hand_b / self.task_scale**2
        self.loop, self.sm, self.ss, _, _, bm, bs = _prepare(sc, self.settings.controller)
        self._prepared[self.settings.controller] = (bm, bs)
        self.task_labels = tuple(sc.master.robot.task_labels)
        self.task_unit = sc.task_unit
        self.reset()

    # -- set-up ---------------------------------------------------------------------------------------
    @staticmethod
    def _check_controller(name) -> str:
        if name not in CONTROLLERS:
            raise PlayError("controller", f"must be one of {list(CONTROLLERS)}, got {_shown(name)}")
        return name

    def _law_buffers(self, controller: str):
        """Fresh buffers of both sides under ``controller`` (cached per controller, copied)."""
        from ..fast.engine import _prepare

        if controller not in self._prepared:
            _, _, _, _, _, bm, bs = _prepare(self.scenario, controller)
            self._prepared[controller] = (bm, bs)
        bm, bs = self._prepared[controller]
        return bm.copy(), bs.copy()

    def reset(self) -> None:
        """Start again from the scenario's initial state (the settings are kept); the hand at the master's tool."""
        self.bm, self.bs = self._law_buffers(self.settings.controller)
        self._write_gains()
        self.msg_m, self.msg_s = np.empty(2 * self.sm.MT), np.empty(2 * self.ss.MT)
        self.ring_m, self.ring_s = np.zeros((_RING, 2 * self.sm.MT)), np.zeros((_RING, 2 * self.ss.MT))
        self.held = np.full(2, -1, np.int64)
        self.loop.live_init(self.bm, self.bs, self.msg_m, self.msg_s)
        self.k = 0
        self.status: str = "running"
        self.failure: str | None = None  # what the page says: when, why, and to press reset
        self.failure_cause: str | None = None  # when and why
        self.x0_m = self.view(self.bm, self.sm, "x_true").copy()
        self.hand = self.x0_m.copy()
        self._set_hand_force()

    @staticmethod
    def view(b: np.ndarray, mod, name: str) -> np.ndarray:
        from ..fast.layout import slot  # with the compiled engine, loaded on first use

        return slot(b, mod, name)

    def _write_gains(self) -> None:
        """The gains the page has set, into both sides' law slots (``value * I`` for a matrix)."""
        s = self.settings
        for b, mod in ((self.bm, self.sm), (self.bs, self.ss)):
            if "alpha" in self._set_by_page:
                self.view(b, mod, "alpha")[:] = s.alpha
            if "K" in self._set_by_page:
                self.view(b, mod, "K")[:] = (s.K * np.eye(mod.MT)).ravel()
            if "L_k" in self._set_by_page:
                self.view(b, mod, "L_k")[:] = (s.L_k * np.eye(mod.W)).ravel()

    def _set_hand_force(self) -> None:
        """The hand's spring-damper into the master's buffer (the plant's ``hand_*`` slots)."""
        b, mod = self.bm, self.sm
        self.view(b, mod, "hand_on")[:] = 1.0
        self.view(b, mod, "hand_x")[:] = self.hand
        self.view(b, mod, "hand_k")[:] = self.hand_k_task
        self.view(b, mod, "hand_b")[:] = self.hand_b_task

    # -- what the page may change --------------------------------------------------------------------
    def set_hand(self, x) -> None:
        """Put the hand at ``x`` [task unit] (validated: finite, ``m`` numbers, within reach of the start)."""
        try:
            v = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            raise PlayError("hand", f"must be {self.sm.MT} numbers, got {_shown(x)}") from None
        if v.shape != (self.sm.MT,) or not np.all(np.isfinite(v)):
            raise PlayError("hand", f"must be {self.sm.MT} finite numbers, got {_shown(x)}")
        if np.linalg.norm(v - self.x0_m) > 2.0 * self.reach:
            raise PlayError("hand", f"must lie within {2.0 * self.reach:g} {self.task_unit} of the start")
        self.hand = v
        self._set_hand_force()

    def apply(self, field: str, value) -> None:
        """Set one of the page's controls (see :data:`LIMITS`, :data:`CONTROLLERS`); PlayError if invalid."""
        if field == "controller":
            name = self._check_controller(value)
            self._switch_controller(name)
            return
        if field not in LIMITS:
            raise PlayError(field, f"unknown setting; the page may set controller, {', '.join(LIMITS)}")
        low, high = LIMITS[field]
        if isinstance(value, bool) or not isinstance(value, int | float | str):
            raise PlayError(field, f"must be a number in [{low:g}, {high:g}], got {_shown(value)}")
        try:
            v = float(value)
        except ValueError:
            raise PlayError(field, f"must be a number in [{low:g}, {high:g}], got {_shown(value)}") from None
        if not (math.isfinite(v) and low <= v <= high):
            raise PlayError(field, f"must be a number in [{low:g}, {high:g}], got {_shown(value)}")
        setattr(self.settings, field, v)
        if field != "delay_ms":
            self._set_by_page.add(field)
            self._write_gains()

    def _switch_controller(self, name: str) -> None:
        """Rewrite the law's configuration slots for ``name``; state and estimates carry on."""
        fresh_m, fresh_s = self._law_buffers(name)
        for b, fresh, mod in ((self.bm, fresh_m, self.sm), (self.bs, fresh_s, self.ss)):
            for slot in ("adapt_kinematics", "nominal_task", "peer_feedforward", "kinematic_prediction"):
                self.view(b, mod, slot)[:] = self.view(fresh, mod, slot)
        self.settings.controller = name
        self._write_gains()

    # -- running ---------------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulated time [s]."""
        return self.k * self.dt

    def delay_samples(self) -> int:
        """The one-way delay in samples (at least one: the sampled loop's own one-sample channel)."""
        return max(1, round(self.settings.delay_ms * 1e-3 / self.dt))

    def advance(self, steps: int) -> int:
        """Run ``steps`` samples (none once failed); returns the samples done."""
        if self.status != "running" or steps <= 0:
            return 0
        d = self.delay_samples()
        status, done = self.loop.live_advance(
            self.bm, self.bs, self.k, int(steps), self.dt, self.substeps, d, d,
            self.ring_m, self.ring_s, self.msg_m, self.msg_s, self.held,
        )  # fmt: skip
        self.k += int(done)
        if status != self.loop.OK:
            why = (
                "the estimated Jacobian became singular"
                if status == self.loop.SINGULAR
                else "the state became non-finite"
            )
            self._fail(why)
        else:
            e = self.view(self.bm, self.sm, "x_true") - self.view(self.bs, self.ss, "x_true")
            if not np.linalg.norm(e) < self.reach:
                self._fail(f"master and slave are more than {self.reach:g} {self.task_unit} (the reach) apart")
        return int(done)

    def _fail(self, why: str) -> None:
        self.status = "failed"
        self.failure_cause = f"t = {self.t:.3f} s: {why} under {self.settings.controller}"
        self.failure = f"{self.failure_cause}; press reset"

    # -- what the page draws -------------------------------------------------------------------------
    def _points(self, side: int, b, mod) -> list:
        drawing = self._drawings[side]
        x = self.view(b, mod, "x_true")
        if drawing is None:  # no chain to draw: the tool point only
            return [x.tolist()]
        return drawing.points(self.view(b, mod, "q")).tolist()

    def frame(self) -> dict:
        """The state as JSON-ready numbers: positions [task unit], forces [N], estimates, status (a number
        that is not finite, after a failure, is None: JSON has no NaN)."""
        return _finite(self._frame())

    def _frame(self) -> dict:
        bm, bs, sm, ss = self.bm, self.bs, self.sm, self.ss
        x_m, x_s = self.view(bm, sm, "x_true"), self.view(bs, ss, "x_true")
        xd_m = self.view(bm, sm, "xd_true")
        f_h = self.hand_k_task * (self.hand - x_m) - self.hand_b_task * xd_m  # the hand's pull on the master
        f_e = self._environment_force()
        return {
            "t": self.t,
            "status": self.status,
            "failure": self.failure,
            "controller": self.settings.controller,
            "settings": dataclasses.asdict(self.settings),
            "hand": self.hand.tolist(),
            "master": self._side_frame(0, bm, sm, x_m),
            "slave": self._side_frame(1, bs, ss, x_s),
            "f_h": f_h.tolist(),
            "f_e": f_e.tolist(),
            "contact": bool(np.any(f_e != 0.0)) if self.wall is not None else None,
            "error": float(np.linalg.norm(x_m - x_s)),
        }  # fmt: skip

    def _side_frame(self, side: int, b, mod, x) -> dict:
        theta_hat_k = self.view(b, mod, "theta_hat_k").tolist()
        return {"points": self._points(side, b, mod), "x": x.tolist(), "theta_hat_k": theta_hat_k}

    @property
    def wall(self) -> dict | None:
        """The slave's wall, if the scenario has one: ``axis`` (index), ``side`` (+1/-1), ``position``."""
        if "wall_on" not in self.ss.LAYOUT or not self.view(self.bs, self.ss, "wall_on")[0] > 0.0:
            return None
        return {
            "axis": int(self.view(self.bs, self.ss, "wall_axis")[0]),
            "side": float(self.view(self.bs, self.ss, "wall_side")[0]),
            "position": float(self.view(self.bs, self.ss, "wall_position")[0]),
        }

    def _environment_force(self) -> np.ndarray:
        """``f_e`` [N], the slave's force on its environment: the wall's contact force, else (8)'s spring."""
        if self.wall is not None:
            return self.view(self.bs, self.ss, "wall_force").copy()
        m_e, b_e, k_e = self.view(self.bs, self.ss, "impedance")
        x, xd = self.view(self.bs, self.ss, "x_true"), self.view(self.bs, self.ss, "xd_true")
        S = self.view(self.bs, self.ss, "impedance_axes")
        f_star = self.view(self.bs, self.ss, "force_constant")
        return f_star + S * (b_e * xd + k_e * x)

    def describe(self) -> dict:
        """What the page needs once: names, sizes, limits, the wall and a view box [task unit]."""
        pts = np.array(self._points(0, self.bm, self.sm) + self._points(1, self.bs, self.ss))
        center = pts[0] if self._drawings[0] is not None else self.x0_m
        reach = [d.reach for d in self._drawings if d is not None]
        half = 1.15 * max(reach + [float(np.abs(pts - center).max()), 1e-3])
        return {
            "scenario": self.scenario.name,
            "title": self.scenario.title,
            "controllers": list(CONTROLLERS),
            "limits": {k: list(v) for k, v in LIMITS.items()},
            "task_labels": list(self.task_labels),
            "task_unit": self.task_unit,
            "dof": [self.sm.N, self.ss.N],
            "rate_hz": 1.0 / self.dt,
            "hand_k": self.hand_k,
            "force_unit": force_unit(self.task_unit),
            "force_full": FORCE_FULL / self.task_scale,  # [force unit]: FORCE_FULL newtons in the arm's space
            "wall": self.wall,
            "theta_k_true": [
                [float(v) for v in spec.robot.theta_k_values(spec.parameters)]
                for spec in (self.scenario.master, self.scenario.slave)
            ],
            "view": {"center": center.tolist(), "half": float(half)},
        }
