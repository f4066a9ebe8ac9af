"""The loop's fault reporting and the manual runner's life cycle on the FakeArm: which reason
a safety drop is reported with, in which order the sources are asked, and exact messages."""

from __future__ import annotations

import pytest

from wamctl.control import ManualRunner
from wamctl.control.testing import FakeArm
from wamctl.errors import ConfigurationError, ControlError, SafetyFault

ESTOP, IDLE = 0, 1


class Block:
    def __init__(self):
        self.calls = 0

    def update(self, state):
        self.calls += 1
        return state.command


def running(arm=None, **kw):
    arm = arm or FakeArm(2)
    r = ManualRunner(arm, [Block()], **kw)
    r.step(3)
    return arm, r


class Safety:
    def __init__(self, result):
        self.result = result
        self.asked = []

    def fault(self, mode):
        self.asked.append(mode)
        if isinstance(self.result, Exception) and not isinstance(self.result, SafetyFault):
            raise self.result
        return self.result


def test_generic_reasons_name_the_mode():
    arm, r = running()
    arm.safety_mode = IDLE
    with pytest.raises(SafetyFault, match=r"^safety module dropped to IDLE \(MODE 1\) during the control loop$") as ei:
        r.step()
    assert ei.value.code == "idle" and arm.safe_stops >= 1
    arm, r = running()
    arm.safety_mode = ESTOP
    with pytest.raises(SafetyFault, match=r"^safety module dropped to E-STOP \(MODE 0\) during the control loop$") as ei:
        r.step()
    assert ei.value.code == "estop"


def test_safety_module_reason_comes_first():
    arm = FakeArm(2)
    arm.safety = Safety(SafetyFault("torque fault: too much", code="torque"))
    _, r = running(arm, fault_reason=lambda: ("from the callback", "other"))
    arm.safety_mode = IDLE
    with pytest.raises(SafetyFault, match=r"^torque fault: too much$") as ei:
        r.step()
    assert ei.value.code == "torque" and arm.safety.asked == [IDLE]


def test_callback_reason_when_the_module_cannot_tell():
    for result in (RuntimeError("bus gone"), "not a fault"):
        arm = FakeArm(2)
        arm.safety = Safety(result)
        _, r = running(arm, fault_reason=lambda: ("velocity, says the callback", "velocity"))
        arm.safety_mode = IDLE
        with pytest.raises(SafetyFault, match=r"^velocity, says the callback$") as ei:
            r.step()
        assert ei.value.code == "velocity"


def test_generic_reason_when_the_callback_fails_too():
    def broken():
        raise RuntimeError("no")

    arm = FakeArm(2)
    arm.safety = Safety(RuntimeError("bus gone"))
    _, r = running(arm, fault_reason=broken)
    arm.safety_mode = ESTOP
    with pytest.raises(SafetyFault, match=r"^safety module dropped to E-STOP") as ei:
        r.step()
    assert ei.value.code == "estop"


def test_not_active_at_the_start_says_so():
    arm = FakeArm(2)
    arm.safety_mode = IDLE
    r = ManualRunner(arm, [Block()])
    with pytest.raises(SafetyFault, match=r"^safety module is not ACTIVE at the start of the control loop: press Shift\+Activate on the pendant \(or Robot\.activate\(\)\) first$") as ei:
        r.step()
    assert ei.value.code == "idle"
    arm = FakeArm(2)
    arm.safety_mode = ESTOP
    with pytest.raises(SafetyFault, match=r"^safety module dropped to E-STOP \(MODE 0\)") as ei:
        ManualRunner(arm, [Block()]).step()
    assert ei.value.code == "estop"  # an E-stop is reported as such even on the first tick


def test_a_dead_runner_says_why_and_a_stopped_one_too():
    arm, r = running()
    arm.safety_mode = IDLE
    with pytest.raises(SafetyFault):
        r.step()
    with pytest.raises(ConfigurationError, match=r"^the runner stopped after SafetyFault; build a new one$"):
        r.step()
    arm, r = running()
    r.stop()
    with pytest.raises(ConfigurationError, match=r"^the runner stopped after ConfigurationError; build a new one$"):
        r.step()
    stops = arm.safe_stops
    r.stop()  # a second stop does nothing
    assert arm.safe_stops == stops


def test_step_runs_one_tick_by_default():
    arm = FakeArm(2)
    b = Block()
    r = ManualRunner(arm, [b])
    r.step()
    assert b.calls == 1 and r.state.tick == 1
    r.step(4)
    assert b.calls == 5


def test_the_stop_error_is_chained_to_the_fault():
    arm = FakeArm(2)

    def failing_stop():
        raise OSError("bus down while stopping")

    _, r = running(arm)
    arm.safe_stop = failing_stop
    arm.safety_mode = IDLE
    with pytest.raises(SafetyFault) as ei:
        r.step()
    assert isinstance(ei.value.__context__, OSError)


def test_a_block_error_keeps_its_own_context():
    class Bad:
        def update(self, state):
            try:
                raise KeyError("inner")
            except KeyError:
                raise ControlError("block failed") from None

    arm = FakeArm(2)
    r = ManualRunner(arm, [Bad()])
    arm.safe_stop = lambda: (_ for _ in ()).throw(OSError("stop failed"))
    with pytest.raises(ControlError) as ei:
        r.step()
    assert isinstance(ei.value.__context__, KeyError)  # not replaced by the stop's error
