"""The copies of rsl-rl code (legged_thermal.learning.rsl_mirror) are pinned to the installed rsl-rl's source:
a release that changes a mirrored method, or one the package relies on, fails here by name."""

from __future__ import annotations

import pytest
from rsl_rl.algorithms import PPO

from legged_thermal.learning.rsl_mirror import MIRRORED, source_hash


@pytest.mark.parametrize("name", sorted(MIRRORED))
def test_the_mirrored_rsl_rl_source_is_unchanged(name: str) -> None:
    found = source_hash(name)
    assert found == MIRRORED[name], (
        f"rsl-rl's {name} changed (source hash {found}, pinned {MIRRORED[name]}): compare it with its "
        "copy in legged_thermal/learning/rsl_mirror.py (or with what the package relies on, see MIRRORED), "
        "update that, then the hash."
    )


def test_a_changed_method_has_another_hash(monkeypatch: pytest.MonkeyPatch) -> None:
    name = "rsl_rl.algorithms.ppo:PPO.update"
    pinned = source_hash(name)

    def update(self: PPO) -> dict[str, float]:
        return {}

    monkeypatch.setattr(PPO, "update", update)
    assert source_hash(name) != pinned
