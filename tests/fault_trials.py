"""Fault-injection trials: training processes killed hard (SIGKILL) and resumed, and simulator worlds made
non-finite; each trial returns what happened, for ``tests/test_crash_safety.py`` and for the counts in
docs/BAD_INPUT.md (``tests/bad_input_table.py``).

Kill trials run a tiny CPU training (plain MuJoCo, 2 envs, small networks, a checkpoint every iteration)
as ``train.py`` does from the command line, kill it at a random moment (``"random"``) or the moment a
checkpoint's temporary file appears (``"write"``), and check: every ``model_*.pt`` left loads, the newest
holds exactly the parameters of an uninterrupted run of the same seed at that iteration (CPU training is
deterministic), and ``--resume`` continues from it with the next iteration. With ``corrupt_newest`` the
newest checkpoint is damaged before the resume, which must then skip it with a warning naming it and
continue from the one before.
"""

from __future__ import annotations

import contextlib
import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
TASK = "a1_baseline"
ITERATIONS = 40
"""Iterations of every kill-trial run (and of the reference run)."""
TINY_TRAINING = [
    "--backend", "mujoco", "--num-envs", "2", "--max-iterations", str(ITERATIONS),
    "--set", "train.runner.num_steps_per_env=4", "--set", "train.runner.save_interval=1",
    "--set", "train.ppo.num_learning_epochs=1", "--set", "train.ppo.num_mini_batches=1",
    "--set", "train.policy.actor_hidden_dims=[64, 64]", "--set", "train.policy.critic_hidden_dims=[64, 64]",
    "--set", "train.hio.encoder_hidden_dims=[32]",
]  # fmt: skip
"""train.py arguments of the kill trials: about a second an iteration on a CPU core."""


def train_command(log_root: Path, run_name: str, *extra: str) -> list[str]:
    """train.py of a kill trial, writing ``log_root/<task>/<run_name>``."""
    return [
        sys.executable, "train.py", "--task", TASK, *TINY_TRAINING,
        "--log-root", str(log_root), "--run-name", run_name, *extra,
    ]  # fmt: skip


def _start(command: list[str]) -> subprocess.Popen:
    environment = os.environ | {"OMP_NUM_THREADS": "1"}  # the same arithmetic in every process
    return subprocess.Popen(
        command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=environment
    )


def reference_run(log_root: Path) -> Callable[[], Path]:
    """Start the uninterrupted run (``log_root/<task>/reference``) that the trials' checkpoints must match;
    returns a function that waits for it and gives its folder."""
    process = _start(train_command(log_root, "reference"))

    def finished() -> Path:
        output = process.communicate(timeout=600)[0] if process.returncode is None else ""
        if process.returncode != 0:
            raise RuntimeError(f"the reference run failed ({process.returncode}):\n{output[-3000:]}")
        return run_dir(log_root, "reference")

    return finished


def run_dir(log_root: Path, run_name: str) -> Path:
    return log_root / TASK / run_name


@dataclass
class KillOutcome:
    """What one kill trial found."""

    mode: str
    """``random`` or ``write``."""
    killed_mid_write: bool
    """A checkpoint's temporary file was left: the process died while writing it."""
    all_checkpoints_load: bool
    """Every ``model_*.pt`` left loads (none is partial)."""
    resumed_from: str
    """The checkpoint ``--resume`` continued from."""
    expected_resume: str
    """The newest complete checkpoint (the one before it with ``corrupt_newest``)."""
    identical_parameters: bool
    """``resumed_from`` holds the reference run's parameters and optimiser states of that iteration."""
    continued: bool
    """The resumed command ran the next iteration and saved it."""
    warned: bool | None
    """With ``corrupt_newest``: the resume named the skipped file in a warning."""

    @property
    def ok(self) -> bool:
        return (
            self.all_checkpoints_load
            and self.resumed_from == self.expected_resume
            and self.identical_parameters
            and self.continued
            and self.warned is not False
        )


def _wait_for_line(process: subprocess.Popen, prefix: str, lines: list[str]) -> bool:
    """Read ``process``'s output into ``lines`` until a line starts with ``prefix``; False at its end."""
    for line in process.stdout:  # type: ignore[union-attr]
        lines.append(line)
        if line.startswith(prefix):
            return True
    return False


