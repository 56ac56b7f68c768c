"""The rsl-rl runner with atomic, self-describing checkpoints and correct resume, and ``train()``.

``train(env, cfg, log_dir, resume_from=..., export_spec=env.policy_spec())`` is the whole training entry
point: it builds the runner (:func:`make_runner`), resumes if asked, runs ``learn`` for the iterations that
remain up to ``cfg.runner.max_iterations``, and exports the policy to ``log_dir/exported/``.

What the runner needs from the environment (an ``rsl_rl.env.VecEnv``): ``num_envs``, ``num_actions``,
``max_episode_length``, ``episode_length_buf``, ``device``; ``cfg``, the task's
:class:`~legged_thermal.envs.config.TaskConfig` (its ``seed`` and its ``env.observations``);
``get_observations()`` with groups ``policy`` (N, history_length * frame_dim, newest frame first) and
``critic`` (N, >= frame_dim + 3: frame, true base velocity in observation units, ...); ``step()`` whose
extras hold ``time_outs``, ``log`` scalars and, with HIO, ``critic_pre_reset`` (N, critic_dim).

With ``graph_step`` (``env.graph_step``) rsl-rl gets the env wrapped in a
:class:`~legged_thermal.learning.graph_rollout.GraphStepEnv`, whose steps replay CUDA graphs; ``learn`` is
rsl-rl's own either way. With ``train.ppo.graph_update`` the config names the algorithm class that updates
with CUDA graphs (:class:`~legged_thermal.learning.graph_update.GraphUpdateHIOPPO`); the runner does not know.

Iteration numbers: rsl-rl writes ``iter`` = the last *completed* iteration into ``model_<iter>.pt`` but its
``load`` restarts at that same iteration, running it twice. :class:`ResumableRunner` keeps the file format and
resumes at ``iter + 1``; outside ``learn``, ``current_learning_iteration`` is the next iteration to run.
"""

from __future__ import annotations

import dataclasses
import json
import os
import random
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner

from legged_thermal.learning.checkpoint import (
    METADATA_KEY,
    CheckpointError,
    atomic_write,
    checkpoint_metadata,
    load_checkpoint,
    save_checkpoint,
)
from legged_thermal.learning.config import TrainConfig
from legged_thermal.learning.export import export_policy
from legged_thermal.learning.graph_rollout import GraphStepEnv
from legged_thermal.learning.logger import IterationCallback, IterationLogger, TimeBudgetReached
from legged_thermal.learning.rsl_cfg import make_train_cfg, observation_layout

INIT_FROM_LOAD_CFG = {"actor": True, "critic": True, "optimizer": True, "iteration": False}
"""What ``train(init_from=...)`` takes from a checkpoint: the networks and both optimisers (with PPO's
learning rate), not the iteration. Fresh Adams would wreck a trained policy (docs/LEARNING.md, "rsl-rl-lib
5.5.1")."""


