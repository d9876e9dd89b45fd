"""RobotModel.inverse_dynamics and mass_matrix_inverse over many samples against Pinocchio
called sample by sample (RNEA, CRBA) and against M M⁻¹ = I."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from pinftc.errors import ParameterError


@pytest.mark.parametrize("name", ["two_link", "panda", "kinova"])
def test_batch_dynamics_equal_pinocchio_per_sample(name, request):
    robot = request.getfixturevalue(name)  # kinova: continuous joints (nq != nv)
    rng = np.random.default_rng(3)
    angles, v, a = (rng.uniform(-2, 2, (40, robot.nv)) for _ in range(3))
    data = robot.model.createData()
    tau = robot.inverse_dynamics(angles, v, a)
    inverse = robot.mass_matrix_inverse(angles)
    for k in range(40):
        q = robot.configuration(angles[k])
        np.testing.assert_array_equal(tau[k], pin.rnea(robot.model, data, q, v[k], a[k]))
        mass = pin.crba(robot.model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        np.testing.assert_allclose(inverse[k] @ mass, np.eye(robot.nv), atol=1e-9)
    assert robot.inverse_dynamics(angles[:0], v[:0], a[:0]).shape == (0, robot.nv)


def test_batch_dynamics_reject_a_wrong_shape(panda):
    with pytest.raises(ParameterError, match=r"shape \(samples, 7\)"):
        panda.inverse_dynamics(np.zeros((3, 6)), np.zeros((3, 6)), np.zeros((3, 6)))


def test_configurations_are_configuration_row_by_row(kinova, panda):
    rng = np.random.default_rng(4)
    for robot in (kinova, panda):
        angles = rng.uniform(-3, 3, (5, robot.nv))
        got = robot.configurations(angles)
        assert got.shape == (5, robot.nq)
        for row, want in zip(got, angles, strict=True):
            np.testing.assert_array_equal(row, robot.configuration(want))
        assert robot.configurations(angles[:0]).shape == (0, robot.nq)
