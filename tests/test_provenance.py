"""Run provenance: the commit a result was made from."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from legged_thermal.provenance import git_commit, run_info


def git(repo: Path, *args: str) -> str:
    """What ``git -C repo ARGS`` prints, stripped."""
    return subprocess.run(
        ["git", "-C", str(repo), *args], capture_output=True, text=True, check=True
    ).stdout.strip()


def test_git_commit_prefers_the_commit_given_for_a_copied_tree(monkeypatch) -> None:
    monkeypatch.setenv("LEGGED_THERMAL_GIT_COMMIT", "abc1234")
    assert git_commit() == "abc1234"
    assert run_info("cpu", 3)["git_commit"] == "abc1234"


def test_this_checkout_records_its_head_commit(monkeypatch: pytest.MonkeyPatch) -> None:
    """Inside this tree's git checkout the commit is HEAD's, ``-dirty`` or not, never ``unknown``."""
    from legged_thermal import provenance

    if not (provenance.REPO_ROOT / ".git").exists():
        pytest.skip("a copy of the tree without .git (see the test of such a copy below)")
    monkeypatch.delenv("LEGGED_THERMAL_GIT_COMMIT", raising=False)
    provenance._checkout_commit.cache_clear()
    try:
        commit = git_commit()
    finally:
        provenance._checkout_commit.cache_clear()
    head = git(provenance.REPO_ROOT, "rev-parse", "HEAD")
    assert re.fullmatch(r"[0-9a-f]{40}", head) and re.fullmatch(rf"{head}(-dirty)?", commit), commit


def test_a_checkout_records_head_and_dirty_only_for_changed_tracked_files(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """A new repository of one committed file: HEAD's hash; a new untracked file changes nothing; a change
    to the committed file adds ``-dirty``."""
    from legged_thermal import provenance

    tracked = tmp_path / "tracked.txt"
    tracked.write_text("first\n")
    git(tmp_path, "init", "-q")
    git(tmp_path, "add", tracked.name)
    git(tmp_path, "-c", "user.name=test", "-c", "user.email=test@example.com", "commit", "-q", "-m", "one")
    head = git(tmp_path, "rev-parse", "HEAD")
    monkeypatch.setattr(provenance, "REPO_ROOT", tmp_path)
    monkeypatch.delenv("LEGGED_THERMAL_GIT_COMMIT", raising=False)

    def commit() -> str:
        provenance._checkout_commit.cache_clear()
        return git_commit()

    try:
        assert commit() == head
        (tmp_path / "untracked.txt").write_text("new\n")
        assert commit() == head
        tracked.write_text("changed\n")
        assert commit() == f"{head}-dirty"
    finally:
        provenance._checkout_commit.cache_clear()


def test_git_is_asked_once_per_process(monkeypatch) -> None:
    import subprocess

    from legged_thermal import provenance

    calls = []
    real_run = subprocess.run
    monkeypatch.delenv("LEGGED_THERMAL_GIT_COMMIT", raising=False)
    monkeypatch.setattr(subprocess, "run", lambda *a, **k: calls.append(a) or real_run(*a, **k))
    provenance._checkout_commit.cache_clear()
    first = git_commit()
    asked = len(calls)
    assert 1 <= asked <= 2  # rev-parse, and status unless rev-parse failed
    assert [git_commit(), git_commit()] == [first, first] and len(calls) == asked


def test_an_entry_point_asks_for_the_commit_before_it_runs(monkeypatch) -> None:
    """A commit made while a long run runs is not the run's: ``run_main`` asks git before ``main``."""
    from legged_thermal import provenance
    from legged_thermal.cli import run_main

    monkeypatch.delenv("LEGGED_THERMAL_GIT_COMMIT", raising=False)
    provenance._checkout_commit.cache_clear()
    assert run_main(lambda: provenance._checkout_commit.cache_info().currsize) == 1


PROVENANCE_KEYS = {"git_commit", "device_name", "date", "command", "seed", "versions"}
"""What every result JSON's ``run_info`` records: the commit, the machine, when and how it was made."""


def test_a_copy_without_git_records_the_commit_it_is_given(monkeypatch, tmp_path) -> None:
    """A tree copied without ``.git`` (a cluster's scratch copy) knows no commit unless it is told."""
    from legged_thermal import provenance

    monkeypatch.setattr(provenance, "REPO_ROOT", tmp_path)
    monkeypatch.delenv("LEGGED_THERMAL_GIT_COMMIT", raising=False)
    provenance._checkout_commit.cache_clear()
    try:
        assert git_commit() == "unknown"
        monkeypatch.setenv("LEGGED_THERMAL_GIT_COMMIT", "0123abc")
        assert git_commit() == "0123abc"
    finally:
        provenance._checkout_commit.cache_clear()


def test_result_jsons_carry_their_provenance(capsys, monkeypatch) -> None:
    """The thermal report and the headroom of a stored endurance result, as their ``--json`` lines."""
    import json
    from pathlib import Path

    from legged_thermal.eval import headroom
    from legged_thermal.thermal.__main__ import main as thermal_report

    monkeypatch.setattr("sys.argv", ["thermal", "--json"])
    thermal_report(["--json"])
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    endurance = Path(__file__).resolve().parent.parent / "docs" / "results" / "a1_baseline-endurance.json"
    headroom.main([str(endurance), "--minutes", "10", "--json"])
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for info in (report["run_info"], result["run_info"]):
        assert info.keys() >= PROVENANCE_KEYS
        assert info["device_name"].startswith("cpu") and info["command"] == "thermal --json"
        assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00", info["date"]), info["date"]
