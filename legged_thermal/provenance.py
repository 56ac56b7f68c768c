"""What a run records about itself: seed, package versions, git commit, machine and command line."""

from __future__ import annotations

import datetime
import functools
import importlib.metadata
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

PACKAGES = ("torch", "warp-lang", "newton", "mujoco", "mujoco-warp", "rsl-rl-lib", "mcap", "numpy")
REPO_ROOT = Path(__file__).resolve().parent.parent


def git_commit() -> str:
    """``$LEGGED_THERMAL_GIT_COMMIT`` when set, else the checkout's commit with ``-dirty`` when there are
    uncommitted changes, else ``unknown`` (a copy of the tree without ``.git``).

    Set the variable where the tree was copied without its ``.git`` (a cluster's scratch copy, a container
    image), or with a ``.git`` that is not this tree's (a stale one reports a wrong, "-dirty" commit).
    """
    if os.environ.get("LEGGED_THERMAL_GIT_COMMIT"):
        return os.environ["LEGGED_THERMAL_GIT_COMMIT"]
    return _checkout_commit()


@functools.cache
def _checkout_commit() -> str:
    """The checkout's commit (``-dirty`` with uncommitted changes) or ``unknown``; asked of git once per
    process (a benchmark records its provenance for every mode it runs)."""
    try:
        commit = subprocess.run(
            ["git", "-C", str(REPO_ROOT), "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(REPO_ROOT), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return commit + ("-dirty" if dirty else "")


def package_versions() -> dict[str, str]:
    """Installed versions of the packages a result depends on."""
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def device_name(device: str) -> str:
    """A readable name of the compute device, e.g. ``NVIDIA H100 80GB HBM3`` or the CPU."""
    if device.startswith("cuda"):
        import torch

        return torch.cuda.get_device_name(torch.device(device))
    return f"cpu ({platform.processor() or platform.machine()})"


def run_info(device: str, seed: int | None = None, **extra: Any) -> dict[str, Any]:
    """The provenance record saved next to every run and result."""
    return {
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "seed": seed,
        "device": device,
        "device_name": device_name(device),
        "host": platform.node(),
        "git_commit": git_commit(),
        "versions": package_versions(),
        **extra,
    }
