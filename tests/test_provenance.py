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
