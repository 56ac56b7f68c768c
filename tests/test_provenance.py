"""Run provenance: the commit a result was made from."""

from __future__ import annotations

import re

from legged_thermal.provenance import git_commit, run_info


def test_git_commit_prefers_the_commit_given_for_a_copied_tree(monkeypatch) -> None:
    monkeypatch.setenv("LEGGED_THERMAL_GIT_COMMIT", "abc1234")
    assert git_commit() == "abc1234"
    assert run_info("cpu", 3)["git_commit"] == "abc1234"
    monkeypatch.delenv("LEGGED_THERMAL_GIT_COMMIT")
    commit = git_commit()
    assert commit == "unknown" or re.fullmatch(r"[0-9a-f]{40}(-dirty)?", commit), commit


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
