"""Training configuration, the rsl-rl runner with atomic checkpoints and per-iteration hooks, and ``train()``.

``train(env, cfg, log_dir, resume_from=..., export_spec=env.policy_spec())`` is the whole training entry
point:
it builds the runner from :func:`make_train_cfg`, resumes if asked, runs ``learn`` for the iterations that
remain
up to ``cfg.runner.max_iterations``, and exports the policy to ``log_dir/exported/``.

What the runner needs from the environment (an ``rsl_rl.env.VecEnv``): ``num_envs``, ``num_actions``,
``max_episode_length``, ``episode_length_buf``, ``device``, ``cfg``; ``get_observations()`` with groups
``policy`` (N, history_length * frame_dim, newest frame first) and ``critic`` (N, >= frame_dim + 3: frame,
true base velocity in observation units, ...); ``step()`` whose extras hold ``time_outs``, ``log`` scalars
and, with HIO, ``critic_pre_reset`` (N, critic_dim).

Iteration numbers: rsl-rl writes ``iter`` = the last *completed* iteration into ``model_<iter>.pt`` but its
``load`` restarts at that same iteration, running it twice. :class:`HIORunner` keeps the file format and
resumes
at ``iter + 1``; outside ``learn``, ``current_learning_iteration`` is the next iteration to run.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import io
import json
import os
import random
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import torch
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner
from rsl_rl.utils.logger import Logger

from legged_thermal.learning.checkpoint import (
    METADATA_KEY,
    CheckpointError,
    atomic_write,
    checkpoint_metadata,
    latest_checkpoint,
    load_checkpoint,
    save_checkpoint,
)
from legged_thermal.learning.export import export_policy
from legged_thermal.learning.symmetry import SymmetryConfig, symmetry_cfg

__all__ = [
    "HIOConfig",
    "HIORunner",
    "IterationCallback",
    "PPOConfig",
    "PolicyConfig",
    "RunnerConfig",
    "TrainConfig",
    "TrainResult",
    "latest_checkpoint",
    "make_runner",
    "make_train_cfg",
    "train",
]

IterationCallback = Callable[[int, dict[str, float]], None]
"""``on_iteration(iteration, scalars)``: the scalars rsl-rl logged this iteration, by tag
(``Train/mean_reward``,
``Loss/hio_vel_mse``, ``Perf/total_fps``, ``thermal/max_temperature`` ...)."""

HIO_ACTOR_CLASS = "legged_thermal.learning.models:HIOActor"
HIO_PPO_CLASS = "legged_thermal.learning.ppo:HIOPPO"


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyper-parameters (rsl-rl's ``algorithm`` section)."""

    learning_rate: float = 1e-3
    """Initial Adam learning rate; adapted with the KL when ``schedule`` is ``"adaptive"``."""
    num_learning_epochs: int = 5
    """Passes over each rollout."""
    num_mini_batches: int = 4
    """Mini-batches per pass (each also gets one HIO encoder step)."""
    schedule: Literal["adaptive", "fixed"] = "adaptive"
    """Learning-rate schedule."""
    desired_kl: float = 0.01
    """Target KL divergence of the adaptive schedule."""
    clip_param: float = 0.2
    """PPO ratio clip (also the value clip)."""
    gamma: float = 0.99
    """Discount factor per policy step."""
    lam: float = 0.95
    """GAE lambda."""
    value_loss_coef: float = 1.0
    """Weight of the value loss."""
    entropy_coef: float = 0.01
    """Weight of the entropy bonus."""
    max_grad_norm: float = 1.0
    """Gradient-norm clip of actor and critic."""
    use_clipped_value_loss: bool = True
    """Clip the value update as the policy ratio."""
    normalize_advantage_per_mini_batch: bool = False
    """Normalise advantages per mini-batch instead of per rollout."""
    optimizer: Literal["adam", "adamw", "sgd", "rmsprop"] = "adam"
    """PPO optimiser."""
    tf32_update: bool = True
    """Run the update's float32 matmuls (PPO's and the HIO encoder's, on CUDA) on TF32 tensor cores; the
    env's torch math stays float32. Only with the HIO encoder (``HIOPPO``)."""
    symmetry: SymmetryConfig = field(default_factory=SymmetryConfig)
    """Left-right mirror symmetry (rsl-rl's extension): data augmentation and/or a mirror loss."""


