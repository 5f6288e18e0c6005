"""Section 4's Examples 2 and 3: the built-in robots give the printed Jacobians.

The printed matrices are typed in here (they are the reference); the models derive theirs from the
tip position and the image map.
"""

import numpy as np
import pytest

from checks import assert_close
from teleadapt.models.model import ROBOTS, side_model

RNG = np.random.default_rng(11)


def _model(name):
    return side_model(name, "environment", active=(False, False, False))


def test_example_2_jacobian_is_the_printed_one():
    desc = ROBOTS["two_link_tool"]
    mdl = _model("two_link_tool")
    v = desc.values({"l1": 0.45, "l2": 0.55, "l0": 0.3, "q0": -0.7})
    p = mdl.parameter_vector(v)
    l1, l2, l0, q0 = v["l1"], v["l2"], v["l0"], v["q0"]
    for _ in range(10):
        q1, q2 = RNG.uniform(-np.pi, np.pi, 2)
        s1, s12, s120 = np.sin(q1), np.sin(q1 + q2), np.sin(q1 + q2 + q0)
        c1, c12, c120 = np.cos(q1), np.cos(q1 + q2), np.cos(q1 + q2 + q0)
        printed = np.array(
            [
                [-(l1 * s1 + l2 * s12 + l0 * s120), -(l2 * s12 + l0 * s120)],
                [l1 * c1 + l2 * c12 + l0 * c120, l2 * c12 + l0 * c120],
            ]
        )
        assert_close(mdl.J(np.array([q1, q2]), p), printed, 1.0, 1e-14, "Example 2 J")


def test_example_2_kinematic_regressor_has_rank_three():
    """l2 and l0 cos q0 enter the tip only as their sum (docs/paper-errata.md)."""
    mdl = _model("two_link_tool")
    Y = np.vstack([mdl.Y_k(RNG.uniform(-np.pi, np.pi, 2), RNG.uniform(-1, 1, 2)) for _ in range(20)])
    assert mdl.theta_k_names == ("l1", "l2", "l0c", "l0s")
    assert np.linalg.matrix_rank(Y, tol=1e-10 * np.abs(Y).max()) == 3
    assert_close(Y[:, 1], Y[:, 2], np.abs(Y).max(), 1e-14, "columns of l2 and l0 cos q0")


@pytest.mark.parametrize("z", [1.0, 1.7])
def test_example_3_jacobian_is_the_printed_one(z):
    desc = ROBOTS["two_link_camera"]
    mdl = _model("two_link_camera")
    v = desc.values({"z": z, "beta1": 8.0e4, "beta2": 1.2e5})
    p = mdl.parameter_vector(v)
    c = v["f"] / (v["z"] - v["f"])
    l1, l2 = v["l1"], v["l2"]
    for _ in range(10):
        q1, q2 = RNG.uniform(-np.pi, np.pi, 2)
        s1, s12, c1, c12 = np.sin(q1), np.sin(q1 + q2), np.cos(q1), np.cos(q1 + q2)
        J_e = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
        printed = c * np.diag([v["beta1"], v["beta2"]]) @ J_e
        assert_close(mdl.J(np.array([q1, q2]), p), printed, np.abs(printed).max(), 1e-13, "Example 3 J")
