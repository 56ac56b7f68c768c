"""An emulated A1 behind the SDK's low-level interface: plain MuJoCo, the thermal network, sensor noise and
a lossy network, for :mod:`legged_thermal.deploy.emulator` (the ``robot_interface`` stand-in).

The robot is the one of the sim-to-sim check (:mod:`legged_thermal.eval.sim2sim`): the task config of the
policy's task with the evaluation scenario (:func:`~legged_thermal.scenario.config.scenario_overrides`:
payload, ambient and initial temperature, randomisation off) and ``policy.json``'s physics step and torque
limit (:func:`~legged_thermal.scenario.config.controller_overrides`), on the project's or Menagerie's model,
simulated by :class:`~legged_thermal.sim.mujoco.MujocoA1Sim` one physics step at a time. What differs is
who closes the loop: each physics step applies the motor law of the latest command that has arrived,

    tau = Kp (q* - q) + Kd (dq* - dq) + tau_ff   (no position loop at q* = PosStopF, no velocity loop at
                                                  dq* = VelStopF; clipped at the torque limit)

and every control period (``policy.json``'s, 0.02 s) the thermal network takes the RMS of those torques,
as in training. The motors report their temperature in whole degrees after a first-order lag
(``env.observations.temperature_lag_s``), the IMU its quaternion and gyroscope, the joints their angle,
speed and torque; the env's uniform sensor noise is added to the gyroscope and the joints (its gravity
noise is not: the IMU reports a quaternion). After every physics step the robot sends its state.

Every packet, both ways, can be delayed (``latency_s`` plus a uniform ``jitter_s``) or lost (``loss``).
Two clocks: lock-step (:meth:`EmulatedA1.advance`, called by the emulator's ``UDP.Send``: simulated time
moves only with the controller, so a run is deterministic and as fast as the CPU allows) and real time
(:meth:`EmulatedA1.start`: a thread keeps simulated time with the wall clock).

With :meth:`EmulatedA1.start_tally`, the ground truth of the run (the robot's true speed and temperatures)
is kept by the endurance evaluation's own :class:`~legged_thermal.scenario.tally.Tally`, so that the
result reads as :func:`legged_thermal.eval.endurance.evaluate`'s.
"""

from __future__ import annotations

import heapq
import itertools
import threading
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from legged_thermal.config import check_fields
from legged_thermal.sim.observation import OBSERVATION_TABLE, FirstOrderLag
from legged_thermal.sim.robot import LYING_POSE

POS_STOP = 2.146e9
"""The SDK's ``PosStopF`` (comm.h): at or above it, a motor has no position loop."""
VEL_STOP = 16000.0
"""The SDK's ``VelStopF`` (comm.h): at or above it, a motor has no velocity loop."""


@dataclass(frozen=True)
class NetworkFaults:
    """What the network does to every packet, both ways."""

    latency_s: float = 0.0
    """One-way delay of every packet [s]."""
    jitter_s: float = 0.0
    """Further delay, uniform in [0, jitter_s] per packet [s]."""
    loss: float = 0.0
    """Probability that a packet is lost [-]."""

    def __post_init__(self) -> None:
        check_fields(self, non_negative=("latency_s", "jitter_s"), fraction=("loss",))


@dataclass(frozen=True)
class Command:
    """The 12 motors' part of a ``LowCmd``, as it arrives."""

    q: np.ndarray
    dq: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    tau: np.ndarray


@dataclass(frozen=True)
class State:
    """The 12 motors' and the IMU's part of a ``LowState``, as it is sent."""

    quaternion_wxyz: np.ndarray
    gyroscope: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    temperature: np.ndarray
    """(12,) int [C]"""
    foot_force: np.ndarray
    """(4,) int, the feet's vertical contact force [N]."""
    tick: int
    """Simulated time [us]."""


