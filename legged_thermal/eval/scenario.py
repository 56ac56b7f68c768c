"""How a policy is run through an evaluation scenario (:mod:`legged_thermal.scenario`).

The shared layer of play, the endurance evaluation and the calibration:

- :func:`load_policy_for_eval`, :func:`load_checkpoint_for_eval`: a policy and the env of its task set up
  for a scenario (:func:`make_env`);
- :func:`rollout`: the control loop, with a callback after each step;
- :func:`run`: a rollout with overheat protection as on the robot (the first motor to reach the protection
  temperature stops that robot, a fall stops it too) and the statistics over the time each robot was in
  the run, rests included (:func:`~legged_thermal.scenario.tally.summarise`);
- :func:`make_tally`: the statistics of a run, with the scenario's governor (:mod:`.governed`);
- :func:`open_telemetry`: MCAP telemetry of a rollout.

Light to import: torch and the simulator load inside the functions.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from legged_thermal.scenario.config import Scenario, scenario_overrides
from legged_thermal.scenario.tally import Tally, summarise

if TYPE_CHECKING:
    from legged_thermal.eval.governed import GovernedCommand
    from legged_thermal.progress import SimProgress


StepCallback = Callable[[int, Any, Any, dict[str, Any]], bool | None]
"""``on_step(step, obs, dones, extras)`` of :func:`rollout`; True ends the rollout."""


def make_env(task: str, scenario: Scenario, device: str, *, extra: list[str] = ()) -> Any:  # type: ignore[assignment]
    """The env of ``task`` set up for ``scenario`` (``extra``: further config overrides), payload on.

    On the CPU this sets torch to one thread unless ``OMP_NUM_THREADS`` says otherwise: the simulators step
    on one, an evaluation's few robots give a second nothing to share, and where the cores are busy (runs
    side by side) intra-op threads wait on each other, a hundredfold slower (``docs/BENCHMARKS.md``, CPU).
    """
    import os

    import torch

    if torch.device(device).type == "cpu" and "OMP_NUM_THREADS" not in os.environ:
        torch.set_num_threads(1)

    from legged_thermal.config import build
    from legged_thermal.envs.a1_thermal import A1ThermalEnv
    from legged_thermal.envs.config import TaskConfig
    from legged_thermal.envs.tasks import TASKS

    cfg = build(TaskConfig, TASKS.get(task).files(), [*scenario_overrides(scenario), *extra])
    env = A1ThermalEnv(cfg, device=device, backend=scenario.backend)
    env.payload_mass[:] = scenario.payload
    env.com_offset[:] = torch.tensor(scenario.payload_com, device=env.device)
    env.sim.set_payload(env.all_envs, env.payload_mass, env.com_offset)
    return env


def load_policy_for_eval(
    policy_path: Path,
    scenario: Scenario,
    device: str,
    *,
    extra: list[str] = (),  # type: ignore[assignment]
) -> tuple[Any, Callable, dict[str, Any]]:
    """(env, policy, spec) for an exported ``policy.pt``: the env of the policy's task in ``scenario``.

    The policy's ``policy.json`` must match the env's observation layout, or this raises.
    """
    from legged_thermal.learning.export import load_exported_policy, read_policy_spec

    task = read_policy_spec(policy_path)[1].get("task", "a1_thermal")
    env = make_env(task, scenario, device, extra=extra)
    module, spec = load_exported_policy(policy_path, env.policy_spec())
    module = module.to(env.device)
    return env, module, spec


def load_checkpoint_for_eval(
    checkpoint: Path, task: str, scenario: Scenario, device: str
) -> tuple[Any, Callable, dict[str, Any]]:
    """(env, policy, spec) for a training checkpoint of ``task``."""
    from legged_thermal.learning.runner import load_inference_policy

    env = make_env(task, scenario, device)
    policy = load_inference_policy(env, env.cfg.train, checkpoint, device=str(env.device))
    return env, policy, env.policy_spec()


@contextlib.contextmanager
def open_telemetry(
    path: str | Path | None,
    env: Any,
    env_ids: list[int] = (0,),  # type: ignore[assignment]
    *,
    live: Any = None,
    governor: bool = False,
) -> Iterator[Any]:
    """A :class:`RobotTelemetry` with the robot's 3D scene writing ``path`` for ``env_ids`` (closed on
    exit), or None; ``live`` (a :class:`~legged_thermal.telemetry.live.LiveServer`) serves it too;
    ``governor``: with the governor's channel."""
    if path is None:
        yield None
        return
    from legged_thermal.provenance import run_info
    from legged_thermal.telemetry import McapWriter, RobotTelemetry
    from legged_thermal.telemetry.live import TelemetryTee
    from legged_thermal.telemetry.scene import env_scene

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    metadata = {"run_info": json.dumps(run_info(str(env.device), env.cfg.seed))}
    with McapWriter(path, metadata=metadata) as writer:
        sink = writer if live is None else TelemetryTee(writer, live)
        joints, links = list(env.sim.joint_names), list(env.sim.body_names)
        scene = env_scene(env)
        yield RobotTelemetry(sink, joints, links, list(env_ids), scene=scene, governor=governor)


