"""Entry points: fast --help without Warp or Newton, clear errors for a bad task."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("script", ["train.py", "play.py"])
def test_help_does_not_import_the_simulator(script: str) -> None:
    code = (
        "import runpy, sys\n"
        f"sys.argv = ['{script}', '--help']\n"
        "try:\n"
        f"    runpy.run_path('{script}', run_name='__main__')\n"
        "except SystemExit:\n"
        "    pass\n"
        "heavy = [m for m in ('warp', 'newton', 'mujoco_warp', 'torch', 'rsl_rl') if m in sys.modules]\n"
        "print('HEAVY', heavy)\n"
    )
    result = run("-c", code)
    assert "usage:" in result.stdout
    assert "HEAVY []" in result.stdout, result.stdout


def test_unknown_task_names_the_registered_tasks() -> None:
    result = run("train.py", "--task", "no_such_task")
    assert result.returncode != 0
    assert "unknown task 'no_such_task'" in result.stderr
    assert "a1_thermal" in result.stderr and "a1_baseline" in result.stderr


def test_packages_import() -> None:
    import legged_thermal.envs.tasks
    import legged_thermal.rewards
    import legged_thermal.thermal

    assert Path(legged_thermal.rewards.__file__).parent.name == "rewards"
    assert legged_thermal.envs.tasks.TASKS.get("a1_baseline").files()[0].name == "a1_thermal.toml"
