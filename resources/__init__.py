"""Packaged data: the A1 description and thermal parameters (``robots/a1/``) and shipped policies
(``policies/<task>/``). This folder is the ``legged_thermal.resources`` package both in the source tree and
once installed, so paths are taken relative to this file."""

from __future__ import annotations

from pathlib import Path

SHIPPED_POLICIES = ("a1_thermal", "a1_baseline")
"""Shipped policy names, the default of ``play.py`` and the evaluations first."""


def resource_path(*parts: str) -> Path:
    """Path of a packaged file, e.g. ``resource_path("robots", "a1", "a1.xml")``."""
    return Path(__file__).resolve().parent.joinpath(*parts)


def shipped_policy(name: str) -> Path:
    """``policies/<name>/policy.pt`` (it may not exist)."""
    return resource_path("policies", name, "policy.pt")


def shipped_policy_names() -> list[str]:
    """The names of the shipped policies there are (folders of ``policies/`` with a ``policy.pt``), sorted."""
    return sorted(path.parent.name for path in resource_path("policies").glob("*/policy.pt"))


def default_policy() -> Path:
    """The first shipped policy of :data:`SHIPPED_POLICIES` that exists (else the first's path)."""
    for name in SHIPPED_POLICIES:
        if shipped_policy(name).is_file():
            return shipped_policy(name)
    return shipped_policy(SHIPPED_POLICIES[0])
