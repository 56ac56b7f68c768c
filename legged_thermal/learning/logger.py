"""The training logger: rsl-rl's ``Logger`` that also hands each iteration's scalars to a callback, prints one
line instead of rsl-rl's block, stops at a wall-clock budget and keeps the episode statistics without a host
sync per env step.

It uses rsl-rl-lib 5.5.1's public interfaces: the scalars are recorded by a ``LogWriter``
(:class:`ScalarRecorder`) put around the writer that rsl-rl builds, ``log()`` is extended, not copied; the
uses of rsl-rl's private state (the episode buffers, the step extras) are in
:mod:`legged_thermal.learning.rsl_mirror`. ``log()`` hands rsl-rl the iteration's env extras already
averaged and on the host (:func:`~legged_thermal.learning.rsl_mirror.step_means_on_host`, one host copy per
iteration): rsl-rl's ``Logger.log`` reads every key's mean separately, a sync each on a GPU.
"""

from __future__ import annotations

import contextlib
import datetime
import io
import pathlib
import time
from collections.abc import Callable, Sequence
from typing import Any

import torch
from rsl_rl.utils import LogWriter, WandbLogWriter
from rsl_rl.utils.logger import Logger

from legged_thermal.learning.rsl_mirror import DeferredEpisodeStats, step_means_on_host

IterationCallback = Callable[[int, dict[str, float]], None]
"""``on_iteration(iteration, scalars)``: the scalars rsl-rl logged this iteration, by tag
(``Train/mean_reward``, ``Loss/hio_vel_mse``, ``Perf/total_fps``, ``thermal/max_temperature`` ...)."""


class TimeBudgetReached(Exception):
    """Raised by the logger after the iteration that used up ``RunnerConfig.max_minutes``."""

    def __init__(self, iteration: int) -> None:
        super().__init__(f"time budget reached after iteration {iteration}")
        self.iteration = iteration


class ScalarRecorder(LogWriter):
    """The writer rsl-rl built (tensorboard's ``SummaryWriter`` or a ``LogWriter``), passed every call, and
    the scalars written since the last :meth:`take`."""

    def __init__(self, writer: Any) -> None:
        self.writer = writer
        self.scalars: dict[str, float] = {}

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        """Record and pass on one scalar; rsl-rl's repeats against wall time (``*/time``) are not recorded."""
        if tag.endswith("/time"):
            if isinstance(self.writer, WandbLogWriter):  # rsl-rl sends W&B none (its steps must increase)
                return
        else:
            self.scalars[tag] = float(scalar_value)
        self.writer.add_scalar(tag, scalar_value, global_step)

    def take(self) -> dict[str, float]:
        """The scalars recorded since the last call, by tag."""
        scalars, self.scalars = self.scalars, {}
        return scalars

    def store_config(self, env_cfg: dict | object, train_cfg: dict) -> None:
        if isinstance(self.writer, LogWriter):
            self.writer.store_config(env_cfg, train_cfg)

    def save_model(self, model_path: str, it: int) -> None:
        if isinstance(self.writer, LogWriter):
            self.writer.save_model(model_path, it)

    def save_file(self, path: str) -> None:
        if isinstance(self.writer, LogWriter):
            self.writer.save_file(path)

    def save_video(self, video: pathlib.Path, it: int) -> None:
        if isinstance(self.writer, LogWriter):
            self.writer.save_video(video, it)

    def stop(self) -> None:
        """Finish the run: the ``LogWriter``'s ``stop``, or close tensorboard's file."""
        if isinstance(self.writer, LogWriter):
            self.writer.stop()
        else:
            self.writer.close()


class IterationLogger(Logger):
    """rsl-rl's logger with an iteration callback, a concise console line, a time budget and the episode
    statistics kept on the device until the iteration is logged."""

    def __init__(
        self,
        *args: Any,
        console: str = "concise",
        console_keys: Sequence[str] = (),
        on_iteration: IterationCallback | None = None,
        **kwargs: Any,
    ) -> None:
        """Build the logger.

        Args:
            args: rsl-rl ``Logger``'s arguments.
            console: ``"concise"``, ``"rsl"`` or ``"quiet"`` (see ``RunnerConfig.console``).
            console_keys: Extra scalars on the concise line (env ``log`` keys or full tags).
            on_iteration: Called after every logged iteration with its scalars.
            kwargs: rsl-rl ``Logger``'s keyword arguments.
        """
        super().__init__(*args, **kwargs)
        self.console = console
        self.console_keys = tuple(console_keys)
        self.on_iteration = on_iteration
        self.deadline: float | None = None
        """``time.monotonic()`` after which the next logged iteration raises :class:`TimeBudgetReached`."""
        self.last_completed: int | None = None
        """The last iteration whose update and logging finished (None before the first)."""
        self.episodes = DeferredEpisodeStats(self)
        self.elapsed_s = 0.0
        """Collection and learning time of the iterations logged so far [s]."""

    def init_logging_writer(self) -> None:
        """rsl-rl's writer (and code state), behind a :class:`ScalarRecorder`."""
        super().init_logging_writer()
        if self.writer is not None:
            self.writer = ScalarRecorder(self.writer)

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
        self.episodes.add_step(rewards, dones, extras)

    def log(
        self,
        it: int,
        start_it: int,
        total_it: int,
        collect_time: float,
        learn_time: float,
        *args: Any,
        **kwargs: Any,
    ) -> None:
        """Log as rsl-rl does (its console block only with ``console="rsl"``); then call back and print."""
        if self.writer is None:  # other ranks, or no log_dir: rsl-rl logs nothing either
            return
        self.episodes.flush()
        self.elapsed_s += collect_time + learn_time
        if self.ep_extras:
            self.ep_extras[:] = [step_means_on_host(self.ep_extras, self.device)]
        quiet = self.console != "rsl"
        # rsl-rl moves each extra to self.device to average it: the host's means stay on the host
        device, self.device = self.device, "cpu"
        try:
            with contextlib.redirect_stdout(io.StringIO()) if quiet else contextlib.nullcontext():
                super().log(it, start_it, total_it, collect_time, learn_time, *args, **kwargs)
        finally:
            self.device = device
        scalars = self.writer.take()
        if self.on_iteration is not None:
            self.on_iteration(it, scalars)
        self.last_completed = it
        # The console line last: once it is out, an interrupt saves this iteration (a signal right after
        # the line used to find last_completed one behind)
        if self.console == "concise":
            print(self.line(it, start_it, total_it, scalars), flush=True)
        if self.deadline is not None and time.monotonic() > self.deadline:
            raise TimeBudgetReached(it)

    def line(self, it: int, start_it: int, total_it: int, scalars: dict[str, float]) -> str:
        """The concise console line of iteration ``it``."""
        done = it + 1 - start_it
        eta_s = self.elapsed_s / done * (total_it - it - 1)
        if self.deadline is not None:  # a time budget ends the run first
            eta_s = min(eta_s, max(self.deadline - time.monotonic(), 0.0))
        eta = datetime.timedelta(seconds=int(eta_s))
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