@dataclass(frozen=True)
class HIOConfig:
    """The HIO encoder (HIMLoco) and its training."""

    enabled: bool = True
    """Use the encoder. When False the actor is rsl-rl's plain ``MLPModel`` on the full ``policy`` history
    (H*F inputs, no velocity estimate) trained by plain PPO; the exported policy keeps the same interface."""
    frame_dim: int = 57
    """Size of one proprioceptive frame o_t."""
    history_length: int = 6
    """Frames in the ``policy`` observation, newest first."""
    encoder_hidden_dims: tuple[int, ...] = (128, 64)
    """Hidden sizes of the history encoder and of the target MLP."""
    latent_dim: int = 16
    """Size of the L2-normalised latent."""
    num_prototypes: int = 32
    """SwAV prototypes."""
    temperature: float = 3.0
    """SwAV softmax temperature; the prototype scores are divided by it (as HIMLoco does)."""
    sinkhorn_eps: float = 0.05
    """Sinkhorn-Knopp regularisation."""
    sinkhorn_iterations: int = 3
    """Sinkhorn-Knopp rounds."""
    learning_rate: float | None = None
    """Encoder Adam learning rate: None follows PPO's adaptive rate at every mini-batch, as HIMLoco does;
    a number is a fixed rate. A fixed 1e-3 (the default until 2026-12-13) moved a fine-tuned policy by
    KL 0.1-1.6 per update through the encoder alone (``Loss/hio_drift_kl``; 512 envs, CPU) while PPO's
    rate sat at 1e-5..2e-4 for its own KL target of 0.01, and the tracking collapsed with the largest
    drift (0.26 -> 0.41 m/s at iteration 50)."""
    max_grad_norm: float = 10.0
    """Encoder gradient-norm clip."""
    velocity_obs_scale: float = 2.0
    """Observation scale of the base velocity (obs = scale * v [m/s]); only converts the logged error to
    m/s."""


@dataclass(frozen=True)
class PolicyConfig:
    """Actor and critic networks."""

    actor_hidden_dims: tuple[int, ...] = (512, 256, 128)
    """Actor MLP hidden sizes."""
    critic_hidden_dims: tuple[int, ...] = (512, 256, 128)
    """Critic MLP hidden sizes."""
    activation: str = "elu"
    """Activation of every MLP (rsl-rl name)."""
    init_noise_std: float = 1.0
    """Initial standard deviation of the Gaussian action noise [action units]."""
    noise_std_type: Literal["scalar", "log"] = "scalar"
    """Parameterisation of the learnt standard deviation."""
    actor_obs_normalization: bool = False
    """Running mean/std normalisation of the actor input (the history); exported with the policy."""
    critic_obs_normalization: bool = False
    """Running mean/std normalisation of the critic input."""


@dataclass(frozen=True)
class RunnerConfig:
    """Rollouts, iterations, checkpoints and logging."""

    num_steps_per_env: int = 24
    """Environment steps per env and iteration (rollout length)."""
    max_iterations: int = 1500
    """Total iterations of the run; a resumed run stops at the same total."""
    save_interval: int = 50
    """Write ``model_<it>.pt`` every this many iterations (and at the end)."""
    seed: int = 1
    """Seed of torch and ``random`` (plus the rank in multi-GPU runs); the env seeds itself."""
    logger: str = "tensorboard"
    """rsl-rl log writer: ``"tensorboard"`` or a class path (``"WandbLogWriter"`` ...)."""
    run_name: str = ""
    """Shown by rsl-rl's logger."""
    max_minutes: float = 0.0
    """Wall-clock budget of this command [min]: after the iteration that exceeds it, save and stop (resume
    later with ``--resume``); 0 = none. Lets a long run be split across commands of a few minutes each."""
    init_at_random_ep_len: bool = True
    """Randomise the initial episode lengths (spreads resets over time)."""
    check_for_nan: bool = True
    """Raise if the env returns NaN."""
    console: Literal["concise", "rsl", "quiet"] = "concise"
    """Per-iteration console output: one line, rsl-rl's full block, or nothing."""
    console_keys: tuple[str, ...] = ("thermal/max_temperature", "Loss/hio_vel_error_mps")
    """Extra logged scalars shown on the concise line (env ``log`` keys or full tags), when present."""