class ResumableRunner(OnPolicyRunner):
    """rsl-rl's ``OnPolicyRunner`` with atomic, self-describing checkpoints, correct resume, a time budget
    that stops with a checkpoint, and an iteration hook
    (:class:`~legged_thermal.learning.logger.IterationLogger`).

    Works with any actor and algorithm rsl-rl accepts (HIOPPO, its graph-update subclass, plain PPO).
    """

    def __init__(
        self,
        env: VecEnv,
        train_cfg: dict[str, Any],
        log_dir: str | None = None,
        device: str = "cpu",
        *,
        policy_spec: dict[str, Any] | None = None,
        on_iteration: IterationCallback | None = None,
        console: str = "concise",
        console_keys: Sequence[str] = (),
        graph_step: bool = False,
    ) -> None:
        """Build the runner.

        Args:
            env: The vectorised environment.
            train_cfg: From :func:`~legged_thermal.learning.rsl_cfg.make_train_cfg` (consumed: pass a fresh
                dict).
            log_dir: Directory for checkpoints and logs; None disables both.
            device: Torch device of the models (``cuda:<LOCAL_RANK>`` when multi-GPU).
            policy_spec: The environment's policy spec, stored in checkpoints and compared on load.
            on_iteration: Called after every iteration with rsl-rl's logged scalars (rank 0, with a log_dir).
            console: ``"concise"``, ``"rsl"`` or ``"quiet"`` (see ``RunnerConfig.console``).
            console_keys: Extra scalars on the concise line.
            graph_step: Step the env as CUDA graphs (``env.graph_step``: a
                :class:`~legged_thermal.learning.graph_rollout.GraphStepEnv`; eagerly on a CPU).
        """
        actor_class = str(train_cfg["actor"]["class_name"])
        if graph_step:  # the env checks for NaN once per rollout, rsl-rl's check reads the host every step
            check_nan = bool(train_cfg.get("check_for_nan", True))
            rollout_steps = int(train_cfg["num_steps_per_env"])
            env = GraphStepEnv(env, rollout_steps=rollout_steps, check_nan=check_nan)
            train_cfg["check_for_nan"] = False
        super().__init__(env, train_cfg, log_dir, device)
        self.logger = IterationLogger(
            log_dir=log_dir,
            cfg=self.cfg,
            env_cfg=self.env.cfg,
            num_envs=self.env.num_envs,
            is_distributed=self.is_distributed,
            gpu_world_size=self.gpu_world_size,
            gpu_global_rank=self.gpu_global_rank,
            device=self.device,
            console=console,
            console_keys=console_keys,
            on_iteration=on_iteration,
        )
        obs_dims = {str(key): int(value.shape[-1]) for key, value in self.env.get_observations().items()}
        self.checkpoint_metadata = checkpoint_metadata(obs_dims, actor_class, policy_spec)
        self._in_learn = False

    def learn(
        self, num_learning_iterations: int, init_at_random_ep_len: bool = False, *, max_minutes: float = 0.0
    ) -> None:
        """Run ``num_learning_iterations`` iterations from ``current_learning_iteration`` (none if <= 0).

        With ``max_minutes`` > 0, stop after the iteration that exceeds that wall time, with a checkpoint.
        """
        if num_learning_iterations <= 0:
            return
        self._in_learn = True
        self.logger.deadline = time.monotonic() + 60.0 * max_minutes if max_minutes > 0 else None
        try:
            super().learn(num_learning_iterations, init_at_random_ep_len)
        except KeyboardInterrupt:  # Ctrl-C, or SIGTERM turned into one by train.py: keep what is done
            done = self.logger.last_completed
            if done is not None and self.logger.log_dir is not None:
                self.current_learning_iteration = done
                self._save_and_stop(done)
                print(f"interrupted: saved model_{done}.pt; continue with --resume", flush=True)
            raise
        except TimeBudgetReached as stop:
            self.current_learning_iteration = stop.iteration
            if self.logger.log_dir is not None:
                self._save_and_stop(stop.iteration)
            print(f"{stop}: {max_minutes:g} min; continue with --resume", flush=True)
        finally:
            self._in_learn = False
            self.logger.deadline = None
        # rsl-rl leaves the index of the last iteration run; make it the next one to run again
        self.current_learning_iteration += 1

    def _save_and_stop(self, iteration: int) -> None:
        """Save ``model_<iteration>.pt`` and finish the log writer (a run stopped early)."""
        self.save(os.path.join(self.logger.log_dir, f"model_{iteration}.pt"))
        self.logger.stop_logging_writer()

    def save(self, path: str, infos: dict | None = None) -> None:
        """Write a checkpoint atomically; ``iter`` is the last completed iteration (rsl-rl's convention)."""
        completed = self.current_learning_iteration if self._in_learn else self.current_learning_iteration - 1
        saved = self.alg.save()
        saved["iter"] = completed
        saved["infos"] = infos
        saved[METADATA_KEY] = self.checkpoint_metadata
        save_checkpoint(path, saved)
        self.logger.save_model(path, completed)

    def load(
        self,
        path: str | os.PathLike,
        load_cfg: dict | None = None,
        strict: bool = True,
        map_location: str | None = None,
        *,
        ignore_spec_keys: tuple[str, ...] = (),
    ) -> dict | None:
        """Load a checkpoint (checked against this model and spec) and continue after its iteration.

        Args:
            path: Checkpoint file.
            load_cfg: What to load, as in rsl-rl (``actor``, ``critic``, ``optimizer``, ``iteration``); None
                = all.
            strict: Strict state-dict loading.
            map_location: Device of the loaded tensors; defaults to the runner's device.
            ignore_spec_keys: Policy-spec entries that may differ (``("task",)`` to start one task from
                another's policy).

        Returns:
            The ``infos`` stored with the checkpoint.
        """
        expected = dict(self.checkpoint_metadata)
        if "spec" in expected:
            expected["spec"] = {k: v for k, v in expected["spec"].items() if k not in ignore_spec_keys}
        data = load_checkpoint(path, expected=expected, map_location=map_location or self.device)
        if (load_cfg is None or load_cfg.get("optimizer")) and "optimizer_state_dict" not in data:
            raise CheckpointError(
                f"{path} has no optimiser state (a policy-only file?): resuming or starting from it needs a "
                "training checkpoint model_*.pt."
            )
        if self.alg.load(data, load_cfg, strict):
            self.current_learning_iteration = int(data["iter"]) + 1
        return data["infos"]


