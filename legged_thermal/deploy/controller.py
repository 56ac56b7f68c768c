"""The A1 controller: the policy at its control period (50 Hz), the motors at the low-level rate (500 Hz).

A run goes through four phases (:data:`PHASES`):

1. ``connect``: damping commands until the robot's first state arrives (else :data:`~.safety.NO_ROBOT`);
2. ``stand``: the joints move from where they are to the policy's default pose, linearly over
   ``safety.stand_s``, then hold it for ``safety.hold_s``;
3. ``policy``: every control period the latest state becomes the observation
   (:class:`~legged_thermal.deploy.observation.ObservationBuilder`), the policy gives an action, and the
   joint targets ``default + action_scale * action`` go to the motors with ``policy.json``'s kp and kd,
   limited afresh at every low-level tick (:func:`~legged_thermal.deploy.safety.limit_targets`);
4. ``damping``: always last, whatever ended the run (the planned end, a fault of
   :class:`~legged_thermal.deploy.safety.SafetyMonitor`, Ctrl-C): damping commands for ``safety.damping_s``.

A thermal governor (:class:`Governor`, :class:`~legged_thermal.deploy.governing.RobotGovernor`; off by
default) scales the command every control period from the motors' temperatures and the period's torques
and joint speeds. When it lies the robot down, the ``rest`` phase moves the joints to its lying pose over
``rest.lie_s`` and sends damping commands until the governor lets the robot walk; then ``stand`` and
``policy`` again, the time counting towards the run's. The clock is the wall clock on the robot
(:class:`RealTimeClock`) or the emulated robot's simulated time in lock-step (:class:`LockStepClock`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from legged_thermal.deploy.config import DeployConfig
from legged_thermal.deploy.inference import PolicyFunction
from legged_thermal.deploy.observation import DeploySpec, ObservationBuilder, RobotState
from legged_thermal.deploy.safety import (
    END,
    INTERRUPT,
    NO_ROBOT,
    MotorCommand,
    SafetyMonitor,
    damping_command,
    limit_targets,
)
from legged_thermal.errors import InputError
from legged_thermal.thermal.governor import RestConfig

PHASES = ("connect", "stand", "policy", "rest", "damping")


class Governor(Protocol):
    """A thermal governor: the factor on the command [0, 1] each control period, and when to lie down."""

    rest: RestConfig
    """How to lie down."""

    @property
    def lying(self) -> bool:
        """The robot should lie down (now) or stay down."""
        ...

    def update(
        self, motor_temperature_C: np.ndarray, tau_rms_Nm: np.ndarray, joint_speed: np.ndarray
    ) -> float:
        """The readings [C], RMS torques [N m] and mean joint speeds [rad/s] of the period, (12,) each in
        the policy's joint order."""
        ...


class RealTimeClock:
    """The wall clock: ``wait_until`` sleeps."""

    def now(self) -> float:
        return time.monotonic()

    def wait_until(self, t: float) -> None:
        delay = t - time.monotonic()
        if delay > 0.0:
            time.sleep(delay)


class LockStepClock:
    """An emulated robot's simulated time, which its ``Send`` moves on: ``wait_until`` has nothing to wait."""

    def __init__(self, robot: Any) -> None:
        self.robot = robot

    def now(self) -> float:
        return self.robot.time

    def wait_until(self, t: float) -> None:
        """Simulated time is already there: the last ``Send`` moved it on by one tick."""


class _Stop(Exception):
    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@dataclass
class RunReport:
    """How a run went."""

    reason: str = END
    """Why it ended: :data:`~.safety.END` or one of :data:`~.safety.FAULTS`."""
    phase: str = "connect"
    """The phase it ended in."""
    policy_periods: int = 0
    """Control periods run by the policy."""
    rest_periods: int = 0
    """Control periods spent lying down, resting and standing up again for the governor."""
    rests: int = 0
    """How often the governor lay the robot down."""
    period_starts_s: list[float] = field(default_factory=list)
    """Clock time of each policy period's start [s]."""
    inference_s: list[float] = field(default_factory=list)
    """Clock time of each observation and policy evaluation [s]."""

    def timing(self) -> dict[str, float | None]:
        """Median, p99 and maximum of the loop period and the inference time [ms]; None without data."""
        periods = np.diff(np.asarray(self.period_starts_s)) * 1e3
        inference = np.asarray(self.inference_s) * 1e3

        def stat(values: np.ndarray, q: float) -> float | None:
            return round(float(np.percentile(values, q)), 3) if values.size else None

        return {
            "period_median_ms": stat(periods, 50),
            "period_p99_ms": stat(periods, 99),
            "period_max_ms": stat(periods, 100),
            "inference_median_ms": stat(inference, 50),
            "inference_p99_ms": stat(inference, 99),
        }


