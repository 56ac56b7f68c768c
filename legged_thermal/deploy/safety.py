"""The safety layer between the policy and the A1's motors: limits on every command, and the faults that
put the robot in damping mode.

Every command the controller sends goes through :func:`limit_targets`: joint position targets held within
``target_margin_rad`` of the A1's joint ranges (:data:`JOINT_RANGES`, ``docs/A1.md``, the same as the SDK's
``a1_const.h`` to the third decimal), and inside the band where the PD torque ``kp (q* - q) - kd dq`` at
the measured state stays within the torque limit (``policy.json``'s, at most the motors' 33.5 N m).

:class:`SafetyMonitor` says when to stop (:data:`FAULTS`): a state that stopped coming for more than
``stale_periods`` control periods (the network, the robot), a policy that took longer than that, a fall
(the trunk tilted past ``max_tilt_deg``), a joint faster than the motors can turn (a sensor or a fall), a
motor within ``temperature_margin_C`` of T_max, a measured motor power ``sum |tauEst dq|`` above
``max_power_W``, a joint measured more than ``joint_range_margin_rad`` past its range; the controller
adds Ctrl-C, the end of the run and a robot that never answered. Each ends in damping mode
(:func:`damping_command`): no position loop (the SDK's ``PosStopF``), a velocity loop of gain
``damping_kd``, zero torque, so that the robot sits down slowly under its own weight. The power and
joint-range faults replace the SDK's ``Safety.PowerProtect`` and ``PositionProtect``, which in v3.3.1
end the process (``exit``) without a damping command, leaving the motors at their last targets.
Light to import: numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from legged_thermal.config import check_fields
from legged_thermal.deploy.observation import RobotState, projected_gravity
from legged_thermal.errors import InputError
from legged_thermal.sim import robot

JOINT_RANGES = np.array(robot.JOINT_RANGES)
"""(12, 2) joint ranges [rad] in the robot's order (:data:`legged_thermal.sim.robot.JOINT_RANGES`)."""
MOTOR_TORQUE_LIMIT = 33.5
"""The A1 motors' peak torque [N m]."""
MOTOR_SPEED_LIMIT = 21.0
"""The A1 motors' top speed [rad/s]."""
WIRE_SCALES = {"tau": 256.0, "Kp": 32.0, "Kd": 16.0}
"""unitree_legged_sdk v3.3.1 sends each motor's tau, Kp and Kd as int16 of the value times this: at
32768 / scale (128 N m, 1024 N m/rad, 2048 N m s/rad) a value wraps to a negative one."""

STALE_STATE = "state stalled"
POLICY_STALLED = "policy stalled"
FALL = "fall"
JOINT_SPEED = "joint speed"
OVERHEAT = "motor temperature"
INTERRUPT = "interrupt"
NO_ROBOT = "robot not answering"
POWER = "motor power"
JOINT_RANGE = "joint past its range"
END = "end of run"
FAULTS = (STALE_STATE, POLICY_STALLED, FALL, JOINT_SPEED, OVERHEAT, POWER, JOINT_RANGE, INTERRUPT, NO_ROBOT)
"""Why the controller goes to damping mode early (:data:`END` is the planned stop)."""


