"""Transmission maths: spec §5.4-5.6 golden values and joint → counts → joint round trips."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wamctl.errors import ConfigurationError
from wamctl.models import config
from wamctl.puck import codec
from wamctl.robot.transmission import ArmTransmission, default_j2mp

CTS = [4096] * 7
IPNM = [2700, 2700, 2700, 2700, 6500, 6500, 17474]


@pytest.fixture(scope="module")
def tr() -> ArmTransmission:
    return ArmTransmission(default_j2mp("wam7w"), CTS, IPNM)


def test_derived_matrices_match_spec_7_2(tr):
    # j2pp, p2jp and j2pt entries as printed in spec §7.2
    assert tr.j2pp[0, 0] == pytest.approx(-27379.74, abs=0.01)
    assert tr.j2pp[1, 1:3] == pytest.approx([18416.14, -10962.00], abs=0.01)
    assert tr.j2pp[3, 3] == pytest.approx(-11734.18, abs=0.01)
    assert tr.j2pp[6, 6] == pytest.approx(-9732.85, abs=0.01)
    assert tr.p2jp[0, 0] == pytest.approx(-3.65234e-5, rel=1e-5)
    assert tr.p2jp[2, 1:3] == pytest.approx([-4.56121e-5, -4.56121e-5], rel=1e-5)
    assert tr.p2jp[6, 6] == pytest.approx(-1.02745e-4, rel=1e-5)
    assert tr.j2pt[0, 0] == pytest.approx(-64.29, abs=0.01)
    assert tr.j2pt[1, 1:3] == pytest.approx([47.79, -80.28], abs=0.01)
    assert tr.j2pt[3, 3] == pytest.approx(-150.0, abs=1e-9)
    assert tr.j2pt[4, 4:6] == pytest.approx([335.05, -335.05], abs=0.01)
    assert tr.j2pt[6, 6] == pytest.approx(-1170.40, abs=0.01)


def test_uses_the_shared_model_matrix():
    assert np.array_equal(default_j2mp("wam7w"), config.J2MP_WAM7W)
    assert default_j2mp("wam4").shape == (4, 4)
    assert default_j2mp("wam3").shape == (3, 3)
    with pytest.raises(ConfigurationError):
        default_j2mp("wam9")


def test_golden_torque_frames_spec_5_5(tr):
    jt = np.array([0, 5, 0, 2, 0, 0, 0.5])
    pt = tr.joint_torque_to_puck(jt)
    assert pt == pytest.approx([0, 238.94, -238.94, -300, 0, 0, -585.2], abs=0.01)
    lower = codec.pack_torques(pt[:4].tolist())
    upper = codec.pack_torques(pt[4:].tolist())
    assert lower.hex(" ").upper() == "AA 00 00 0E EF C4 7E D4"
    assert upper.hex(" ").upper() == "AA 00 00 00 0F 6D 80 00"
    assert codec.unpack_torques(lower) == (0, 238, -239, -300)
    assert codec.unpack_torques(upper) == (0, 0, -586, 0)


def test_golden_zeroing_counts_spec_5_6(tr):
    home = np.array(config.HOME_WAM7W)
    assert tr.joint_to_motor(home) == pytest.approx([0, -56.5, 56.5, -56.34, 0, 0, 0])
    counts = np.floor(tr.joint_to_counts(home)).astype(int)
    assert counts.tolist() == [0, -36833, 36832, -36728, 0, 0, 0]
    frames = [codec.encode_set(48, int(c)).hex(" ").upper() for c in counts]
    assert frames == [
        "B0 00 00 00 00 00",
        "B0 00 1F 70 FF FF",
        "B0 00 E0 8F 00 00",
        "B0 00 88 70 FF FF",
        *["B0 00 00 00 00 00"] * 3,
    ]
    replies = [codec.encode_position(int(c)).hex(" ").upper() for c in counts]
    assert replies[:4] == ["80 00 00", "BF 70 1F", "80 8F E0", "BF 70 88"]


def test_out_arrays_are_used_without_allocation(tr):
    out = np.empty(7)
    res = tr.counts_to_joint(np.zeros(7), out=out)
    assert res is out
    assert tr.joint_torque_to_puck(np.zeros(7), out=out) is out


def test_torque_inverse(tr):
    jt = np.array([1.0, -2.0, 3.0, -0.5, 0.2, 0.1, -0.05])
    assert tr.puck_to_joint_torque(tr.joint_torque_to_puck(jt)) == pytest.approx(jt)
    # motor torque = j2mt · jt and joint torque from motor = j2mp.T · motor (power balance)
    assert tr.j2mp.T @ tr.joint_torque_to_motor(jt) == pytest.approx(jt)


def test_bad_inputs():
    with pytest.raises(ConfigurationError):
        ArmTransmission(np.zeros((3, 2)), 4096, 2700)
    with pytest.raises(ConfigurationError):
        ArmTransmission(np.zeros((3, 3)), 4096, 2700)
    with pytest.raises(ConfigurationError):
        ArmTransmission(np.eye(3), [4096, 0, 4096], 2700)


_LIMITS = np.array(config.JOINT_LIMITS)
joint_vectors = st.tuples(
    *[st.floats(float(lo), float(hi), allow_nan=False, allow_infinity=False) for lo, hi in _LIMITS]
)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(joint_vectors)
def test_round_trip_within_one_count(q):
    tr = ArmTransmission(default_j2mp("wam7w"), CTS, IPNM)
    q = np.array(q)
    counts_float = tr.joint_to_counts(q)
    counts = np.floor(counts_float)  # what a puck holds after SET P := floor(...)
    q_back = tr.counts_to_joint(counts)
    # back in count space the error is the floor's, below one count on every motor
    err_counts = np.abs(tr.joint_to_counts(q_back) - counts_float)
    assert np.all(err_counts < 1.0 + 1e-6)
    # and the 22-bit wire format carries every count in the joint ranges
    for c in counts.astype(int):
        assert codec.decode_position(codec.encode_position(int(c))) == int(c)
    # counts → joint → counts is exact after rounding
    assert np.array_equal(np.rint(tr.joint_to_counts(q_back)), counts)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.sampled_from(["wam7g", "wam4", "wam3"]), st.integers(-200000, 200000))
def test_round_trip_other_models(kind, c0):
    m = default_j2mp(kind)
    n = m.shape[0]
    tr = ArmTransmission(m, [4096] * n, [2700] * n)
    counts = np.full(n, float(c0))
    assert np.array_equal(np.rint(tr.joint_to_counts(tr.counts_to_joint(counts))), counts)
    assert math.isclose(tr.rpc[0], 2 * math.pi / 4096)
