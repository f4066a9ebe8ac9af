"""ArmTransmission's contract beyond the maths: validation, read-only matrices, ``out`` arrays,
and the j2mp matrices typed in by hand from spec §7.2 (not read from wamctl.models.config)."""

from __future__ import annotations

import numpy as np
import pytest

from wamctl.errors import ConfigurationError
from wamctl.robot.transmission import ArmTransmission, default_j2mp

# spec §7.2, typed from the spec text
WAM7W = [
    [-42.0, 0, 0, 0, 0, 0, 0],
    [0, 28.25, -16.8155, 0, 0, 0, 0],
    [0, -28.25, -16.8155, 0, 0, 0, 0],
    [0, 0, 0, -18.0, 0, 0, 0],
    [0, 0, 0, 0, 9.7, -9.7, 0],
    [0, 0, 0, 0, 9.7, 9.7, 0],
    [0, 0, 0, 0, 0, 0, -14.93],
]
WAM3 = [[-8.51, 15.19643, 0.0], [8.51, 15.19643, 0.0], [0.0, 0.0, 9.57]]


def test_default_model_is_wam7w_from_spec():
    assert np.array_equal(default_j2mp(), np.array(WAM7W))
    assert default_j2mp().dtype == np.float64


def test_wam3_matrix_is_the_spec_one():
    assert np.array_equal(default_j2mp("wam3"), np.array(WAM3))


def test_unknown_model_is_named_in_the_error():
    with pytest.raises(ConfigurationError, match="wam9"):
        default_j2mp("wam9")


def test_integer_inputs_give_float_matrices():
    tr = ArmTransmission([[2, 0], [0, 4]], [4096, 4096], [100, 300])
    for m in (tr.j2mp, tr.cts, tr.ipnm):
        assert m.dtype == np.float64
    assert tr.n == 2
    assert repr(tr) == "ArmTransmission(n=2, cts=[4096.0, 4096.0], ipnm=[100.0, 300.0])"


@pytest.mark.parametrize("bad", [np.arange(1.0, 7.0).reshape(3, 2), np.ones(3)])
def test_non_square_matrix_is_refused_as_non_square(bad):
    with pytest.raises(ConfigurationError, match="square"):
        ArmTransmission(bad, 4096, 2700)


def test_near_singular_matrix_is_refused():
    # well conditioned (cond = 1) but |det| = 1e-14 < 1e-12
    with pytest.raises(ConfigurationError, match=r"^j2mp is singular$"):
        ArmTransmission(1e-7 * np.eye(2), 4096, 2700)


def test_small_but_regular_determinant_is_accepted():
    tr = ArmTransmission(0.5 * np.eye(3), 4096, 2700)  # det = 0.125
    assert tr.m2jp == pytest.approx(2.0 * np.eye(3))


@pytest.mark.parametrize(("cts", "ipnm"), [(0.0, 1.0), (1.0, 0.0), (-1.0, 1.0), (1.0, -1.0)])
def test_non_positive_cts_or_ipnm_is_refused_with_values(cts, ipnm):
    with pytest.raises(ConfigurationError, match="CTS and IPNM must be positive"):
        ArmTransmission(np.eye(2), cts, ipnm)


def test_fractional_positive_cts_and_ipnm_are_accepted():
    tr = ArmTransmission(np.eye(2), 0.5, 0.5)
    assert tr.cts.tolist() == [0.5, 0.5]


def test_matrices_are_read_only():
    tr = ArmTransmission(default_j2mp(), 4096, 2700)
    for m in (tr.j2mp, tr.m2jp, tr.j2mt, tr.j2pp, tr.p2jp, tr.j2pt, tr.pt2jt):
        with pytest.raises(ValueError):
            m[0, 0] = 1.0


def test_every_per_tick_method_writes_into_out():
    tr = ArmTransmission(default_j2mp(), 4096, 2700)
    x = np.linspace(-0.3, 0.4, 7)
    for method in (
        tr.counts_to_joint,
        tr.joint_to_counts,
        tr.joint_to_motor,
        tr.motor_to_joint,
        tr.joint_torque_to_motor,
        tr.joint_torque_to_puck,
        tr.puck_to_joint_torque,
    ):
        out = np.full(7, np.nan)
        assert method(x, out=out) is out
        assert np.all(np.isfinite(out))


def test_motor_to_joint_inverts_joint_to_motor_with_spec_m2jp():
    tr = ArmTransmission(default_j2mp(), 4096, 2700)
    # spec §7.2 m2jp row 2: (0, 0.017699, -0.017699, 0, ...): motor 2 at +1 rad → J2 +0.017699
    motor = np.zeros(7)
    motor[1] = 1.0
    assert tr.motor_to_joint(motor)[1:3] == pytest.approx([0.017699, -0.029734], abs=1e-6)
    q = np.linspace(-1.0, 1.0, 7)
    assert tr.motor_to_joint(tr.joint_to_motor(q)) == pytest.approx(q)