@dataclass(frozen=True)
class SafetyConfig:
    """Limits and thresholds of the safety layer, and the stand-up before the policy starts."""

    stand_s: float = 3.0
    """Time to move the joints from their pose at start to the policy's default pose [s]."""
    hold_s: float = 1.0
    """Time the default pose is held before the policy starts [s]."""
    stand_kp: float = robot.STAND_UP_KP
    """PD stiffness while standing up [N m/rad]; 0 = the policy's kp (default: the A1's,
    :data:`~legged_thermal.sim.robot.STAND_UP_KP`)."""
    stand_kd: float = robot.STAND_UP_KD
    """PD damping while standing up [N m s/rad]; 0 = the policy's kd."""
    target_margin_rad: float = 0.4
    """How far past a joint's range a position target may go [rad]. A target past a hard stop presses the
    joint on it with at most kp x margin (8 N m at kp 20); the shipped policies press their calves on the
    knee's stop in stance and walk slower without it (docs/RESULTS.md, Deployment)."""
    damping_kd: float = 3.0
    """Velocity gain of damping mode [N m s/rad]."""
    damping_s: float = 2.0
    """Damping commands sent before the controller exits [s] (the robot keeps the last command)."""
    stale_periods: float = 2.0
    """A state older than this many control periods, or a policy slower than this, stops the run."""
    max_tilt_deg: float = 60.0
    """Tilt of the trunk from upright that counts as a fall [deg] (the training's termination, cos 0.5)."""
    max_joint_speed: float = MOTOR_SPEED_LIMIT + 3.0
    """A measured joint speed above this stops the run [rad/s] (the motors' top speed and a margin for
    the noise of their velocity estimate)."""
    temperature_margin_C: float = 2.0
    """Damping once a motor reports T_max minus this [C]."""
    max_power_W: float = 900.0
    """Damping once the motors' measured power ``sum |tauEst dq|`` exceeds this [W]: 90 % of the SDK's
    ``PowerProtect`` limit (1000 W at its factor 10, docs/A1.md): its factor 9."""
    joint_range_margin_rad: float = 0.2
    """Damping once a measured joint is more than this past its range (:data:`JOINT_RANGES`) [rad]; the
    SDK's ``PositionProtect`` default is 0.087."""
    connect_timeout_s: float = 2.0
    """How long to wait for the robot's first state [s]."""

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=("stand_s", "damping_kd", "stale_periods", "max_tilt_deg", "max_joint_speed"),
            non_negative=(
                "hold_s",
                "stand_kp",
                "stand_kd",
                "damping_s",
                "temperature_margin_C",
                "target_margin_rad",
            ),
        )
        check_fields(
            self, positive=("connect_timeout_s", "max_power_W"), non_negative=("joint_range_margin_rad",)
        )
        for name, field in (("stand_kp", "Kp"), ("stand_kd", "Kd"), ("damping_kd", "Kd")):
            bound = 32768.0 / WIRE_SCALES[field]
            if getattr(self, name) >= bound:  # the wire's int16 would wrap it to a negative gain
                from legged_thermal.config import FieldValueError

                raise FieldValueError(
                    "SafetyConfig", name, getattr(self, name), f"< {bound:g} (the SDK's int16)"
                )


def check_gains(
    *, kp: float, kd: float, torque_limit_Nm: float, config: SafetyConfig, source: str = "policy.json"
) -> None:
    """Refuse gains and a torque limit that the A1 cannot take, before anything is sent.

    Every Kp and Kd the controller sends (the policy's, the stand-up's, damping's) must be >= 0 and below
    what the wire's int16 holds (:data:`WIRE_SCALES`); the torque limit must be > 0 and at most the motors'
    :data:`MOTOR_TORQUE_LIMIT` (and so below the wire's 128 N m).

    Raises:
        InputError: One line naming the value, its source and the bound.
    """
    gains = (
        (f"{source} kp", kp, "Kp", "N m/rad"),
        (f"{source} kd", kd, "Kd", "N m s/rad"),
        ("safety.stand_kp", config.stand_kp, "Kp", "N m/rad"),
        ("safety.stand_kd", config.stand_kd, "Kd", "N m s/rad"),
        ("safety.damping_kd", config.damping_kd, "Kd", "N m s/rad"),
    )
    for name, value, field, unit in gains:
        bound = 32768.0 / WIRE_SCALES[field]
        if not 0.0 <= value < bound:
            raise InputError(
                f"{name} = {value:g}: the SDK sends {field} x {WIRE_SCALES[field]:g} as an int16, so "
                f"{field} must be in [0, {bound:g}) {unit} (a larger one wraps to a negative gain)"
            )
    if not 0.0 < torque_limit_Nm <= MOTOR_TORQUE_LIMIT:
        raise InputError(
            f"{source} torque_limit_Nm = {torque_limit_Nm:g}: expected > 0 and at most the A1 motors' "
            f"{MOTOR_TORQUE_LIMIT:g} N m (the wire's int16 of tau x 256 ends at 128 N m)"
        )


