"""The task registry: a task is a TOML file over the environment's dataclass defaults.

Importing this module is light (no torch, Warp or Newton), so that ``train.py`` can list the tasks and
validate ``--task`` before the heavy imports.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from legged_thermal.registry import Registry

TASK_DIR = Path(__file__).resolve().parent
PRESET_DIR = TASK_DIR / "presets"


def preset_names() -> list[str]:
    """Training presets (``--preset NAME``): TOML files in ``presets/`` layered over any task."""
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml"))


@dataclass(frozen=True)
class TaskSpec:
    """A registered task."""

    name: str
    """Registry name, e.g. ``a1_thermal``."""
    toml: Path
    """The task's TOML file, layered over :class:`legged_thermal.envs.config.TaskConfig` defaults."""
    description: str
    extends: str = ""
    """A task whose TOML file is applied first (this task's file is a diff of it)."""

    def files(self) -> list[Path]:
        """The TOML files to layer over the defaults, base task first."""
        return [*(TASKS.get(self.extends).files() if self.extends else []), self.toml]


TASKS: Registry[TaskSpec] = Registry("task")


def command_ranges(task: str) -> dict[str, list[float]]:
    """The velocity command ranges that ``task``'s files train on (its ``[env.commands]`` over the defaults),
    as :attr:`~legged_thermal.envs.config.CommandConfig.ranges` gives them."""
    from legged_thermal.config import build
    from legged_thermal.envs.config import TaskConfig

    return build(TaskConfig, TASKS.get(task).files(), []).env.commands.ranges


def register_task(name: str, description: str, extends: str = "") -> TaskSpec:
    """Register the task ``name`` whose TOML file ``<name>.toml`` lies beside this module."""
    spec = TaskSpec(name=name, toml=TASK_DIR / f"{name}.toml", description=description, extends=extends)
    return TASKS.add(name, spec)


register_task("a1_thermal", "A1, thermal-aware: CBF motor-temperature reward on (the paper's method)")
register_task(
    "a1_baseline",
    "A1, baseline: a1_thermal with the CBF reward weight 0 (the paper's baseline)",
    "a1_thermal",
)
register_task(
    "a1_thermal_adaptive",
    "A1, thermal-aware without cold conservatism: CBF clip band from 35 C (beyond the paper)",
    "a1_thermal",
)
