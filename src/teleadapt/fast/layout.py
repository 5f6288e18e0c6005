"""The layout of a compiled side's flat buffer, declared once, in Python.

Everything of one side of the compiled engine (:mod:`teleadapt.fast.side_template`) lives in one flat
float64 buffer.  :data:`SLOTS` lists its slots in buffer order: the constant the compiled code indexes
with, the name the Python side fills and reads (:func:`teleadapt.fast.engine.side_buffer`,
:class:`teleadapt.fast.controller.CompiledState`, :mod:`teleadapt.play`), and the shape in the side's
dimensions (matrices row-major).  :func:`side_layout` gives the offsets for one side's dimensions and
:func:`layout_source` the module text that :func:`teleadapt.fast.codegen.side_module_source` writes in
front of the template, so the template uses constants and defines none.  :data:`BATCH_METRICS` is the
layout of the compiled loop's per-run results (:func:`metrics_source`).

Dimensions (:func:`dimensions`): ``N`` joints, ``MT`` task axes, ``PD`` dynamic and ``W`` kinematic
parameters, ``NP`` physical values, ``NI = max(N, MT)`` (the larger of the two inverses), ``PW_MAX``
knots of a piecewise-linear force, ``RW`` numbers of scratch of the RNEA path's kernels.  Units are
those of :mod:`teleadapt.control.peb` and :mod:`teleadapt.sim.plant` (SI; task unit m, or px in image
space).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from ..analysis.metrics import RUN_METRICS

__all__ = [
    "BATCH_METRICS",
    "PW_MAX",
    "SLOTS",
    "dimensions",
    "layout_source",
    "metrics_source",
    "side_layout",
    "slot",
]

#: The compiled loop's result per run, in order: :data:`teleadapt.analysis.metrics.RUN_METRICS`, then
#: ``diverged`` (1.0 when the run failed: singular Jacobian estimate or non-finite state; its metrics are
#: NaN) and ``samples`` (samples done).
BATCH_METRICS = (*RUN_METRICS, "diverged", "samples")

#: The most knots of a piecewise-linear force f*(t) the compiled engine takes.
PW_MAX = 32

#: ``(constant, name, shape)`` of every slot, in buffer order; a shape entry is a number, a dimension
#: name or ``"NI+1"``, ``"2NI"``, ``"N+1"``.
SLOTS: tuple[tuple[str, str, tuple[int | str, ...]], ...] = (
    # configuration: gains and options of the law (teleadapt.control.peb)
    ("ALPHA", "alpha", ()),  # alpha [1/s] of (18)
    ("K_N", "null_space_gain", ()),  # k_N of z = -k_N (q - q_null), m < n
    ("K_D", "joint_damping", ()),  # k_D [N m s/rad]
    ("ADAPT", "adapt_kinematics", ()),  # 1.0: (28)-(29) on, 0.0: off
    ("NOMINAL", "nominal_task", ()),  # 1.0: x from the nominal kinematics ([6]'s baseline_nominal)
    ("EPS", "inverse_epsilon", ()),  # damped inverse's epsilon; 0: the exact inverse
    ("LAM", "inverse_lambda_max", ()),  # damped inverse's lambda_max
    ("A_V", "a_v", ()),  # velocity filter pole (control.sampled)
    ("A_A", "a_a", ()),  # acceleration filter pole
    ("PEER", "peer_filtered", ()),  # 1.0: the peer's acceleration filtered, 0.0: zero
    ("DT", "dt", ()),  # sample period [s]
    ("K", "K", ("MT", "MT")),
    ("L_D", "L_d", ("PD", "PD")),
    ("L_K", "L_k", ("W", "W")),
    ("L_D_INV", "L_d_inv", ("PD", "PD")),  # for the Lyapunov function only
    ("L_K_INV", "L_k_inv", ("W", "W")),
    ("Q_NULL", "q_null", ("N",)),  # [rad]
    ("PROJ_D", "projection_d", ()),  # 1.0: Remark 1's projection of theta_hat_d into [low, high]
    ("PD_LO", "theta_d_low", ("PD",)),
    ("PD_HI", "theta_d_high", ("PD",)),
    ("PROJ_K", "projection_k", ()),
    ("PK_LO", "theta_k_low", ("W",)),
    ("PK_HI", "theta_k_high", ("W",)),
    ("SAT", "saturate", ()),  # 1.0: |tau_i| <= tau_max_i
    ("TAU_MAX", "tau_max", ("N",)),  # [N m]
    ("FF", "peer_feedforward", ()),  # 1.0: the paper's (18); 0.0: delay_robust, xd_r = -alpha dx (docs/delay.md)
    ("KPRED", "kinematic_prediction", ()),  # 1.0: kinematic update on xd - J_hat qd (delay_robust); 0.0: (28)
    # plant: true values; exogenous force f*(t) = F_C + F_A (1 - cos(F_OMEGA t)) on the slots F_IDX of p
    ("P", "p", ("NP",)),
    ("F_IDX", "force_index", ("MT",)),
    ("F_C", "force_constant", ("MT",)),  # [N]
    ("F_A", "force_amplitude", ("MT",)),  # [N]
    ("F_OMEGA", "force_omega", ()),  # [rad/s]
    # a piecewise-linear f*(t) (interaction.forces.PiecewiseLinearForce, np.interp): PW_N knots (0: none) at
    # PW_T [s], values row-major (knot, axis) [N]; f*(t) = interpolated + F_C
    ("PW_N", "force_pw_count", ()),
    ("PW_T", "force_pw_times", ("PW_MAX",)),
    ("PW_V", "force_pw_values", ("PW_MAX", "MT")),
    ("B_V", "viscous", ("N",)),  # viscous friction [N m s/rad] (sim.friction)
    ("F_COUL", "coulomb", ("N",)),  # Coulomb friction [N m]
    ("V_C", "v_c", ()),  # its smoothing speed [rad/s]
    ("IMP", "impedance", (3,)),  # (m, b, k) of the operator (7) or environment (8)
    ("OPERATOR", "operator", ()),  # 1.0: master side (7), 0.0: slave (8)
    ("IMP_AXES", "impedance_axes", ("MT",)),  # S's diagonal: 1.0 on the task axes m, b, k act along
    # a penalty wall (sim.contact.PenaltyWall): on (1.0) or not, task axis index, side (+1/-1), face position
    # [m], k [N/m], b [N s/m], Coulomb coefficient, friction smoothing speed [m/s]
    ("WALL_ON", "wall_on", ()),
    ("WALL_AXIS", "wall_axis", ()),
    ("WALL_SIDE", "wall_side", ()),
    ("WALL_POS", "wall_position", ()),
    ("WALL_K", "wall_k", ()),
    ("WALL_B", "wall_b", ()),
    ("WALL_MU", "wall_friction", ()),
    ("WALL_VC", "wall_v_c", ()),
    ("WALL_F", "wall_force", ("MT",)),  # f_e [N] of the wall at the sample state (true_task)
    # the wall's scratch: task position, velocity, Jacobian and force at an RK4 stage
    ("WALL_XS", "wall_x_stage", ("MT",)),
    ("WALL_XDS", "wall_xd_stage", ("MT",)),
    ("WALL_JS", "wall_J_stage", ("MT", "N")),
    ("WALL_FS", "wall_f_stage", ("MT",)),
    # sensors (sim.plant.SensorModel)
    ("ENC", "encoder_step", ()),  # [rad]; 0: no quantization
    ("J_NOISE", "joint_noise_std", ()),  # [rad]
    ("T_NOISE", "task_noise_std", ()),  # [task unit]
    ("MEAS_VEL", "measure_velocity", ()),  # 1.0: velocities are measured, 0.0: filtered differences
    # controller state (control.sampled.SampledState)
    ("TH_D", "theta_hat_d", ("PD",)),
    ("TH_K", "theta_hat_k", ("W",)),
    ("Q_PREV", "q_prev", ("N",)),
    ("QD_EST", "qd_est", ("N",)),
    ("X_PREV", "x_prev", ("MT",)),
    ("XD_SEN", "xd_sensor", ("MT",)),
    ("X_EST", "x_est", ("MT",)),  # X_EST and XD_EST adjacent: the message a side sends
    ("XD_EST", "xd_est", ("MT",)),
    ("XD_PP", "xd_peer_prev", ("MT",)),
    ("XDD_PE", "xdd_peer_est", ("MT",)),
    ("TAU", "tau", ("N",)),
    ("FIRST", "first", ()),
    # one sample's measurement and the peer's message
    ("M_Q", "meas_q", ("N",)),
    ("M_X", "meas_x", ("MT",)),
    ("M_QD", "meas_qd", ("N",)),
    ("M_XD", "meas_xd", ("MT",)),
    ("M_XP", "meas_x_peer", ("MT",)),
    ("M_XDP", "meas_xd_peer", ("MT",)),
    # the law's terms (control.peb.Workspace) and their scratch
    ("DX", "dx", ("MT",)),
    ("DXD", "dxd", ("MT",)),
    ("E", "e", ("MT",)),
    ("XD_R", "xd_r", ("MT",)),
    ("TM", "tmp_m", ("MT",)),
    ("TM2", "tmp_m2", ("MT",)),
    ("J_HAT", "J_hat", ("MT", "N")),
    ("J_HAT_DOT", "J_hat_dot", ("MT", "N")),
    ("J_TMP", "J_tmp", ("MT", "N")),
    ("J_INV", "J_hat_inv", ("N", "MT")),
    ("A", "A", ("N", "MT")),
    ("Y_K", "Y_k", ("MT", "W")),
    ("TW", "tmp_w", ("W",)),
    ("THK_DOT", "theta_hat_k_dot", ("W",)),
    ("J_BASIS", "J_basis", ("W", "MT", "N")),  # dJ/dtheta_kj, where FUSED_TASK (the RNEA path)
    ("QD_R", "qd_r", ("N",)),
    ("QDD_R0", "qdd_r0", ("N",)),
    ("QDD_R", "qdd_r", ("N",)),
    ("S", "s", ("N",)),
    ("Y_M", "Y_M", ("N", "N", "PD")),
    ("M_HAT_T", "M_hat_T", ("N", "N")),
    ("Y_D", "Y_d", ("N", "PD")),
    ("TAU_FB", "tau_fb", ("N",)),
    ("TAU_0", "tau_0", ("N",)),
    ("TAU_W", "tau_law", ("N",)),
    ("TN", "tmp_n", ("N",)),
    ("TN2", "tmp_n2", ("N",)),
    ("Z", "z", ("N",)),
    ("TP", "tmp_p", ("PD",)),
    ("THD_DOT", "theta_hat_d_dot", ("PD",)),
    ("JJT", "JJt", ("MT", "MT")),
    ("A_M", "A_m", ("MT", "MT")),
    ("N_S", "N", ("N", "N")),
    ("INV_W", "inv_work", ("NI+1", "2NI")),  # Gauss-Jordan scratch, for the larger of the two inverses
    # plant: state, true task signals, RK4 stages
    ("Q", "q", ("N",)),  # [rad]
    ("QD", "qd", ("N",)),  # [rad/s]
    ("P_T", "p_t", ("NP",)),
    ("X_T", "x_true", ("MT",)),
    ("XD_T", "xd_true", ("MT",)),
    ("XDD_T", "xdd_true", ("MT",)),
    ("J_T", "J_true", ("MT", "N")),
    ("JD_T", "J_dot_true", ("MT", "N")),
    ("MM", "M", ("N", "N")),
    ("CC", "C", ("N", "N")),
    ("GG", "G", ("N",)),
    ("RHS", "rhs", ("N",)),
    ("QDD", "qdd", ("N",)),
    ("SOLVE_W", "solve_work", ("N", "N+1")),
    ("SQ", "stage_q", ("N",)),
    ("SQD", "stage_qd", ("N",)),
    ("K1Q", "k1q", ("N",)),
    ("K1V", "k1v", ("N",)),
    ("K2Q", "k2q", ("N",)),
    ("K2V", "k2v", ("N",)),
    ("K3Q", "k3q", ("N",)),
    ("K3V", "k3v", ("N",)),
    ("K4Q", "k4q", ("N",)),
    ("K4V", "k4v", ("N",)),
    ("TH_D_TRUE", "theta_d_true", ("PD",)),
    ("TH_K_TRUE", "theta_k_true", ("W",)),
    # a person's hand (teleadapt.play): a spring-damper from the point HAND_X to the tool, an external force
    # f = k (x_hand - x) - b xd [N] on the true plant (J^T f), which the side model does not contain
    ("HAND_ON", "hand_on", ()),
    ("HAND_X", "hand_x", ("MT",)),
    ("HAND_K", "hand_k", ()),  # [N/m]
    ("HAND_B", "hand_b", ()),  # [N s/m]
    ("HAND_F", "hand_force", ("MT",)),  # f at the last evaluation [N]
    ("H_X", "hand_stage_x", ("MT",)),
    ("H_XD", "hand_stage_xd", ("MT",)),
    ("H_J", "hand_stage_J", ("MT", "N")),
    # scratch of the RNEA path's kernels (teleadapt.models.rnea.work_size; none for a symbolic model)
    ("RNEA_W", "rnea_work", ("RW",)),
)


def dimensions(n: int, mt: int, pd: int, w: int, np_: int, rw: int = 0) -> dict[str, int]:
    """The dimensions slot shapes are written in, for a side of ``n`` joints, ``mt`` task axes, ``pd``
    dynamic and ``w`` kinematic parameters, ``np_`` physical values and ``rw`` numbers of scratch for the
    RNEA path's kernels (0 for a symbolic model)."""
    ni = max(n, mt)
    return {"N": n, "MT": mt, "PD": pd, "W": w, "NP": np_, "NI": ni, "PW_MAX": PW_MAX, "RW": rw}