class _Link:
    """Packets in flight one way: delayed, jittered or lost by :class:`NetworkFaults`."""

    def __init__(self, faults: NetworkFaults, rng: np.random.Generator) -> None:
        self.faults, self.rng = faults, rng
        self._queue: list[tuple[float, int, Any]] = []
        self._order = itertools.count()

    def put(self, now: float, packet: Any) -> None:
        f = self.faults
        if f.loss > 0.0 and self.rng.random() < f.loss:
            return
        delay = f.latency_s + (f.jitter_s * self.rng.random() if f.jitter_s > 0.0 else 0.0)
        heapq.heappush(self._queue, (now + delay, next(self._order), packet))

    def latest(self, now: float) -> Any:
        """The newest-sent packet of those arrived by ``now`` (older ones are dropped), or None."""
        arrived = None
        while self._queue and self._queue[0][0] <= now:
            _, order, packet = heapq.heappop(self._queue)
            if arrived is None or order > arrived[0]:
                arrived = (order, packet)
        return None if arrived is None else arrived[1]


class _TallyView:
    """The attributes of an env that :class:`~legged_thermal.scenario.tally.Tally` reads, of the one robot."""

    def __init__(self, robot: EmulatedA1) -> None:
        self.num_envs, self.device = 1, robot.sim.device
        self.dt = robot.control_period_s
        self.thermal = robot.thermal
        self.sim = self
        self._sim = robot.sim
        self.torque_rms = robot.torque_rms
        self.joint_names = robot.sim.joint_names

    def __getattr__(self, name: str) -> Any:  # base_lin_vel_b, projected_gravity_b, base_height
        return getattr(self._sim, name)