def rollout(env: Any, policy: Callable, steps: int, on_step: StepCallback) -> None:
    """Step ``policy`` in ``env`` for up to ``steps`` control steps.

    ``on_step(step, obs, dones, extras)`` is called after each with the env's outputs of control step
    ``step`` (0-based); the env holds the state after that step. It ends the rollout by returning True.
    All of it runs in ``torch.inference_mode`` (as rsl-rl's rollouts do), which cuts torch's overhead per
    operation, the larger part of a step of a few robots on a CPU; tensors made in the loop are inference
    tensors, which may be read but not changed in place after it.
    """
    import torch

    with torch.inference_mode():
        obs = env.get_observations()
        for step in range(steps):
            obs, _, dones, extras = env.step(policy(obs["policy"]))
            if on_step(step, obs, dones, extras):
                return


def make_tally(env: Any, scenario: Scenario, t_protect: float) -> Tally:
    """The :class:`~legged_thermal.scenario.tally.Tally` of ``scenario`` in ``env``, protection at
    ``t_protect`` [C], with the scenario's governor between its command and the policy
    (:class:`~legged_thermal.eval.governed.GovernedCommand`) when it has one."""

    def governed(tally: Tally) -> GovernedCommand:
        from legged_thermal.eval.governed import GovernedCommand

        return GovernedCommand(
            env,
            scenario.command,
            t_protect,
            scenario.governor,
            bin_steps=tally.timeline.bin_steps,
            num_steps=tally.num_steps,
        )

    return Tally(env, scenario, t_protect, governed=governed)


def run(
    env: Any,
    policy: Callable,
    scenario: Scenario,
    *,
    t_protect: float,
    telemetry: Any = None,
    log_every: int = 1,
    progress: SimProgress | None = None,
    perturb: Callable[[Any, int], None] | None = None,
) -> dict[str, Any]:
    """Run ``policy`` in ``env`` for the scenario, protection at ``t_protect`` [C]; see
    :func:`~legged_thermal.scenario.tally.summarise`.

    ``telemetry`` (from :func:`open_telemetry`) logs every ``log_every``-th step; ``progress`` gets the
    simulated time, the robots' temperatures and which robots walk after every step;
    ``perturb(env, step)``, called after each control step ``step``, may set disturbances for the steps
    that follow (pushes).
    """
    tally = make_tally(env, scenario, t_protect)
    simulated_s = 0.0

    def on_step(step: int, obs: Any, dones: Any, extras: dict[str, Any]) -> bool:
        nonlocal simulated_s
        walking = tally.update(step, dones, extras["time_outs"], extras.get("nonfinite"))
        sim_s = (step + 1) * env.dt
        if telemetry is not None and step % log_every == 0:
            snapshot = env.snapshot()
            if tally.governed is not None:
                snapshot["governor"] = tally.governed.snapshot()
            telemetry.log_step(sim_s, snapshot)
        if perturb is not None:
            perturb(env, step)
        simulated_s = sim_s
        if progress is not None:
            progress.update(sim_s, env, walking)
        return scenario.stop_when_all_stopped and step % 50 == 0 and bool(tally.stopped.all())

    rollout(env, tally.policy(policy), tally.num_steps, on_step)
    if progress is not None:
        progress.finish(simulated_s, env, ~tally.stopped)
    return summarise(tally)