@dataclass(frozen=True)
class TrainConfig:
    """Everything ``train()`` needs besides the environment."""

    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO hyper-parameters."""
    hio: HIOConfig = field(default_factory=HIOConfig)
    """The HIO encoder."""
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    """Actor and critic networks."""
    runner: RunnerConfig = field(default_factory=RunnerConfig)
    """Rollouts, iterations, checkpoints, logging."""


def make_train_cfg(cfg: TrainConfig) -> dict[str, Any]:
    """rsl-rl 5.5.1's ``train_cfg`` dict for ``cfg``: a fresh dict on every call (the runner mutates it)."""
    policy, hio = cfg.policy, cfg.hio
    actor: dict[str, Any] = {
        "class_name": "rsl_rl.models:MLPModel",
        "hidden_dims": list(policy.actor_hidden_dims),
        "activation": policy.activation,
        "obs_normalization": policy.actor_obs_normalization,
        "distribution_cfg": {
            "class_name": "rsl_rl.modules:GaussianDistribution",
            "init_std": policy.init_noise_std,
            "std_type": policy.noise_std_type,
        },
    }
    if hio.enabled:
        actor |= {
            "class_name": HIO_ACTOR_CLASS,
            "frame_dim": hio.frame_dim,
            "history_length": hio.history_length,
            "latent_dim": hio.latent_dim,
            "encoder_hidden_dims": list(hio.encoder_hidden_dims),
            "num_prototypes": hio.num_prototypes,
            "temperature": hio.temperature,
            "sinkhorn_eps": hio.sinkhorn_eps,
            "sinkhorn_iterations": hio.sinkhorn_iterations,
            "encoder_learning_rate": hio.learning_rate,
            "encoder_max_grad_norm": hio.max_grad_norm,
            "velocity_obs_scale": hio.velocity_obs_scale,
        }
    not_ppo_kwargs = {"symmetry"} if hio.enabled else {"symmetry", "tf32_update"}  # HIOPPO's, not PPO's
    return {
        "seed": cfg.runner.seed,
        "run_name": cfg.runner.run_name,
        "num_steps_per_env": cfg.runner.num_steps_per_env,
        "save_interval": cfg.runner.save_interval,
        "check_for_nan": cfg.runner.check_for_nan,
        "logger": cfg.runner.logger,
        "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
        "algorithm": {
            "class_name": HIO_PPO_CLASS if hio.enabled else "rsl_rl.algorithms:PPO",
            **{k: v for k, v in dataclasses.asdict(cfg.ppo).items() if k not in not_ppo_kwargs},
            "symmetry_cfg": symmetry_cfg(cfg.ppo.symmetry),
        },
        "actor": actor,
        "critic": {
            "class_name": "rsl_rl.models:MLPModel",
            "hidden_dims": list(policy.critic_hidden_dims),
            "activation": policy.activation,
            "obs_normalization": policy.critic_obs_normalization,
        },
    }


INIT_FROM_LOAD_CFG = {"actor": True, "critic": True, "optimizer": True, "iteration": False}
"""What ``train(init_from=...)`` takes from a checkpoint: the networks and both optimisers (with PPO's
learning rate), not the iteration. Fresh Adams would wreck a trained policy: their first steps move every
weight by the full learning rate (measured on the shipped baseline, 64 envs: KL 1.07 after one PPO step at
1e-3, 1.41 after 20 encoder steps)."""


class TimeBudgetReached(Exception):
    """Raised by the logger after the iteration that used up ``RunnerConfig.max_minutes``."""

    def __init__(self, iteration: int) -> None:
        super().__init__(f"time budget reached after iteration {iteration}")
        self.iteration = iteration