@dataclass(frozen=True)
class MotorCommand:
    """What the controller sends to the 12 motors, robot order."""

    q: np.ndarray
    """(12,) position targets [rad] (``POS_STOP`` for none)."""
    kp: np.ndarray
    """(12,) [N m/rad]"""
    kd: np.ndarray
    """(12,) [N m s/rad]"""

    @property
    def damping(self) -> bool:
        """No position loop on any motor: damping mode."""
        return bool((self.kp == 0.0).all())


POS_STOP = 2.146e9
"""The SDK's ``PosStopF``: a position target that turns the motor's position loop off."""


def damping_command(kd: float) -> MotorCommand:
    """Damping mode: no position loop, velocity gain ``kd`` [N m s/rad], no torque."""
    return MotorCommand(q=np.full(12, POS_STOP), kp=np.zeros(12), kd=np.full(12, kd))


def limit_targets(
    targets: np.ndarray, state: RobotState, kp: float, kd: float, torque_limit: float, margin: float
) -> np.ndarray:
    """Joint targets [rad] (robot order) inside the torque band at ``state`` and at most ``margin`` [rad]
    past :data:`JOINT_RANGES`.

    The torque band: ``|kp (q* - q) - kd dq| <= min(torque_limit, 33.5)`` at the measured q, dq; the joint
    range wins where the two disagree.
    """
    limit = min(torque_limit, MOTOR_TORQUE_LIMIT)
    q, dq = np.asarray(state.joint_pos, dtype=float), np.asarray(state.joint_vel, dtype=float)
    low = q + (kd * dq - limit) / kp
    high = q + (kd * dq + limit) / kp
    return np.clip(np.clip(targets, low, high), JOINT_RANGES[:, 0] - margin, JOINT_RANGES[:, 1] + margin)


def motor_power(state: RobotState) -> float:
    """The motors' measured power ``sum |tauEst dq|`` over the 12 joints [W] (what the SDK's
    ``PowerProtect`` sums)."""
    return float(np.abs(np.asarray(state.joint_torque) * np.asarray(state.joint_vel)).sum())


class SafetyMonitor:
    """The faults of a running controller (:data:`FAULTS`); see the module docstring.

    Args:
        config: The thresholds.
        control_period_s: The policy's control period [s].
        t_max_C: The policy's T_max [C].
    """

    def __init__(self, config: SafetyConfig, control_period_s: float, t_max_C: float) -> None:
        self.config = config
        self.max_age_s = config.stale_periods * control_period_s
        """Oldest state, and slowest policy, that the run accepts [s]."""
        self.min_up = math.cos(math.radians(config.max_tilt_deg))
        self.temperature_limit_C = t_max_C - config.temperature_margin_C
        margin = config.joint_range_margin_rad
        self.joint_low, self.joint_high = JOINT_RANGES[:, 0] - margin, JOINT_RANGES[:, 1] + margin

    def check_state(self, state: RobotState, age_s: float) -> str | None:
        """The fault of the latest state, received ``age_s`` ago, or None."""
        if age_s > self.max_age_s:
            return STALE_STATE
        if -projected_gravity(state.quaternion_wxyz)[2] < self.min_up:
            return FALL
        if np.abs(state.joint_vel).max() > self.config.max_joint_speed:
            return JOINT_SPEED
        if np.max(state.motor_temperature) >= self.temperature_limit_C:
            return OVERHEAT
        if motor_power(state) > self.config.max_power_W:
            return POWER
        q = np.asarray(state.joint_pos, dtype=float)
        if (q < self.joint_low).any() or (q > self.joint_high).any():
            return JOINT_RANGE
        return None

    def check_policy(self, inference_s: float) -> str | None:
        """:data:`POLICY_STALLED` if the policy took longer than the stale limit [s], else None."""
        return POLICY_STALLED if inference_s > self.max_age_s else None