class EmulatedA1:
    """One emulated A1; see the module docstring.

    Args:
        spec: ``policy.json`` of the policy that will drive it (task, physics step, torque limit, period).
        scenario: Payload, ambient and initial temperature, robot model and seed.
        faults: The network's delays and losses.
        start_pose: ``lying`` (legs folded, settled on the ground for 1.5 s) or ``standing`` (the default
            pose at the scenario's start height, as the evaluations start).
        noise: Add the env's sensor noise.
        answers: False: a robot that never sends a state (a switched-off robot, a wrong address).
    """

    def __init__(
        self,
        spec: dict[str, Any],
        scenario: Any,
        *,
        faults: NetworkFaults = NetworkFaults(),
        start_pose: str = "lying",
        noise: bool = True,
        answers: bool = True,
    ) -> None:
        import torch

        from legged_thermal.config import build
        from legged_thermal.envs.a1_thermal import make_thermal_network
        from legged_thermal.envs.config import TaskConfig
        from legged_thermal.envs.tasks import TASKS
        from legged_thermal.scenario.config import controller_overrides, scenario_overrides
        from legged_thermal.sim import make_sim

        if start_pose not in ("lying", "standing"):
            raise ValueError(f"start_pose must be 'lying' or 'standing', got {start_pose!r}")
        try:
            physics = controller_overrides(spec)
        except KeyError:  # a policy.json that the controller will refuse: the task's own physics
            physics = []
        overrides = [*scenario_overrides(replace(scenario, num_envs=1)), *physics]
        cfg = build(TaskConfig, TASKS.get(spec.get("task", "a1_thermal")).files(), overrides)
        self.cfg = cfg
        self.scenario = scenario
        # One physics step per call; the motor law's gains come with each command (kp, kd scales of 1).
        sim_cfg = replace(cfg.sim, decimation=1, kp=1.0, kd=1.0)
        self.sim = make_sim("mujoco", sim_cfg, 1, "cpu", seed=cfg.seed)
        self.physics_dt = sim_cfg.sim_dt
        self.steps_per_period = cfg.sim.decimation
        self.control_period_s = cfg.sim.control_dt
        self.thermal = make_thermal_network(cfg.env.thermal, 1, "cpu", dt=self.control_period_s)
        one = torch.ones(1, dtype=torch.bool)
        self.sim.set_payload(one, torch.tensor([scenario.payload]), torch.tensor([scenario.payload_com]))
        thermal_cfg = cfg.env.thermal
        self.thermal.reset(
            one, torch.full((1, 12), thermal_cfg.initial_temperature), torch.tensor([thermal_cfg.ambient])
        )
        self.reported_temperature = np.full(12, thermal_cfg.initial_temperature)
        self.temperature_sensor = FirstOrderLag(cfg.env.observations.temperature_lag_s, self.control_period_s)
        """The lag of the motors' temperature reading, the env's."""
        o = cfg.env.observations
        sensed = [OBSERVATION_TABLE.get(name).noise for name in ("base_ang_vel", "joint_pos", "joint_vel")]
        self._noise = tuple(getattr(o, field) for field in sensed) if noise and o.noise else None
        self.torque_rms = torch.zeros(1, 12)
        """(1, 12) RMS torque of the last control period [N m]."""
        self._tau_sq = np.zeros(12)
        self._substep = 0
        self._one = one
        self.rng = np.random.default_rng(scenario.seed)
        self.faults = faults
        self._commands = _Link(faults, self.rng)
        self._states = _Link(faults, self.rng)
        self.answers = answers
        self.time = 0.0
        """Simulated time [s] since the robot was switched on."""
        self.sim_steps = 0
        """Physics steps since then."""
        self.lock = threading.Lock()
        self._applied: Command | None = None
        self._gains: tuple[bytes, bytes] | None = None
        self._thread: threading.Thread | None = None
        self._running = False
        self.tally: Any = None
        self._tally_step = 0
        self.behind_s = 0.0
        """Real time only: the most that a physics step ran late, past the next one's time [s] (0: never)."""
        if start_pose == "lying":
            self._lie_down()

    # ------------------------------------------------------------------------------------------ clocks

    def advance(self, dt: float) -> None:
        """Lock-step: move simulated time on by ``dt`` [s], the physics steps that fall due run."""
        end = self.time + dt
        while self._next_step_time() <= end + 1e-9:
            self._physics_step()
        self.time = end

    def start(self) -> None:
        """Real time: a thread keeps simulated time with the wall clock until :meth:`stop`."""
        self._running = True
        self._thread = threading.Thread(target=self._real_time_loop, name="emulated-a1", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def now(self) -> float:
        """Simulated time [s]."""
        return self.time

    def _next_step_time(self) -> float:
        return (self.sim_steps + 1) * self.physics_dt

    def _real_time_loop(self) -> None:
        start = time.monotonic() - self.time
        while self._running:
            wall = time.monotonic() - start
            due = self._next_step_time()
            # a step due before the last one: simulated time lags the wall clock by that much
            self.behind_s = max(self.behind_s, wall - due - self.physics_dt)
            with self.lock:  # one step at a time: the controller's Send and Recv get in between
                if due <= wall:
                    self._physics_step()
                    continue
                self.time = max(self.time, wall)
            time.sleep(max(0.0, due - (time.monotonic() - start)))

    # ------------------------------------------------------------------------------------------ packets

    def send_command(self, command: Command) -> None:
        """A command packet leaves the controller now."""
        self._commands.put(self.time, command)

    def receive_state(self) -> State | None:
        """The newest state packet that has arrived at the controller, or None."""
        return self._states.latest(self.time)

    # ------------------------------------------------------------------------------------------ physics

    def _physics_step(self) -> None:
        import torch

        arrived = self._commands.latest(self.time)
        if arrived is not None:
            self._applied = arrived
        command = self._applied
        if command is None:  # no command yet: the motors are off
            kp, kd, target, feedforward = np.zeros(12), np.zeros(12), np.zeros(12), np.zeros(12)
        else:
            position = command.q < POS_STOP
            velocity = command.dq < VEL_STOP
            kp = np.where(position, command.kp, 0.0)
            kd = np.where(velocity, command.kd, 0.0)
            target = np.where(position, command.q, 0.0)
            feedforward = command.tau + kd * np.where(velocity, command.dq, 0.0)
        gains = (kp.tobytes(), kd.tobytes())
        if gains != self._gains:
            self.sim.set_pd_gain_scale(self._one, torch.from_numpy(kp)[None], torch.from_numpy(kd)[None])
            self._gains = gains
        self.sim.step(torch.from_numpy(target)[None], feedforward=feedforward[None])
        self.sim_steps += 1
        self.time = max(self.time, self.sim_steps * self.physics_dt)
        tau = self.sim.joint_torque[0].numpy()
        self._tau_sq += tau.astype(float) ** 2
        self._substep += 1
        if self._substep == self.steps_per_period:
            self._thermal_step()
        if self.answers:
            self._states.put(self.time, self._state())

    def _thermal_step(self) -> None:
        import torch

        self.torque_rms[0] = torch.from_numpy(np.sqrt(self._tau_sq / self._substep))
        self._tau_sq[:] = 0.0
        self._substep = 0
        temperature, _ = self.thermal.step(self.torque_rms, torch.abs(self.sim.joint_vel))
        self.temperature_sensor.update(self.reported_temperature, temperature[0].double().numpy())
        if self.tally is not None:
            self._update_tally()

    def _state(self) -> State:
        sim = self.sim
        gyro = sim.base_ang_vel_b[0].numpy().astype(float)
        q = sim.joint_pos[0].numpy().astype(float)
        dq = sim.joint_vel[0].numpy().astype(float)
        if self._noise is not None:
            for value, amplitude in zip((gyro, q, dq), self._noise, strict=True):
                value += amplitude * (2.0 * self.rng.random(value.shape) - 1.0)
        x, y, z, w = sim.base_quat[0].tolist()
        return State(
            quaternion_wxyz=np.array([w, x, y, z]),
            gyroscope=gyro,
            q=q,
            dq=dq,
            tau=sim.joint_torque[0].numpy().astype(float),
            temperature=np.round(self.reported_temperature).astype(int),
            foot_force=np.round(sim.foot_contact_force[0, :, 2].numpy()).astype(int),
            tick=round(self.time * 1e6),
        )

    def _lie_down(self) -> None:
        """Drop the robot with folded legs and let it settle on its belly, motors off, for 1.5 s."""
        import torch

        pose = torch.tensor([LYING_POSE])
        base = torch.tensor([[0.0, 0.0, 0.2]])
        self.sim.reset_envs(self._one, pose, torch.zeros(1, 12), base_pos=base)
        self.sim.set_pd_gain_scale(self._one, torch.zeros(1, 12), torch.full((1, 12), 1.0))
        for _ in range(round(1.5 / self.physics_dt)):
            self.sim.step(pose)
        self._gains = None

    # ------------------------------------------------------------------------------------------ ground truth

    def start_tally(self, t_protect: float) -> None:
        """From now, keep the endurance statistics of the run (:class:`~legged_thermal.scenario.tally.Tally`),
        protection at ``t_protect`` [C] on the true temperatures; the tally counts control periods."""
        from legged_thermal.scenario.tally import Tally

        self.tally = Tally(_TallyView(self), replace(self.scenario, num_envs=1), t_protect)
        self._tally_step = 0

    def stop_tally(self, *, tripped: bool) -> None:
        """The controller stopped the robot: no more walking time (``tripped``: for its temperature)."""
        tally = self.tally
        if tally is not None and not bool(tally.stopped[0]):
            tally.stopped[0] = True
            tally.tripped[0] = tripped
            tally.stop_step[0] = self._tally_step

    def fallen(self) -> bool:
        """The training's termination: trunk too low or tilted, or trunk or thigh on the ground."""
        t, sim = self.cfg.env.terminations, self.sim
        done = (
            float(sim.base_height[0]) < t.min_base_height
            or -float(sim.projected_gravity_b[0, 2]) < t.max_tilt_cos
        )
        if t.contact_bodies:
            done = done or bool(sim.trunk_contact[0]) or bool(sim.thigh_contact[0].any())
        return done

    def _update_tally(self) -> None:
        import torch

        tally = self.tally
        if self._tally_step >= tally.num_steps:
            return
        fell = torch.tensor([self.fallen()])
        tally.update(self._tally_step, fell, torch.zeros(1, dtype=torch.bool))
        self._tally_step += 1

    def summary(self) -> dict[str, Any]:
        """The tally's result (:func:`~legged_thermal.scenario.tally.summarise`)."""
        from legged_thermal.scenario.tally import summarise

        return summarise(self.tally)