class Controller:
    """Runs ``policy`` on the robot behind ``link``; see the module docstring.

    Args:
        link: A :class:`~legged_thermal.deploy.transport.RobotLink`.
        spec: The policy's :class:`DeploySpec`.
        policy: The policy function (:func:`~legged_thermal.deploy.inference.load_policy_function`).
        config: Rates and safety settings.
        commands: A command source (:mod:`legged_thermal.deploy.commands`).
        clock: :class:`RealTimeClock` or :class:`LockStepClock`.
        governor: The thermal governor, or None (off).
        telemetry: A :class:`~legged_thermal.deploy.telemetry.DeployTelemetry`, or None.
        on_phase: Called with each phase's name as it begins.

    Raises:
        InputError: The low-level rate is not a whole multiple of the policy's rate.
    """

    def __init__(
        self,
        link: Any,
        spec: DeploySpec,
        policy: PolicyFunction,
        config: DeployConfig,
        commands: Any,
        clock: Any,
        *,
        governor: Governor | None = None,
        telemetry: Any = None,
        on_phase: Callable[[str], None] | None = None,
    ) -> None:
        self.link, self.spec, self.policy, self.config = link, spec, policy, config
        self.commands, self.clock, self.governor = commands, clock, governor
        self.telemetry, self.on_phase = telemetry, on_phase
        self.tick_s = 1.0 / config.lowlevel_hz
        self.ticks_per_period = round(spec.control_period_s / self.tick_s)
        if (
            self.ticks_per_period < 1
            or abs(self.ticks_per_period * self.tick_s - spec.control_period_s) > 1e-6
        ):
            raise InputError(
                f"lowlevel_hz = {config.lowlevel_hz:g}: expected a whole multiple of the policy's "
                f"{1.0 / spec.control_period_s:g} Hz"
            )
        self.monitor = SafetyMonitor(config.safety, spec.control_period_s, spec.t_max_C)
        self.observations = ObservationBuilder(spec)
        self.damping = damping_command(config.safety.damping_kd)
        self.default_pos = spec.to_robot(spec.default_joint_pos)
        self.state: RobotState | None = None
        self.state_time = 0.0
        self.command_scale = 1.0
        self.report = RunReport()
        self._next_tick = 0.0
        self._load = np.zeros((3, 12))
        """Sums of tau^2 and |dq| over the states of the current control period, robot order, and their
        count (row 2)."""

    # ------------------------------------------------------------------------------------------ run

    def run(self, seconds: float | None = None) -> RunReport:
        """Connect, stand up, run the policy for ``seconds`` (None: until a fault or Ctrl-C), then damp.

        Returns:
            The :class:`RunReport`; the robot is in damping mode however the run ended.
        """
        self._next_tick = self.clock.now()
        try:
            self._phase("connect")
            self._connect()
            self._phase("stand")
            self._stand_up()
            self._phase("policy")
            self._walk(seconds)
        except _Stop as stop:
            self.report.reason = stop.reason
        except KeyboardInterrupt:
            self.report.reason = INTERRUPT
        finally:
            self._damp()
        return self.report

    def _phase(self, phase: str) -> None:
        self.report.phase = phase
        if self.telemetry is not None:
            self.telemetry.log_event(
                self.clock.now(), phase, self.report.reason if phase == "damping" else ""
            )
        if self.on_phase is not None:
            self.on_phase(phase)

    def _exchange(self, command: MotorCommand) -> None:
        """One low-level tick: take the newest state, send ``command``, wait for the next tick."""
        state = self.link.receive()
        if state is not None:
            self.state, self.state_time = state, self.clock.now()
            self._load[0] += np.square(state.joint_torque)
            self._load[1] += np.abs(state.joint_vel)
            self._load[2] += 1.0
        self.link.send(command)
        self._next_tick += self.tick_s
        now = self.clock.now()
        if now > self._next_tick + self.tick_s:  # late by more than a tick: keep the rate, not the phase
            self._next_tick = now
        self.clock.wait_until(self._next_tick)

    def _check(self) -> None:
        """Stop on a fault of the latest state."""
        fault = self.monitor.check_state(self.state, self.clock.now() - self.state_time)
        if fault is not None:
            raise _Stop(fault)

    def _govern(self) -> None:
        """A control period's update of the governor (if any) from the period's states: the command scale."""
        if self.governor is None:
            return
        load, self._load = self._load, np.zeros((3, 12))
        count = max(load[2, 0], 1.0)  # no state this period: the stale-state fault stops the run
        index = self.spec.robot_index
        tau_rms, speed = np.sqrt(load[0] / count)[index], (load[1] / count)[index]
        temperature = self.state.motor_temperature[index]
        scale = self.governor.update(temperature, tau_rms, speed)
        self.command_scale = float(np.clip(scale, 0.0, 1.0))

    def _move(self, targets: Callable[[float], np.ndarray], seconds: float, kp: float, kd: float) -> int:
        """Send ``targets(alpha)`` (robot order), alpha rising from 0 to 1 over ``seconds``, with ``kp`` and
        ``kd`` at every tick, checking and governing every control period. Returns the periods taken."""
        ticks = max(1, round(seconds / self.tick_s))
        for tick in range(ticks):
            if tick % self.ticks_per_period == 0:
                self._check()
                self._govern()
            self._exchange(self._position_command(targets((tick + 1) / ticks), kp, kd))
        return -(-ticks // self.ticks_per_period)

    def _position_command(self, targets: np.ndarray, kp: float, kd: float) -> MotorCommand:
        margin = self.config.safety.target_margin_rad
        q = limit_targets(targets, self.state, kp, kd, self.spec.torque_limit_Nm, margin)
        return MotorCommand(q=q, kp=np.full(12, kp), kd=np.full(12, kd))

    # ------------------------------------------------------------------------------------------ phases

    def _connect(self) -> None:
        deadline = self.clock.now() + self.config.safety.connect_timeout_s
        while self.state is None:
            if self.clock.now() > deadline:
                raise _Stop(NO_ROBOT)
            self._exchange(self.damping)

    def _stand_up(self) -> int:
        """Joints from where they are to the default pose, held; returns the control periods taken."""
        safety = self.config.safety
        start, default = self.state.joint_pos.copy(), self.default_pos
        kp, kd = self._stand_gains()
        periods = self._move(lambda alpha: start + alpha * (default - start), safety.stand_s, kp, kd)
        if safety.hold_s > 0.0:
            periods += self._move(lambda alpha: default, safety.hold_s, kp, kd)
        return periods

    def _stand_gains(self) -> tuple[float, float]:
        safety = self.config.safety
        return safety.stand_kp or self.spec.kp, safety.stand_kd or self.spec.kd

    def _rest(self) -> None:
        """The governor's rest: lie down, damp until it lets the robot walk, stand up again."""
        governor, report = self.governor, self.report
        self._phase("rest")
        report.rests += 1
        start, lying = self.state.joint_pos.copy(), np.tile(governor.rest.lying_pose, 4)
        periods = self._move(
            lambda alpha: start + alpha * (lying - start), governor.rest.lie_s, *self._stand_gains()
        )
        while governor.lying:
            self._check()
            for _ in range(self.ticks_per_period):
                self._exchange(self.damping)
            self._govern()
            periods += 1
        self._phase("stand")
        periods += self._stand_up()
        report.rest_periods += periods
        self._phase("policy")

    def _walk(self, seconds: float | None) -> None:
        spec, report = self.spec, self.report
        periods = None if seconds is None else round(seconds / spec.control_period_s)
        self.observations.reset()
        action = np.zeros(12)
        while periods is None or report.policy_periods + report.rest_periods < periods:
            self._check()
            self._govern()
            if self.governor is not None and self.governor.lying:
                self._rest()
                self.observations.reset()
                action = np.zeros(12)
                continue
            start = self.clock.now()
            report.period_starts_s.append(start)
            command = np.asarray(self.commands.read(), dtype=float) * self.command_scale
            obs = self.observations.update(self.state, command, action)
            action = np.clip(self.policy(obs), -spec.action_clip, spec.action_clip)
            inference = self.clock.now() - start
            report.inference_s.append(inference)
            fault = self.monitor.check_policy(inference)
            if fault is not None:
                raise _Stop(fault)
            targets = spec.joint_targets(action)
            if self.telemetry is not None:
                self.telemetry.log_period(start, self, command, targets)
            report.policy_periods += 1
            for _ in range(self.ticks_per_period):
                self._exchange(self._position_command(targets, spec.kp, spec.kd))

    def _damp(self) -> None:
        self._phase("damping")
        hold_damping(self.link, self.clock, self.config, start=self._next_tick)


def hold_damping(link: Any, clock: Any, config: DeployConfig, *, start: float | None = None) -> None:
    """Send damping commands at the low-level rate for ``safety.damping_s`` (at least one); a Ctrl-C ends
    it early, once one is out."""
    command, tick_s = damping_command(config.safety.damping_kd), 1.0 / config.lowlevel_hz
    next_tick = clock.now() if start is None else start
    try:
        for _ in range(max(1, round(config.safety.damping_s * config.lowlevel_hz))):
            link.receive()
            link.send(command)
            next_tick += tick_s
            clock.wait_until(next_tick)
    except KeyboardInterrupt:
        pass