def _extent(entry: int | str, dims: Mapping[str, int]) -> int:
    if isinstance(entry, int):
        return entry
    if entry == "NI+1":
        return dims["NI"] + 1
    if entry == "2NI":
        return 2 * dims["NI"]
    if entry == "N+1":
        return dims["N"] + 1
    return dims[entry]


def side_layout(dims: Mapping[str, int]) -> dict[str, tuple[int, int]]:
    """``name -> (offset, size)`` of every slot for the dimensions ``dims`` (:func:`dimensions`)."""
    out, end = {}, 0
    for _, name, shape in SLOTS:
        size = math.prod(_extent(e, dims) for e in shape)
        out[name] = (end, size)
        end += size
    return out


def slot(buffer, module, name: str):
    """The view of slot ``name`` in a side buffer of the compiled side ``module`` (flat, writable)."""
    off, size = module.LAYOUT[name]
    return buffer[off : off + size]


def layout_source(dims: Mapping[str, int]) -> str:
    """Module text of the layout: one constant per slot (its offset), ``SIZE``, ``PW_MAX`` and ``LAYOUT``."""
    layout = side_layout(dims)
    lines = ["# buffer layout (teleadapt.fast.layout): slot offsets", f"PW_MAX = {PW_MAX}"]
    lines += [f"{const} = {layout[name][0]}" for const, name, _ in SLOTS]
    size = sum(layout[SLOTS[-1][1]]) if SLOTS else 0
    lines.append(f"SIZE = {size}")
    lines.append(f"LAYOUT = {layout!r}")
    return "\n".join(lines) + "\n\n"


def metrics_source() -> str:
    """Module text of the compiled loop's results: ``METRICS`` (:data:`BATCH_METRICS`) and the index
    ``I_<NAME>`` of each."""
    lines = ["# per-run results (teleadapt.fast.layout.BATCH_METRICS)", f"METRICS = {BATCH_METRICS!r}"]
    lines += [f"I_{name.upper()} = {i}" for i, name in enumerate(BATCH_METRICS)]
    return "\n".join(lines) + "\n\n"
