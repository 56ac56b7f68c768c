"""train.py end to end on the CPU: every task trains two iterations, writes its run folder, and resumes."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from legged_thermal.envs.tasks import TASKS
from legged_thermal.learning.checkpoint import load_checkpoint
from legged_thermal.telemetry import read_mcap

ROOT = Path(__file__).resolve().parent.parent


def train_command(*args: str) -> list[str]:
    """train.py on plain MuJoCo with 16 envs and short rollouts, plus ``args``."""
    return [
        sys.executable,
        "train.py",
        "--backend",
        "mujoco",
        "--num-envs",
        "16",
        "--set",
        "train.runner.num_steps_per_env=8",
        *args,
    ]


def train(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(train_command(*args), cwd=ROOT, capture_output=True, text=True, timeout=900)


@pytest.mark.parametrize("task", TASKS.names())
def test_two_iterations_write_the_run_folder(task: str, tmp_path: Path) -> None:
    result = train("--task", task, "--max-iterations", "2", "--run-name", "r", "--log-root", str(tmp_path))
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    run = tmp_path / task / "r"
    for name in (
        "model_1.pt",
        "config.toml",
        "run_info.json",
        "train.mcap",
        "exported/policy.pt",
        "exported/policy.json",
    ):
        assert (run / name).is_file(), name
    info = json.loads((run / "run_info.json").read_text())
    assert info["seed"] == 1 and info["task"] == task and "torch" in info["versions"]
    scalars = read_mcap(run / "train.mcap")["/train/scalars"]
    assert [t for t, _ in scalars] == [0.0, 1.0]
    assert json.loads((run / "exported/policy.json").read_text())["task"] == task


def test_resume_continues_the_latest_checkpoint(tmp_path: Path) -> None:
    first = train(
        "--task", "a1_baseline", "--max-iterations", "2", "--run-name", "r", "--log-root", str(tmp_path)
    )
    assert first.returncode == 0, first.stderr[-3000:]
    second = train(
        "--task",
        "a1_baseline",
        "--max-iterations",
        "3",
        "--run-name",
        "r",
        "--log-root",
        str(tmp_path),
        "--resume",
    )
    assert second.returncode == 0, second.stderr[-3000:]
    run = tmp_path / "a1_baseline" / "r"
    assert "resuming from" in second.stdout and "model_1.pt" in second.stdout
    assert (run / "model_2.pt").is_file()
    assert "it     2/3" in second.stdout  # the resumed command ran iteration 2 only
    assert len(list(run.glob("train*.mcap"))) == 2  # the first command's log is kept

    # The thermal task starts from the shipped baseline's networks (a new run of another task; that
    # checkpoint was written on a GPU, so this also reads CUDA tensors on a CPU-only machine)
    shipped = Path(__file__).resolve().parents[1] / "resources" / "policies" / "a1_baseline" / "checkpoint.pt"
    start = ["--init-from", str(shipped), "--run-name", "t", "--log-root", str(tmp_path)]
    both = train("--task", "a1_thermal", *start, "--resume")
    assert both.returncode == 2 and "cannot be combined" in both.stdout
    thermal = train("--task", "a1_thermal", "--max-iterations", "1", *start)
    assert thermal.returncode == 0, thermal.stderr[-3000:]
    assert "starting from the networks of" in thermal.stdout and "it     0/1" in thermal.stdout
    spec = json.loads((tmp_path / "a1_thermal" / "t" / "exported" / "policy.json").read_text())
    assert spec["task"] == "a1_thermal"
    # The iteration count starts at 0; the curricula go on after the baseline's iterations (0 to its "iter")
    done = load_checkpoint(shipped, map_location="cpu")["iter"] + 1
    assert f"(curricula at iteration {done})" in thermal.stdout and "note:" not in thermal.stdout
    progress = curriculum_logged(tmp_path / "a1_thermal" / "t")
    assert progress == pytest.approx(min(1.0, done * 8 / 4800), abs=0.01) and progress > 0.0


def curriculum_logged(run: Path) -> float:
    """The randomisation curriculum's progress logged for the run's first iteration."""
    return read_mcap(run / "train.mcap")["/train/scalars"][0][1]["randomisation/curriculum"]


def test_init_from_a_rebuilt_checkpoint_starts_the_curricula(tmp_path: Path) -> None:
    """The shipped a1_thermal_adaptive's checkpoint is rebuilt from its export: a run from it says so and
    starts the task's curricula at their start (randomisation ranges nominal, the barrier's ramp ahead)."""
    shipped = ROOT / "resources" / "policies" / "a1_thermal_adaptive" / "checkpoint.pt"
    result = train(
        "--task", "a1_thermal", "--max-iterations", "1", "--init-from", str(shipped), "--run-name", "t",
        "--log-root", str(tmp_path),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    notes = [line for line in result.stdout.splitlines() if line.startswith("note:")]
    assert len(notes) == 1 and "rebuilt from the export" in notes[0], result.stdout[-3000:]
    assert "(curricula at iteration 0)" in result.stdout and "it     0/1" in result.stdout
    assert curriculum_logged(tmp_path / "a1_thermal" / "t") < 8 / 4800 + 1e-6


def test_missing_checkpoint_is_a_clear_error(tmp_path: Path) -> None:
    result = train(
        "--task",
        "a1_thermal",
        "--checkpoint",
        str(tmp_path / "model_9.pt"),
        "--run-name",
        "r",
        "--log-root",
        str(tmp_path),
    )
    assert result.returncode != 0
    assert "model_9.pt" in result.stdout + result.stderr


def test_sigterm_saves_a_checkpoint_and_finishes_the_log(tmp_path: Path) -> None:
    command = train_command(
        "--task",
        "a1_baseline",
        "--max-iterations",
        "1000",
        "--run-name",
        "r",
        "--log-root",
        str(tmp_path),
        "--set",
        "train.runner.save_interval=1000",
    )
    process = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    for line in process.stdout:  # type: ignore[union-attr]
        lines.append(line)
        if line.startswith("it     1/"):
            process.send_signal(signal.SIGTERM)
            break
    output = "".join(lines) + process.communicate(timeout=300)[0]
    assert process.returncode == 130, output[-3000:]
    run = tmp_path / "a1_baseline" / "r"
    latest = max(run.glob("model_*.pt"), key=lambda p: int(p.stem.split("_")[1]))
    # rsl-rl saved iteration 0 (save_interval 1000); the interrupt saved the last completed one
    assert int(latest.stem.split("_")[1]) >= 1
    assert f"interrupted: saved {latest.name}" in output
    scalars = read_mcap(run / "train.mcap")["/train/scalars"]  # finished, not truncated
    assert len(scalars) >= 1