def _temporary_files(folder: Path) -> list[Path]:
    return list(folder.glob(".model_*.pt.*.tmp"))


def kill(process: subprocess.Popen, folder: Path, mode: str, rng: random.Random) -> None:
    """SIGKILL ``process`` (a training writing ``folder``) after its second iteration and a random delay
    (``random``), or at the next checkpoint write after that delay, as soon as its temporary file appears
    (``write``)."""
    lines: list[str] = []
    if not _wait_for_line(process, "it     1/", lines):
        raise RuntimeError("the training ended before its second iteration:\n" + "".join(lines[-20:]))
    time.sleep(rng.uniform(0.0, 2.0))
    if mode == "write":
        deadline = time.monotonic() + 60.0
        while not _temporary_files(folder) and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.0002)
    process.send_signal(signal.SIGKILL)
    process.communicate(timeout=60)


def _same_state(a: dict[str, Any], b: dict[str, Any]) -> bool:
    import torch

    keys = ("actor_state_dict", "critic_state_dict", "optimizer_state_dict", "hio_optimizer_state_dict")
    return all(_equal(a[key], b[key], torch) for key in keys) and a["iter"] == b["iter"]


def _equal(a: Any, b: Any, torch: Any) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_equal(a[k], b[k], torch) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(_equal(x, y, torch) for x, y in zip(a, b, strict=True))
    if isinstance(a, torch.Tensor):
        return torch.equal(a, b)
    return a == b


def corrupt(path: Path) -> None:
    """Flip 64 bytes in the middle of ``path`` (a damaged copy: it still opens as a zip archive)."""
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 64] = bytes(b ^ 0xFF for b in data[middle : middle + 64])
    path.write_bytes(bytes(data))


def kill_trial(
    log_root: Path,
    name: str,
    mode: str,
    rng: random.Random,
    reference: Callable[[], Path],
    *,
    corrupt_newest: bool = False,
) -> KillOutcome:
    """One trial: train, SIGKILL (``mode``), check the checkpoints, resume for one iteration.

    Args:
        log_root: Root of the run folders.
        name: The trial's run name.
        mode: ``random`` or ``write`` (see :func:`kill`).
        rng: Source of the random delay.
        reference: Returns the folder of the reference run once it has finished (:func:`reference_run`).
        corrupt_newest: Damage the newest checkpoint before resuming.
    """
    from legged_thermal.learning.checkpoint import CheckpointError, list_checkpoints, load_checkpoint

    folder = run_dir(log_root, name)
    kill(_start(train_command(log_root, name)), folder, mode, rng)
    killed_mid_write = bool(_temporary_files(folder))
    checkpoints = list_checkpoints(folder)
    loaded = {}
    for path in checkpoints:
        with contextlib.suppress(CheckpointError):
            loaded[path] = load_checkpoint(path, map_location="cpu")
    expected = checkpoints[-1]
    if corrupt_newest:
        corrupt(expected)
        expected = checkpoints[-2]
    stored = load_checkpoint(reference() / expected.name, map_location="cpu")
    identical = _same_state(loaded[expected], stored)
    done = int(loaded[expected]["iter"])
    command = [*train_command(log_root, name, "--resume"), "--max-iterations", str(done + 2)]
    resumed = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=600)
    output = resumed.stdout + resumed.stderr
    started = [line for line in output.splitlines() if line.startswith("resuming from ")]
    return KillOutcome(
        mode=mode,
        killed_mid_write=killed_mid_write,
        all_checkpoints_load=len(loaded) == len(checkpoints),
        resumed_from=started[0].removeprefix("resuming from ") if started else "",
        expected_resume=str(expected),
        identical_parameters=identical,
        continued=resumed.returncode == 0
        and f"it {done + 1:>5d}/{done + 2}" in output
        and (folder / f"model_{done + 1}.pt").is_file(),
        warned=f"warning: {checkpoints[-1]}" in output if corrupt_newest else None,
    )


def kill_trials(log_root: Path, trials: int, seed: int = 0) -> list[KillOutcome]:
    """``trials`` kill trials, modes alternating ``random`` and ``write``, every third with its newest
    checkpoint damaged; the reference run goes alongside the first."""
    rng = random.Random(seed)
    reference = reference_run(log_root)
    return [
        kill_trial(
            log_root, f"trial{i}", ("random", "write")[i % 2], rng, reference, corrupt_newest=i % 3 == 2
        )
        for i in range(trials)
    ]


