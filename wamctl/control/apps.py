"""Ready-made control runs built from the blocks: gravity compensation (the arm floats).

Used by ``wamctl gravity-comp`` and ``tools/bench/loop.py``; the teach daemon can use the
same function. Nothing here prints.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from wamctl.control.blocks import (
    CONTINUOUS_TORQUE_WAM7W,
    GravityCompensation,
    ToolDrift,
    TorqueLimits,
)
from wamctl.control.clock import Clock
from wamctl.control.estimation import SteadyStateVelocityFilter
from wamctl.control.loop import LoopRunner
from wamctl.control.state import ControlState
from wamctl.control.stats import Watchdog
from wamctl.errors import ConfigurationError, WamError

__all__ = ["TL1_DEFAULT", "arm_estimator", "arm_torque_limits", "run_gravity_compensation"]

#: Safety puck torque warning level (puck units) after power-up (spec §4.5): the default
#: puck-side ceiling of the torque limits, so a controller never reaches TL2 on its own.
TL1_DEFAULT = 4731


def arm_estimator(wam: Any, period: float, **design_kw: Any) -> SteadyStateVelocityFilter:
    """The steady-state Kalman velocity filter for this arm's transmission and CTS."""
    tr = wam.transmission
    return SteadyStateVelocityFilter.for_arm(period, tr.j2mp, tr.cts, **design_kw)


def arm_torque_limits(wam: Any, *, puck_limit: float | None = TL1_DEFAULT) -> TorqueLimits:
    """Joint continuous-torque saturation + a puck-unit ceiling through the arm's ``j2pt``."""
    n = int(wam.n_dof)
    lim = np.asarray(CONTINUOUS_TORQUE_WAM7W)[:n] if n <= 7 else np.full(n, 10.0)
    tr = getattr(wam, "transmission", None)
    if puck_limit is None or tr is None:
        return TorqueLimits(lim, n=n)
    return TorqueLimits(lim, j2pt=tr.j2pt, puck_limit=puck_limit, n=n)


def run_gravity_compensation(
    wam: Any,
    *,
    seconds: float | None,
    clock: Clock | None = None,
    dynamics: Any = None,
    period: float = 0.002,
    watchdog: Watchdog | None = None,
    estimator: Any = None,
    activate_timeout: float | None = 30.0,
    puck_limit: float | None = TL1_DEFAULT,
    stats_capacity: int = 65536,
    reply_fraction: float = 0.75,
    on_tick: Any = None,
) -> dict[str, Any]:
    """Float the arm in gravity compensation for ``seconds`` of powered (ACTIVE) time.

    The loop starts at once and runs while the safety module is still IDLE (the pucks ignore
    the torques): when the user presses Shift+Activate (or the simulator auto-activates) the
    compensation is already running, so the arm does not drop. ``seconds`` count from the
    first ACTIVE tick; the tool drift is measured from there too.

    Parameters
    ----------
    wam : LowLevelWam
        The arm (``robot.wam``), ideally with ``poll_safety=True``.
    seconds : float or None
        Powered run time (control seconds: simulated in lockstep); ``None`` runs until
        Ctrl-C (KeyboardInterrupt in the calling thread), which ends the run cleanly with
        ``"interrupted": True`` in the result.
    clock : Clock, optional
        :class:`~wamctl.control.clock.RealTimeClock` (default) or
        :class:`~wamctl.control.clock.LockstepClock`.
    dynamics : WamDynamics, optional
        Default ``WamDynamics()`` (arm + locked hand).
    period : float
        Control period (s).
    watchdog : Watchdog, optional
    estimator : optional
        Default :func:`arm_estimator`.
    activate_timeout : float or None
        SafetyFault if the arm is not ACTIVE after this many control seconds.
    puck_limit : float or None
        Puck-unit ceiling for :class:`TorqueLimits` (default TL1).
    stats_capacity : int
        Tick statistics ring size.
    reply_fraction : float
        Real time: replies must arrive within this fraction of the period (see LoopRunner).
    on_tick : callable, optional
        ``on_tick(state)`` after every tick.

    Returns
    -------
    dict
        The runner's summary plus ``tool_drift_m``, ``tool_drift_final_m``,
        ``max_joint_drift_rad`` (max over joints of ``|q_end - q_start|``, 0 if never
        activated: a joint that turns about the tool point does not show in the tool drift),
        ``active_seconds``, ``activated_after_s``, ``saturated_ticks``, ``q_start``,
        ``q_end``.

    Raises
    ------
    SafetyFault, WatchdogError, ControlError, BusError
        After the arm was stopped safely; the exception carries ``.summary`` (the same dict,
        up to the fault).
    """
    if seconds is not None and not seconds > 0:
        raise ConfigurationError(
            f"seconds must be positive (or None: until Ctrl-C), got {seconds!r}")
    if dynamics is None:
        from wamctl.dynamics import WamDynamics

        dynamics = WamDynamics()
    if estimator is None:
        estimator = arm_estimator(wam, period)
    drift = ToolDrift(dynamics)
    limits = arm_torque_limits(wam, puck_limit=puck_limit)
    n_ticks = max(1, int(round(seconds / period))) if seconds is not None else None
    q_start = np.zeros(int(wam.n_dof))
    holder: dict[str, Any] = {}

    def _tick(st: ControlState) -> None:
        if st.armed and st.tick - 1 == st.armed_tick:
            q_start[:] = st.q
        if n_ticks is not None and st.armed and st.tick - st.armed_tick >= n_ticks:
            holder["runner"].stop()
        if on_tick is not None:
            on_tick(st)

    runner = LoopRunner(
        wam, [GravityCompensation(dynamics), drift, limits], clock, period=period,
        watchdog=watchdog, estimator=estimator, require_active=False,
        activate_timeout=activate_timeout, stats_capacity=stats_capacity, on_tick=_tick,
        reply_fraction=reply_fraction,
    )
    holder["runner"] = runner
    interrupted = False
    try:
        summary = runner.run()
    except KeyboardInterrupt:
        runner.stop()
        summary = runner.join(5.0)
        interrupted = True
    except WamError as exc:
        # the arm is already stopped; keep what was measured for the caller (bench, CLI)
        exc.summary = _result(runner, runner.summary(), drift, limits, q_start, period, False)
        raise
    return _result(runner, summary, drift, limits, q_start, period, interrupted)


def _result(runner: LoopRunner, summary: dict[str, Any], drift: ToolDrift, limits: TorqueLimits,
            q_start: np.ndarray, period: float, interrupted: bool) -> dict[str, Any]:
    st = runner.state
    joint_drift = float(np.max(np.abs(st.q - q_start))) if st.armed and st.q.size else 0.0
    summary.update(
        max_joint_drift_rad=joint_drift,
        tool_drift_m=drift.max_drift,
        tool_drift_final_m=drift.last_drift,
        active_seconds=max(0, st.tick - st.armed_tick) * period if st.armed else 0.0,
        activated_after_s=st.armed_t if st.armed else None,
        saturated_ticks=limits.saturated,
        q_start=q_start.tolist(),
        q_end=st.q.tolist(),
        interrupted=interrupted,
    )
    return summary

