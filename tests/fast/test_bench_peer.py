"""The bench's Pinocchio peer computes the same Slotine–Li regressor as teleadapt (an independent engine)."""

from __future__ import annotations

import numpy as np
import pytest

from teleadapt.bench.peer import PinocchioSlotineLi, pinocchio_model
from teleadapt.models.catalog import ROBOTS
from teleadapt.models.model import side_model


@pytest.mark.parametrize("name, parameterization", [("spatial_three_dof", "base"), ("two_link_planar", "grouped")])
def test_the_peer_regressor_is_the_slotine_li_identity(name, parameterization):
    """Y(q, qd, qd_r, qdd_r) pi = M qdd_r + C(q, qd) qd_r + G with teleadapt's M, C (Christoffel), G: the
    polarization of three Pinocchio torque regressors gives the Christoffel factorisation, not just C qd."""
    desc = ROBOTS[name]
    values = desc.values({})
    peer = PinocchioSlotineLi(pinocchio_model(desc, values, 9.81), desc.chain.task_map(values)[0])
    model = side_model(desc, "operator", gravity=9.81, active=(False, False, False), parameterization=parameterization)
    p = model.parameter_vector(values)
    rng = np.random.default_rng(0)
    for _ in range(10):
        q, qd, qd_r, qdd_r = (rng.normal(size=desc.n) for _ in range(4))
        ours = model.M(q, p) @ qdd_r + model.C(q, qd, p) @ qd_r + model.G(q, p)
        np.testing.assert_allclose(peer.regressor(q, qd, qd_r, qdd_r) @ peer.pi_hat, ours, rtol=0, atol=1e-12)


def test_the_peer_step_adapts_and_is_finite():
    desc = ROBOTS["spatial_three_dof"]
    values = desc.values({})
    peer = PinocchioSlotineLi(pinocchio_model(desc, values, 9.81), desc.chain.task_map(values)[0])
    before = peer.pi_hat.copy()
    tau = peer.step(np.array(desc.home, float), np.full(3, 0.1), np.zeros(3), np.zeros(3))
    assert tau.shape == (3,) and np.all(np.isfinite(tau))
    assert not np.array_equal(peer.pi_hat, before)


def test_a_robot_without_a_chain_is_named():
    desc = ROBOTS["rehab_quanser"]
    with pytest.raises(ValueError, match="not a serial chain"):
        pinocchio_model(desc, desc.values({}), 9.81)