class _IterationLogger(Logger):
    """rsl-rl's logger that also hands each iteration's scalars to a callback and can print one line
    instead, and that keeps the episode statistics without a host sync per step.

    rsl-rl's ``process_env_step`` finds the finished episodes with ``nonzero()`` and copies their return
    and length to the host every env step, which makes the GPU wait for the host 24 times an iteration.
    Here each step's ends are kept on the device and handed to the same buffers once, when the iteration
    is logged: the same episodes in the same order.
    """

    def __init__(
        self,
        *args: Any,
        console: str = "concise",
        console_keys: Sequence[str] = (),
        on_iteration: IterationCallback | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(*args, **kwargs)
        self.console = console
        self.console_keys = tuple(console_keys)
        self.on_iteration = on_iteration
        self.deadline: float | None = None
        self.last_completed: int | None = None
        """The last iteration whose update and logging finished (None before the first)."""
        self._episode_ends: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = []
        """Per env step of this iteration: (done mask, return, length) of every env, on the device."""

    def process_env_step(
        self,
        rewards: torch.Tensor,
        dones: torch.Tensor,
        extras: dict,
        intrinsic_rewards: torch.Tensor | None = None,
    ) -> None:
        """rsl-rl's bookkeeping of one env step, with the finished episodes kept on the device."""
        if self.writer is None or intrinsic_rewards is not None:  # no logging, or RND: rsl-rl's own
            super().process_env_step(rewards, dones, extras, intrinsic_rewards)
            return
        if "episode" in extras:
            self.ep_extras.append(extras["episode"])
        elif "log" in extras:
            self.ep_extras.append(extras["log"])
        self.cur_reward_sum += rewards
        self.cur_episode_length += 1
        done = dones > 0
        self._episode_ends.append((done, self.cur_reward_sum.clone(), self.cur_episode_length.clone()))
        self.cur_reward_sum.masked_fill_(done, 0.0)
        self.cur_episode_length.masked_fill_(done, 0.0)

    def _flush_episode_ends(self) -> None:
        """Move this iteration's finished episodes into rsl-rl's buffers (one host copy)."""
        if not self._episode_ends:
            return
        done, returns, lengths = (torch.stack(column) for column in zip(*self._episode_ends, strict=True))
        self._episode_ends.clear()
        self.rewbuffer.extend(returns[done].cpu().tolist())  # step-major, env order: as rsl-rl adds them
        self.lenbuffer.extend(lengths[done].cpu().tolist())

    def log(self, it: int, start_it: int, total_it: int, *args: Any, **kwargs: Any) -> None:
        """Log as rsl-rl does, recording every ``add_scalar``; then print and call back."""
        if self.writer is None:  # other ranks, or no log_dir: rsl-rl logs nothing either
            return
        self._flush_episode_ends()
        writer, scalars = self.writer, {}
        add_scalar = writer.add_scalar

        def record(tag: str, value: Any, global_step: Any = None, *a: Any, **k: Any) -> Any:
            if not tag.endswith("/time"):  # rsl-rl repeats reward and length against wall time
                scalars[tag] = float(value)
            return add_scalar(tag, value, global_step, *a, **k)

        # Shadow the bound method on this instance only, so the writer's class (isinstance checks) is
        # unchanged
        writer.add_scalar = record  # type: ignore[method-assign]
        try:
            quiet = self.console != "rsl"
            with contextlib.redirect_stdout(io.StringIO()) if quiet else contextlib.nullcontext():
                super().log(it, start_it, total_it, *args, **kwargs)
        finally:
            del writer.add_scalar
        if self.on_iteration is not None:
            self.on_iteration(it, scalars)
        self.last_completed = it
        # The console line last: once it is out, an interrupt saves this iteration (a signal right after
        # the line used to find last_completed one behind)
        if self.console == "concise":
            print(self._line(it, start_it, total_it, scalars), flush=True)
        if self.deadline is not None and time.monotonic() > self.deadline:
            raise TimeBudgetReached(it)

    def _line(self, it: int, start_it: int, total_it: int, scalars: dict[str, float]) -> str:
        done = it + 1 - start_it
        eta = datetime.timedelta(seconds=int(self.tot_time / done * (total_it - it - 1)))
        parts = [f"it {it:>5d}/{total_it}", f"{scalars.get('Perf/total_fps', 0.0):>9,.0f} steps/s"]
        for label, tag, fmt in (
            ("reward", "Train/mean_reward", ".2f"),
            ("ep len", "Train/mean_episode_length", ".1f"),
        ):
            parts.append(f"{label} {scalars[tag]:{fmt}}" if tag in scalars else f"{label} n/a")
        for key in self.console_keys:
            for tag in (key, f"Episode/{key}"):
                if tag in scalars:
                    parts.append(f"{key.rsplit('/', 1)[-1]} {scalars[tag]:.3g}")
                    break
        parts.append(f"ETA {eta}")
        return " | ".join(parts)


class HIORunner(OnPolicyRunner):
    """rsl-rl's ``OnPolicyRunner`` with atomic, self-describing checkpoints, correct resume and an iteration
    hook.

    Works with any actor/algorithm rsl-rl accepts (HIO or plain MLP).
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
    ) -> None:
        """Build the runner.

        Args:
            env: The vectorised environment.
            train_cfg: From :func:`make_train_cfg` (consumed: pass a fresh dict).
            log_dir: Directory for checkpoints and logs; None disables both.
            device: Torch device of the models (``cuda:<LOCAL_RANK>`` when multi-GPU).
            policy_spec: The environment's policy spec, stored in checkpoints and compared on load.
            on_iteration: Called after every iteration with rsl-rl's logged scalars (rank 0, with a log_dir).
            console: ``"concise"``, ``"rsl"`` or ``"quiet"`` (see :class:`RunnerConfig`).
            console_keys: Extra scalars on the concise line.
        """
        actor_class = str(train_cfg["actor"]["class_name"])
        super().__init__(env, train_cfg, log_dir, device)
        self.logger = _IterationLogger(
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
                self.save(os.path.join(self.logger.log_dir, f"model_{done}.pt"))
                self.logger.stop_logging_writer()
                print(f"interrupted: saved model_{done}.pt; continue with --resume", flush=True)
            raise
        except TimeBudgetReached as stop:
            self.current_learning_iteration = stop.iteration
            if self.logger.log_dir is not None:
                self.save(os.path.join(self.logger.log_dir, f"model_{stop.iteration}.pt"))
                self.logger.stop_logging_writer()
            print(f"{stop}: {max_minutes:g} min; continue with --resume", flush=True)
        finally:
            self._in_learn = False
            self.logger.deadline = None
        # rsl-rl leaves the index of the last iteration run; make it the next one to run again
        self.current_learning_iteration += 1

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
) -> HIORunner:
    """Seed torch, check the env's observation sizes against ``cfg`` and build an :class:`HIORunner`.

    Args:
        env: The vectorised environment.
        cfg: The training configuration.
        log_dir: Run directory (checkpoints, tensorboard, ``exported/``); None disables logging and saving.
        device: Torch device; defaults to ``env.device``.
        policy_spec: The env's policy spec for checkpoints; defaults to ``env.policy_spec()`` when it exists.
        on_iteration: Per-iteration callback (see :data:`IterationCallback`).
    """
    rank = int(os.getenv("RANK", "0"))
    torch.manual_seed(cfg.runner.seed + rank)
    random.seed(cfg.runner.seed + rank)
    _check_observations(env, cfg.hio)
    if policy_spec is None and hasattr(env, "policy_spec"):
        policy_spec = env.policy_spec()
    return HIORunner(
        env,
        make_train_cfg(cfg),
        None if log_dir is None else str(log_dir),
        str(env.device) if device is None else device,
        policy_spec=policy_spec,
        on_iteration=on_iteration,
        console=cfg.runner.console,
        console_keys=cfg.runner.console_keys,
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
    runner: HIORunner = field(repr=False, compare=False)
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
            iteration);
            e.g. ``latest_checkpoint(old_run_dir)``.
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
        policy = export_policy(runner.alg.get_policy(), export_spec, log_dir / "exported")
    return TrainResult(
        first,
        runner.current_learning_iteration,
        None if checkpoint is None else Path(checkpoint),
        policy,
        runner,
    )


def _check_observations(env: VecEnv, hio: HIOConfig) -> None:
    """Raise a clear error if the env's observation groups do not have the sizes ``hio`` describes."""
    obs = env.get_observations()
    missing = [group for group in ("policy", "critic") if group not in obs]
    if missing:
        raise ValueError(
            f"The environment's observations lack the groups {missing}; it has {list(obs.keys())}."
        )
    history_dim = hio.frame_dim * hio.history_length
    if obs["policy"].shape[-1] != history_dim:
        raise ValueError(
            f"obs['policy'] has {obs['policy'].shape[-1]} entries; the config expects history_length "
            f"{hio.history_length} x frame_dim {hio.frame_dim} = {history_dim}."
        )
    if hio.enabled and obs["critic"].shape[-1] < hio.frame_dim + 3:
        raise ValueError(
            f"obs['critic'] has {obs['critic'].shape[-1]} entries; HIO needs at least frame_dim + 3 = "
            f"{hio.frame_dim + 3} (frame, then the true base velocity)."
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
