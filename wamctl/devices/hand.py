"""The BarrettHand BH8-280: pucks 11-13 (fingers F1-F3) and 14 (spread) (spec §6).

Supervisory moves run on the pucks: the host starts them (CMD HI / CLOSE / OPEN, or E then
MODE TRAPEZOIDAL) and polls until each digit is done: MODE IDLE, or MODE PID with HOLD ≠ 0.
Digits are a bitmask (F1 = 1, F2 = 2, F3 = 4, SPREAD = 8, GRASP = 7, WHOLE_HAND = 15); the
whole hand is addressed with one frame to group 5, any other selection puck by puck.

Units (spec §6.2): the motor count is the only thing the pucks know. One inner-joint radian
of a finger is ``CTS/2π × 125`` counts (81 487.3 at CTS 4096); one spread radian is
``CTS/2π × 17.5`` counts (11 408.2). Radian arguments below are inner-joint (fingers) and
spread angles.

Polling blocks the calling thread. The emulator in lockstep only advances physics on the
arm's GET P; pass ``tick`` (e.g. the arm's ``update``) so a wait keeps simulated time moving.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from wamctl.devices.group import PuckGroup
from wamctl.devices.puck import DEFAULT_GET_TIMEOUT, Puck
from wamctl.errors import ConfigurationError, ControlError, PuckTimeoutError
from wamctl.puck import codec
from wamctl.puck.ids import HAND_IDS, Group
from wamctl.puck.properties import MotorMode, RoleOption

__all__ = ["CMD_CLOSE", "CMD_HI", "CMD_OPEN", "F1", "F2", "F3", "GRASP", "SPREAD", "WHOLE_HAND", "Hand"]

F1, F2, F3, SPREAD = 1, 2, 4, 8
GRASP = F1 | F2 | F3
WHOLE_HAND = GRASP | SPREAD
CMD_HI, CMD_CLOSE, CMD_OPEN = 13, 18, 20

try:  # the one copy of the mechanical numbers
    from wamctl.models.config import (
        BREAKAWAY_ENCODER_RATIO,
        FINGER_INNER_RATIO,
        FINGER_OUTER_RATIO,
        SPREAD_RATIO,
    )
except ImportError:  # pragma: no cover - config not landed
    FINGER_INNER_RATIO, FINGER_OUTER_RATIO, BREAKAWAY_ENCODER_RATIO, SPREAD_RATIO = 125.0, 375.0, 50.0, 17.5

_RATIOS = np.array([FINGER_INNER_RATIO] * 3 + [SPREAD_RATIO])


class Hand:
    """A BH8-280 hand.

    Parameters
    ----------
    pucks : sequence of 4 Puck
        Pucks 11, 12, 13, 14, awake (READY).
    poll : float
        Seconds between "done moving" polls (libbarrett: 0.1).
    tick : callable, optional
        Called while waiting instead of sleeping: one call advances a lockstep simulator by
        one control period (e.g. one position update of the arm). Waits are then counted in
        calls of ``tick_period`` seconds each — simulated time, so a wait is deterministic
        whatever the CPU does.
    tick_period : float
        Simulated seconds one ``tick()`` call stands for (the control period).

    Attributes
    ----------
    group : PuckGroup
        The four pucks on group 5.
    counts_per_rad : ndarray, shape (4,)
        Motor counts per inner-joint radian (fingers) / spread radian.
    has_strain : bool
        Some puck's ROLE has the strain-gauge option (0x0800).
    """

    def __init__(
        self,
        pucks: Sequence[Puck],
        *,
        poll: float = 0.1,
        tick: Callable[[], object] | None = None,
        tick_period: float = 0.002,
    ):
        if [p.id for p in pucks] != list(HAND_IDS):
            raise ConfigurationError(f"a hand is pucks {list(HAND_IDS)}, got {[p.id for p in pucks]}")
        self.pucks = tuple(pucks)
        self.group = PuckGroup(int(Group.HAND), self.pucks)
        self.dispatcher = self.pucks[0].dispatcher
        self.poll = float(poll)
        self.tick = tick
        if not tick_period > 0:
            raise ConfigurationError(f"tick_period must be positive, got {tick_period!r}")
        self.tick_period = float(tick_period)
        self.group.verify(("HOLD", "CMD", "MODE", "P", "T", "SG"))
        self.cts = np.array([self._safe_get(p, "CTS", 4096) for p in self.pucks], dtype=float)
        self.counts_per_rad = self.cts / (2 * math.pi) * _RATIOS
        self.has_strain = any((p.role or 0) & RoleOption.STRAIN for p in self.pucks)
        self.holds = self.group.get("HOLD")

    @staticmethod
    def _safe_get(puck: Puck, name: str, default: int) -> int:
        try:
            return puck.get(name)
        except PuckTimeoutError:
            return default

    # ------------------------------------------------------------------ addressing

    def _selected(self, digits: int) -> list[Puck]:
        if not 1 <= int(digits) <= WHOLE_HAND:
            raise ConfigurationError(f"digits bitmask must be 1..15, got {digits}")
        return [p for k, p in enumerate(self.pucks) if digits >> k & 1]

    def _set(self, name: str, value: int, digits: int) -> None:
        if digits == WHOLE_HAND:
            self.group.set(name, value)
        else:
            for p in self._selected(digits):
                p.set(name, value)

    def _set_each(self, name: str, values: Sequence[int], digits: int) -> None:
        for k, p in enumerate(self.pucks):
            if digits >> k & 1:
                p.set(name, int(values[k]))

    # ------------------------------------------------------------------ supervisory moves

    def initialize(self, *, timeout: float = 30.0) -> None:
        """HI: fingers F1-F3 one at a time, wait, then the spread, wait (libbarrett order)."""
        for p in self.pucks[:3]:
            p.set("CMD", CMD_HI)
        self.wait_done(GRASP, timeout=timeout)
        self.pucks[3].set("CMD", CMD_HI)
        self.wait_done(SPREAD, timeout=timeout)

    def open(self, digits: int = WHOLE_HAND, *, wait: bool = True, timeout: float = 15.0) -> None:
        """CMD OPEN (move to OT)."""
        self._set("CMD", CMD_OPEN, digits)
        if wait:
            self.wait_done(digits, timeout=timeout)

    def close(self, digits: int = WHOLE_HAND, *, wait: bool = True, timeout: float = 15.0) -> None:
        """CMD CLOSE (move to CT; stops on stall after TSTOP ms or on SG crossing HSG)."""
        self._set("CMD", CMD_CLOSE, digits)
        if wait:
            self.wait_done(digits, timeout=timeout)

    def move_counts(self, counts: Sequence[int], digits: int = WHOLE_HAND, *, wait: bool = True,
                    timeout: float = 15.0) -> None:
        """Trapezoidal move to motor counts: SET E per selected puck, then MODE := 5.

        Parameters
        ----------
        counts : array_like, shape (4,)
            Targets for F1, F2, F3, spread (entries of unselected digits are ignored).
        """
        c = np.asarray(counts, dtype=float)
        if c.shape != (4,) or not np.all(np.isfinite(c)):
            raise ControlError(f"hand targets must be 4 finite values, got {counts!r}")
        self._set_each("E", np.trunc(c).astype(int), digits)
        self._set("MODE", int(MotorMode.TRAPEZOIDAL), digits)
        if wait:
            self.wait_done(digits, timeout=timeout)

    def move_to(self, q: Sequence[float], digits: int = WHOLE_HAND, *, wait: bool = True,
                timeout: float = 15.0) -> None:
        """Trapezoidal move to inner-joint / spread angles in rad, shape (4,)."""
        self.move_counts(self.radians_to_counts(q), digits, wait=wait, timeout=timeout)

    def velocity_move(self, qd: Sequence[float], digits: int = WHOLE_HAND) -> None:
        """Puck-side velocity mode: V := counts/ms from rad/s (truncated), then MODE := 4."""
        v = np.asarray(qd, dtype=float) * self.counts_per_rad / 1000.0
        if v.shape != (4,) or not np.all(np.isfinite(v)):
            raise ControlError(f"hand velocities must be 4 finite values, got {qd!r}")
        self._set_each("V", np.trunc(v).astype(int), digits)
        self._set("MODE", int(MotorMode.VELOCITY), digits)

    def hold(self, enabled: bool = True, digits: int = WHOLE_HAND) -> None:
        """HOLD := 1 (keep position in PID after a move) or 0 (go IDLE)."""
        self._set("HOLD", int(bool(enabled)), digits)
        for k, p in enumerate(self.pucks):
            if digits >> k & 1:
                self.holds[p.id] = int(bool(enabled))

    def idle(self) -> None:
        """MODE := IDLE to the whole hand."""
        self.group.set("MODE", int(MotorMode.IDLE))

    def done_moving(self, digits: int = WHOLE_HAND) -> bool:
        """Every selected digit is IDLE, or in PID with HOLD ≠ 0."""
        modes = self.group.get("MODE")
        for p in self._selected(digits):
            m = modes[p.id]
            if not (m == MotorMode.IDLE or (m == MotorMode.PID and self.holds.get(p.id, 0))):
                return False
        return True

    def wait_done(self, digits: int = WHOLE_HAND, *, timeout: float = 15.0) -> None:
        """Poll :meth:`done_moving` every ``poll`` seconds (simulated seconds with ``tick``).

        Raises
        ------
        PuckTimeoutError
            If the digits are still moving after ``timeout`` seconds.
        """
        if self.tick is not None:
            # simulated time: poll every ``poll`` s and give up after ``timeout`` s of ticks
            per_poll = max(1, round(self.poll / self.tick_period))
            polls_left = max(1, math.ceil(float(timeout) / (per_poll * self.tick_period)))
            while not self.done_moving(digits):
                if polls_left <= 0:
                    raise PuckTimeoutError(
                        f"hand digits {digits:#x} still moving after {timeout:.1f} s", prop="MODE"
                    )
                polls_left -= 1
                for _ in range(per_poll):
                    self.tick()
            return
        deadline = time.monotonic() + float(timeout)
        while not self.done_moving(digits):
            if time.monotonic() >= deadline:
                raise PuckTimeoutError(
                    f"hand digits {digits:#x} still moving after {timeout:.1f} s", prop="MODE"
                )
            time.sleep(self.poll)

    # ------------------------------------------------------------------ sensors

    def counts(self, timeout: float = DEFAULT_GET_TIMEOUT) -> np.ndarray:
        """Motor counts, shape (4,), from one GET P to group 5."""
        frames = self._positions(timeout)
        return np.array([frames[p.id][0] for p in self.pucks], dtype=float)

    def _positions(self, timeout: float) -> dict[int, tuple[int, int | None]]:
        msg = codec.make_get_positions(int(Group.HAND))
        keys = [(p.id, int(Group.MOTOR_POSITION)) for p in self.pucks]
        got = self.dispatcher.request(msg, keys, timeout)
        out: dict[int, tuple[int, int | None]] = {}
        for (src, _g), frame in got.items():
            v = codec.decode_position(bytes(frame.data))
            out[src] = v if isinstance(v, tuple) else (v, None)
        return out

    def joint_positions(self, timeout: float = DEFAULT_GET_TIMEOUT) -> tuple[np.ndarray, np.ndarray]:
        """Inner and outer joint angles in rad (spec §6.2).

        Returns
        -------
        inner : ndarray, shape (4,)
            F1-F3 inner (proximal) joints and the spread angle.
        outer : ndarray, shape (4,)
            F1-F3 outer (distal) joints relative to the inner link; spread repeated.
            Uses the break-away (secondary) encoder when a puck reports one.
        """
        frames = self._positions(timeout)
        inner = np.empty(4)
        outer = np.empty(4)
        for k, p in enumerate(self.pucks):
            primary, secondary = frames[p.id]
            motor = primary * 2 * math.pi / self.cts[k]
            if k == 3:
                inner[k] = outer[k] = motor / SPREAD_RATIO
            elif secondary is not None:
                inner[k] = secondary * 2 * math.pi / self.cts[k] / BREAKAWAY_ENCODER_RATIO
                outer[k] = motor * (1 / FINGER_INNER_RATIO + 1 / FINGER_OUTER_RATIO) - inner[k]
            else:
                inner[k] = motor / FINGER_INNER_RATIO
                outer[k] = inner[k] * FINGER_INNER_RATIO / FINGER_OUTER_RATIO
        return inner, outer

    def positions(self, timeout: float = DEFAULT_GET_TIMEOUT) -> np.ndarray:
        """Inner-joint / spread angles in rad, shape (4,) (motor count / counts_per_rad)."""
        return self.counts(timeout) / self.counts_per_rad

    def velocities(self, timeout: float = DEFAULT_GET_TIMEOUT) -> np.ndarray:
        """Puck-reported V (counts/ms) as inner-joint / spread rad/s, shape (4,)."""
        v = self.group.get("V", timeout)
        return np.array([v[p.id] for p in self.pucks], dtype=float) * 1000.0 / self.counts_per_rad

    def strain_gauges(self, timeout: float = DEFAULT_GET_TIMEOUT) -> np.ndarray:
        """Raw SG values, shape (4,) (0-4095, ~2000 unloaded; the spread has no sensor)."""
        sg = self.group.get("SG", timeout)
        return np.array([sg[p.id] for p in self.pucks], dtype=int)

    def modes(self) -> dict[int, int]:
        return self.group.get("MODE")

    # ------------------------------------------------------------------ real-time torque

    def set_torque_mode(self) -> None:
        """MODE := TORQUE on all four pucks (then stream :meth:`command_torques`)."""
        self.group.set("MODE", int(MotorMode.TORQUE))

    def command_torques(self, jt: Sequence[float]) -> None:
        """Joint torques [N·m], shape (4,), as one packed frame to group 5 (0xAA, not 0xFB).

        Puck units = joint N·m × IPNM / ratio (160 per N·m on a finger at IPNM 20000).
        """
        t = np.asarray(jt, dtype=float)
        if t.shape != (4,) or not np.all(np.isfinite(t)):
            raise ControlError(f"hand torques must be 4 finite values, got {jt!r}")
        ipnm = getattr(self, "_ipnm", None)
        if ipnm is None:
            ipnm = self._ipnm = np.array([self._safe_get(p, "IPNM", 20000) for p in self.pucks], float)
        self.dispatcher.send(codec.make_packed_torques(int(Group.HAND), list(t * ipnm / _RATIOS)))

    def radians_to_counts(self, q: Sequence[float]) -> np.ndarray:
        """Inner-joint / spread rad → motor counts (float), shape (4,)."""
        return np.asarray(q, dtype=float) * self.counts_per_rad

    def __repr__(self) -> str:
        return f"Hand(pucks={[p.id for p in self.pucks]})"
