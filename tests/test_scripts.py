"""The shell scripts of ``scripts/``: bad arguments, packing and unpacking runs, and train_seeds.sh resuming a
run from its tarball (CPU, plain MuJoCo, tiny runs)."""

from __future__ import annotations

import json
import os
import subprocess
import tarfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def script(name: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        ["bash", f"scripts/{name}", *args], cwd=ROOT, capture_output=True, text=True, timeout=900
    )


def script_with_stand_in(
    tmp_path: Path, tool: str, body: str, name: str, *args: str
) -> subprocess.CompletedProcess:
    """``scripts/NAME ARGS`` with a stand-in ``tool`` (a bash script of ``body``) first on the PATH."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / tool).write_text(f"#!/usr/bin/env bash\n{body}")
    (bin_dir / tool).chmod(0o755)
    return subprocess.run(
        ["bash", f"scripts/{name}", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}"},
    )


@pytest.mark.parametrize(
    ("name", "args", "message"),
    [
        ("train_seeds.sh", ["a1_thermal"], "expected a task and at least one run"),
        ("train_seeds.sh", ["a1_thermall", "s1"], "unknown task 'a1_thermall': expected one of a1_baseline"),
        ("train_seeds.sh", ["a1_thermal", "s1:x"], "seed 'x' of 's1:x': expected a non-negative integer"),
        ("train_seeds.sh", ["a1_thermal", "s1", "s1:2"], "run names repeat: s1 s1"),
        ("train_seeds.sh", ["--minutes", "five", "a1_thermal", "s1"], "--minutes must be a number"),
        ("train_seeds.sh", ["--unpack-from", "/nonexistent", "a1_thermal", "s1"], "no such folder"),
        ("bench.sh", ["0"], "NUM_ENVS must be a positive integer, got '0'"),
        ("evaluate_parallel.sh", ["--jobs", "0", "a=a1_thermal"], "--jobs must be a positive integer"),
        ("evaluate_parallel.sh", ["a=a1_thermal", "--", "walk"], "unknown evaluation 'walk'"),
        ("evaluate_parallel.sh", ["a=no_such_policy"], "no policy 'no_such_policy' for 'a'"),
        ("evaluate_parallel.sh", ["a/b=a1_thermal"], "label 'a/b': expected letters, digits"),
        ("pack_runs.sh", ["a1_thermal", "nothing_here"], "no run 'logs/a1_thermal/nothing_here'"),
        ("unpack_runs.sh", ["/nonexistent"], "no folder '/nonexistent'"),
    ],
)
def test_a_bad_argument_is_one_line_and_exit_status_2(name: str, args: list[str], message: str) -> None:
    result = script(name, *args)
    assert result.returncode == 2, result.stdout + result.stderr
    first, usage = result.stderr.splitlines()
    assert first.startswith(f"{name}: ") and message in first, first
    assert usage.startswith(f"usage: bash scripts/{name}")


def fake_run(runs: Path, task: str, name: str, iterations: tuple[int, ...]) -> Path:
    run = runs / task / name
    (run / "exported").mkdir(parents=True)
    for it in iterations:
        (run / f"model_{it}.pt").write_bytes(b"checkpoint %d" % it)
    (run / "exported" / "policy.pt").write_bytes(b"policy")
    (runs / task / f"{name}.log").write_text("console\n")
    return run


def test_a_packed_run_keeps_its_last_checkpoint_and_unpacks(tmp_path: Path) -> None:
    fake_run(tmp_path / "runs", "a1_thermal", "s1", (0, 50, 100))
    packed = script(
        "pack_runs.sh", "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "out"), "a1_thermal", "s1"
    )
    assert packed.returncode == 0, packed.stderr
    with tarfile.open(tmp_path / "out" / "a1_thermal-s1.tar.gz") as tar:
        names = sorted(tar.getnames())
    assert [n for n in names if "model_" in n] == ["s1/model_100.pt"]  # sorted by number, not as text
    assert "s1.log" in names and "s1/exported/policy.pt" in names
    unpacked = script("unpack_runs.sh", "--runs", str(tmp_path / "back"), str(tmp_path / "out"))
    assert unpacked.returncode == 0 and "unpacked:" in unpacked.stdout, unpacked.stderr
    run = tmp_path / "back" / "a1_thermal" / "s1"
    assert (run / "model_100.pt").read_bytes() == b"checkpoint 100" and not (run / "model_50.pt").exists()


@pytest.mark.parametrize(("status", "packs"), [(1, True), (2, False)])
def test_packing_a_run_that_writes_meanwhile_succeeds(tmp_path: Path, status: int, packs: bool) -> None:
    """GNU tar's status 1 ("file changed as we read it", a running job appending to its log) still packs;
    any other failure of tar fails the pack. A stand-in tar on the PATH runs the real one, then reports."""
    fake_run(tmp_path / "runs", "a1_thermal", "s1", (0, 50))
    real = subprocess.run(["bash", "-c", "command -v tar"], capture_output=True, text=True).stdout.strip()
    body = (
        f'"{real}" "$@" || exit\n'
        f'[ "$1" = -cf ] && {{ echo "tar: file changed as we read it" >&2; exit {status}; }}; exit 0\n'
    )
    runs, out = str(tmp_path / "runs"), str(tmp_path / "out")
    packed = script_with_stand_in(
        tmp_path, "tar", body, "pack_runs.sh", "--runs", runs, "--out", out, "a1_thermal", "s1"
    )
    assert (packed.returncode == 0) is packs, packed.stderr
    tarball = tmp_path / "out" / "a1_thermal-s1.tar.gz"
    assert tarball.exists() is packs
    if packs:
        with tarfile.open(tarball) as tar:
            assert "s1/model_50.pt" in tar.getnames()


def test_train_seeds_resumes_a_run_from_its_tarball(tmp_path: Path) -> None:
    """A run packed by one call continues in the next from its tarball alone (a fresh machine)."""
    tiny = ["--backend", "mujoco", "--num-envs", "8", "--set", "train.runner.num_steps_per_env=4"]
    out, runs = tmp_path / "out", tmp_path / "runs"
    first = script(
        "train_seeds.sh",
        "--out",
        str(out),
        "--runs",
        str(runs),
        "a1_baseline",
        "r:3",
        "--",
        *tiny,
        "--max-iterations",
        "1",
    )
    assert first.returncode == 0, first.stdout[-3000:] + first.stderr[-3000:]
    assert "packed:" in first.stdout and (out / "a1_baseline-r.tar.gz").is_file()
    fresh = tmp_path / "fresh"
    second = script(
        "train_seeds.sh",
        "--out",
        str(out),
        "--runs",
        str(fresh),
        "a1_baseline",
        "r:3",
        "--",
        *tiny,
        "--max-iterations",
        "2",
    )
    assert second.returncode == 0, second.stdout[-3000:] + second.stderr[-3000:]
    assert "unpacked:" in second.stdout and "--resume" in second.stdout
    log = (fresh / "a1_baseline" / "r.log").read_text()
    assert "resuming from" in log and "model_0.pt" in log and "it     1/2" in log
    with tarfile.open(out / "a1_baseline-r.tar.gz") as tar:
        assert [n for n in tar.getnames() if "model_" in n] == ["r/model_1.pt"]


def test_evaluate_parallel_all_writes_every_file_the_scorecard_reads(tmp_path: Path) -> None:
    """``-- all`` runs every evaluation, each job's last line into its file; a stand-in python on the PATH
    prints its arguments as that line."""
    out = tmp_path / "out"
    body = 'echo "console"\necho "{\\"argv\\": \\"$*\\"}"\n'
    args = ("--out", str(out), "--jobs", "4", "a=a1_thermal", "--", "all")
    result = script_with_stand_in(tmp_path, "python", body, "evaluate_parallel.sh", *args)
    assert result.returncode == 0, result.stderr
    tables = {"robustness": 3, "mismatch": 5, "governor": 5}
    expected = {"a-endurance", "a-endurance-rough", "a-sim2sim", "a-vx0-endurance", "a-commands"} | {
        f"a-{name}-{k}" for name, n in tables.items() for k in range(n)
    }
    assert {path.stem for path in out.glob("*.json")} == expected
    argv = {name: json.loads((out / f"{name}.json").read_text())["argv"] for name in expected}
    assert argv["a-governor-3"].endswith(
        "thermal_mismatch --policy a1_thermal --device cpu --condition joule_scale=1.5 --governor --json"
    )
    assert "--governor" not in argv["a-mismatch-3"]
    assert (
        argv["a-vx0-endurance"]
        == "-m legged_thermal.eval.endurance --policy a1_thermal --device cpu --vx 0 --json --quiet"
    )
    assert argv["a-commands"].startswith("-m legged_thermal.eval.commands --policy a1_thermal")