def make_runner(
    env: VecEnv,
    cfg: TrainConfig,
    log_dir: str | os.PathLike | None,
    device: str | None = None,
    *,
    policy_spec: dict[str, Any] | None = None,
    on_iteration: IterationCallback | None = None,
    graph_step: bool | None = None,
) -> ResumableRunner:
    """Seed torch and ``random`` with the task's ``seed`` and build an :class:`ResumableRunner` for the env's
    :func:`~legged_thermal.learning.rsl_cfg.observation_layout`.

    Args:
        env: The vectorised environment (``env.cfg.seed``: train.py adds the rank in multi-GPU runs).
        cfg: The training configuration.
        log_dir: Run directory (checkpoints, tensorboard, ``exported/``); None disables logging and saving.
        device: Torch device; defaults to ``env.device``.
        policy_spec: The env's policy spec for checkpoints; defaults to ``env.policy_spec()`` when it exists.
        on_iteration: Per-iteration callback (see :data:`~legged_thermal.learning.logger.IterationCallback`).
        graph_step: Step the env as CUDA graphs; defaults to the task's ``env.graph_step``.
    """
    torch.manual_seed(env.cfg.seed)
    random.seed(env.cfg.seed)
    layout = observation_layout(env, hio=cfg.hio.enabled)
    if policy_spec is None and hasattr(env, "policy_spec"):
        policy_spec = env.policy_spec()
    if graph_step is None:
        graph_step = bool(getattr(getattr(env.cfg, "env", None), "graph_step", False))
    return ResumableRunner(
        env,
        make_train_cfg(cfg, layout),
        None if log_dir is None else str(log_dir),
        str(env.device) if device is None else device,
        policy_spec=policy_spec,
        on_iteration=on_iteration,
        console=cfg.runner.console,
        console_keys=cfg.runner.console_keys,
        graph_step=graph_step,
    )


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` did."""

    first_iteration: int
    """First iteration run (0, or the one after the resumed checkpoint's)."""
    next_iteration: int
    """The iteration a further resume would start at."""
    checkpoint: Path | None
    """Final checkpoint (None on ranks other than 0)."""
    policy: Path | None
    """Exported ``policy.pt`` (None on ranks other than 0)."""
    runner: ResumableRunner = field(repr=False, compare=False)
    """The runner, for inspection."""


def train(
    env: VecEnv,
    cfg: TrainConfig,
    log_dir: str | os.PathLike,
    *,
    resume_from: str | os.PathLike | None = None,
    init_from: str | os.PathLike | None = None,
    export_spec: dict[str, Any],
    on_iteration: IterationCallback | None = None,
    device: str | None = None,
) -> TrainResult:
    """Train (or resume) up to ``cfg.runner.max_iterations`` iterations, save, and export the policy.

    Args:
        env: The vectorised environment.
        cfg: The training configuration (written to ``log_dir/train_config.json``).
        log_dir: Run directory.
        resume_from: Checkpoint to continue from (weights, optimiser states, learning rate, encoder,
            iteration); e.g. ``latest_checkpoint(old_run_dir)``.
        init_from: Checkpoint whose actor (with the encoder), critic and optimiser states start a new run,
            possibly of another task with the same observations (e.g. ``a1_thermal`` from an
            ``a1_baseline`` policy); the iteration count starts at 0. Not together with ``resume_from``.
        export_spec: The env's ``policy_spec()``: stored in checkpoints and written to
            ``exported/policy.json``.
        on_iteration: ``on_iteration(iteration, scalars)`` after every iteration.
        device: Torch device; defaults to ``env.device``.
    """
    log_dir = Path(log_dir)
    runner = make_runner(env, cfg, log_dir, device, policy_spec=export_spec, on_iteration=on_iteration)
    is_main = runner.gpu_global_rank == 0
    if is_main:
        text = json.dumps(dataclasses.asdict(cfg), indent=2, sort_keys=True) + "\n"
        atomic_write(log_dir / "train_config.json", lambda f: f.write(text.encode()))
    if resume_from is not None and init_from is not None:
        raise ValueError("train(): give resume_from or init_from, not both.")
    if resume_from is not None:
        runner.load(resume_from)
    if init_from is not None:
        runner.load(init_from, load_cfg=INIT_FROM_LOAD_CFG, ignore_spec_keys=("task",))
    first = runner.current_learning_iteration
    runner.learn(
        cfg.runner.max_iterations - first,
        init_at_random_ep_len=cfg.runner.init_at_random_ep_len,
        max_minutes=cfg.runner.max_minutes,
    )
    checkpoint = policy = None
    if is_main:
        ran = runner.current_learning_iteration > first
        checkpoint = log_dir / f"model_{runner.current_learning_iteration - 1}.pt" if ran else resume_from
        commands = getattr(getattr(getattr(env, "cfg", None), "env", None), "commands", None)
        ranges = commands.ranges if commands is not None else None  # the env's, --set included
        policy = export_policy(
            runner.alg.get_policy(),
            export_spec,
            log_dir / "exported",
            command_ranges=ranges,
            mirror_averaged=cfg.policy.mirror_averaged_export,
        )
    return TrainResult(
        first,
        runner.current_learning_iteration,
        None if checkpoint is None else Path(checkpoint),
        policy,
        runner,
    )


def load_inference_policy(
    env: VecEnv, cfg: TrainConfig, checkpoint: str | os.PathLike, *, device: str | None = None
) -> torch.nn.Module:
    """The deterministic policy of ``checkpoint``: a module mapping the ``policy`` history to actions.

    It is the module that the TorchScript export would contain (encoder included), not yet scripted.
    """
    runner = make_runner(env, cfg, None, device)
    runner.load(checkpoint)
    runner.alg.eval_mode()
    return runner.alg.get_policy().as_jit().to(device or str(env.device)).eval()