INJECTIONS = {
    "NaN joint speed": ("qvel", 6, "joint_vel", float("nan")),
    "inf trunk position": ("qpos", 0, "base_pos", float("inf")),
}
"""What a non-finite trial puts in one world: (plain MuJoCo's ``MjData`` field and index, Newton's state
view, value); the index and the view's column 0 are the first joint speed and the trunk's x."""


def poison(sim: Any, env_id: int, what: str = "both") -> None:
    """A blow-up in world ``env_id`` of either backend: a NaN joint speed and/or an inf trunk position
    (``what``: a key of :data:`INJECTIONS` or ``both``)."""
    for kind in list(INJECTIONS) if what == "both" else [what]:
        field, index, view, value = INJECTIONS[kind]
        if hasattr(sim, "datas"):  # plain MuJoCo: its MjData holds the state (the tensors are copies)
            getattr(sim.datas[env_id], field)[index] = value
        else:  # Newton: the tensors are views of the state
            getattr(sim, view)[env_id, 0] = value


STATE = ("joint_pos", "joint_vel", "base_pos", "base_quat", "base_lin_vel_b", "torque_rms", "body_pos_w")
"""Simulator state compared between twin envs."""


@dataclass
class NonfiniteOutcome:
    """What one injection into one world of a running env found after the next step."""

    backend: str
    injected: str
    finite: bool
    """Every observation (policy, critic, the HIO target) and reward of the step is finite."""
    restarted: bool
    """The world ended its episode as a time-out with reward 0, flagged, and starts a new one."""
    others_untouched: bool
    """Every never-injected world is bit-identical to a twin env's that took the same actions."""

    @property
    def ok(self) -> bool:
        return self.finite and self.restarted and self.others_untouched


def nonfinite_trials(backend: str, trials: int, seed: int = 0, num_envs: int = 8) -> list[NonfiniteOutcome]:
    """Inject a non-finite value into a different world every other step of an a1_thermal env (the
    injections in turn) and compare with a twin env; ``trials`` < ``num_envs``."""
    import torch

    from legged_thermal.config import build
    from legged_thermal.envs.a1_thermal import A1ThermalEnv
    from legged_thermal.envs.config import TaskConfig
    from legged_thermal.envs.tasks import TASKS

    cfg = build(TaskConfig, TASKS.get("a1_thermal").files(), [f"env.num_envs={num_envs}"])
    env, twin = (A1ThermalEnv(cfg, device="cpu", backend=backend) for _ in range(2))
    generator = torch.Generator().manual_seed(seed)
    worlds = torch.randperm(num_envs, generator=generator)[:trials].tolist()
    kinds = [*INJECTIONS, "both"]
    injected = torch.zeros(num_envs, dtype=torch.bool)
    outcomes = []
    for step in range(2 * trials):
        actions = torch.randn(num_envs, 12, generator=generator)
        world, kind = (worlds[step // 2], kinds[step // 2 % len(kinds)]) if step % 2 else (None, "")
        if world is not None:
            poison(env.sim, world, kind)
            injected[world] = True
        obs, rewards, dones, extras = env.step(actions)
        twin_obs, _, _, _ = twin.step(actions)
        if world is None:
            continue
        values = (obs["policy"], obs["critic"], extras["critic_pre_reset"], rewards)
        flagged = torch.zeros(num_envs, dtype=torch.bool)
        flagged[world] = True
        others = ~injected
        same = [
            torch.equal(getattr(env.sim, name)[others], getattr(twin.sim, name)[others]) for name in STATE
        ]
        outcomes.append(
            NonfiniteOutcome(
                backend=backend,
                injected=kind,
                finite=all(bool(v.isfinite().all()) for v in values),
                restarted=torch.equal(extras["nonfinite"], flagged)
                and bool(dones[world] and extras["time_outs"][world] and rewards[world] == 0.0)
                and int(env.episode_length_buf[world]) == 0,
                others_untouched=torch.equal(obs["policy"][others], twin_obs["policy"][others]) and all(same),
            )
        )
    return outcomes
