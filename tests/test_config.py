"""Config loading: layers, overrides, strict keys and types, term tables, TOML round trip."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from legged_thermal.config import ConfigError, build, from_dict, parse_override, replace, to_dict, to_toml
from legged_thermal.registry import Registry


@dataclass(frozen=True)
class TermParams:
    weight: float = 0.0


@dataclass(frozen=True)
class SigmaParams(TermParams):
    sigma: float = 0.25


class Plain:
    Params = TermParams


class Tracking:
    Params = SigmaParams


TERMS: Registry[type] = Registry("test term")
TERMS.add("plain_l2", Plain)
TERMS.add("tracking_exp", Tracking)


@dataclass(frozen=True)
class Inner:
    num_envs: int = 16
    spacing: float = 2.0
    ranges: tuple[float, float] = (-1.0, 1.0)
    mode: str = "reset"


@dataclass(frozen=True)
class Outer:
    name: str = "a"
    flag: bool = False
    inner: Inner = field(default_factory=Inner)
    terms: dict = field(default_factory=lambda: {"plain_l2": TermParams(1.0)}, metadata={"registry": TERMS})


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "c.toml"
    path.write_text(text)
    return path


def test_layers_apply_in_order(tmp_path: Path) -> None:
    path = write(tmp_path, "name = 'file'\n[inner]\nnum_envs = 64\n[terms.tracking_exp]\nweight = 0.8\n")
    cfg = build(Outer, [path], ["inner.num_envs=128", "inner.spacing=3"])
    assert cfg.name == "file"
    assert cfg.inner.num_envs == 128
    assert cfg.inner.spacing == 3.0 and isinstance(cfg.inner.spacing, float)
    assert cfg.terms["plain_l2"].weight == 1.0  # the default entry survives the file's table
    assert cfg.terms["tracking_exp"] == SigmaParams(weight=0.8, sigma=0.25)


def test_a_section_of_the_files_builds_alone(tmp_path: Path) -> None:
    """``section``: one table of files written for a larger config, its errors named by their full key."""
    path = write(tmp_path, "name = 'file'\n[inner]\nnum_envs = 64\n")
    assert build(Inner, [path], ["spacing=3"], section="inner") == Inner(num_envs=64, spacing=3.0)
    assert build(Inner, [write(tmp_path, "name = 'file'\n")], section="inner") == Inner()
    with pytest.raises(ConfigError, match=r"unknown config key 'inner\.spacng'.*spacing"):
        build(Inner, [write(tmp_path, "[inner]\nspacng = 1.0\n")], section="inner")


def test_the_thermal_section_of_a_task_is_the_task_s() -> None:
    from legged_thermal.envs.config import TaskConfig, ThermalEnvConfig
    from legged_thermal.envs.tasks import TASKS

    for task in TASKS.names():
        files = TASKS.get(task).files()
        thermal = build(ThermalEnvConfig, files, section="env.thermal")
        assert thermal == build(TaskConfig, files).env.thermal


def test_override_values_parse_as_toml() -> None:
    assert parse_override("a.b=[1, 2.5]") == {"a": {"b": [1, 2.5]}}
    assert parse_override("a='x y'") == {"a": "x y"}
    assert parse_override("a=true") == {"a": True}
    assert parse_override("run=my_run") == {"run": "my_run"}  # not TOML: taken as a bare string
    with pytest.raises(ConfigError, match=r"key\.path=VALUE"):
        parse_override("no_equals_sign")


def test_unknown_key_names_path_and_suggests() -> None:
    with pytest.raises(ConfigError, match=r"inner\.num_env'.*did you mean 'num_envs'"):
        build(Outer, [], ["inner.num_env=3"])


def test_unknown_key_in_file_is_an_error(tmp_path: Path) -> None:
    path = write(tmp_path, "[inner]\nspacng = 1.0\n")
    with pytest.raises(ConfigError, match=r"inner\.spacng.*spacing"):
        build(Outer, [path])


def test_wrong_types_name_the_key() -> None:
    with pytest.raises(ConfigError, match=r"inner\.num_envs: expected an integer, got 'many'"):
        build(Outer, [], ["inner.num_envs='many'"])
    with pytest.raises(ConfigError, match=r"flag: expected bool"):
        build(Outer, [], ["flag=1"])
    with pytest.raises(ConfigError, match=r"inner\.ranges: expected 2 values"):
        build(Outer, [], ["inner.ranges=[1.0, 2.0, 3.0]"])
    with pytest.raises(ConfigError, match=r"inner\.spacing: expected a number"):
        build(Outer, [], ["inner.spacing=true"])


def test_unknown_term_lists_registered() -> None:
    with pytest.raises(ConfigError, match=r"terms: unknown test term 'tracking_xep'.*tracking_exp"):
        build(Outer, [], ["terms.tracking_xep.weight=1.0"])
    with pytest.raises(ConfigError, match=r"terms\.tracking_exp\.sigam.*sigma"):
        build(Outer, [], ["terms.tracking_exp.sigam=1.0"])


def test_round_trip_through_toml(tmp_path: Path) -> None:
    cfg = build(Outer, [], ["inner.ranges=[0.5, 2.0]", "terms.tracking_exp.sigma=0.5", "name='q\"uote'"])
    path = write(tmp_path, to_toml(cfg))
    assert build(Outer, [path]) == cfg
    assert from_dict(Outer, to_dict(cfg)) == cfg


def test_replace_is_checked() -> None:
    cfg = replace(Outer(), ["inner.mode='interval'"])
    assert cfg.inner.mode == "interval" and Outer().inner.mode == "reset"
    with pytest.raises(ConfigError):
        replace(Outer(), ["inner.nope=1"])


def test_missing_file_and_bad_toml(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"nope\.toml"):
        build(Outer, [tmp_path / "nope.toml"])
    with pytest.raises(ConfigError, match="invalid TOML"):
        build(Outer, [write(tmp_path, "name = ")])


@pytest.mark.parametrize("presets", [[], ["paper"], ["robust_finetune"], ["paper", "robust_finetune"]])
def test_presets_resolve_over_every_task(presets: list[str]) -> None:
    from legged_thermal.envs.config import TaskConfig
    from legged_thermal.envs.tasks import PRESET_DIR, TASKS

    for task in TASKS.names():
        cfg = build(TaskConfig, [*TASKS.get(task).files(), *(PRESET_DIR / f"{p}.toml" for p in presets)])
        assert cfg.env.num_envs == 8192 and cfg.train.runner.max_iterations >= 1500


def test_the_task_holds_the_recipe_and_paper_restores_the_paper() -> None:
    """python train.py --task a1_thermal is the one-run recipe; --preset paper undoes each of its
    deviations from the paper; presets layer in the order given."""
    from legged_thermal.envs.config import TaskConfig
    from legged_thermal.train import resolve_config

    recipe = resolve_config(_train_args(), "cuda")
    assert recipe.env.randomisation_ramp_steps == 4800 and recipe.env.commands.lin_vel_x == (-0.5, 1.2)
    assert recipe.rewards["motor_temperature_cbf"].weight == 0.04
    assert recipe.rewards["motor_temperature_cbf"].weight_ramp_steps == (6000, 9600)
    assert (
        recipe.rewards["track_lin_vel_xy_exp"].weight == 2.0 and recipe.rewards["feet_air_time"].weight == 1.0
    )
    assert recipe.train.ppo.symmetry.use_mirror_loss and recipe.train.ppo.entropy_coef == 0.005
    assert recipe.randomisation["joint_friction"].mode == "interval"
    assert recipe.train.runner.max_iterations == 1500 and recipe.sim.terrain == "heightfield"
    baseline = resolve_config(_train_args("--task", "a1_baseline"), "cuda")
    assert baseline.rewards["motor_temperature_cbf"].weight == 0.0

    paper = resolve_config(_train_args("--preset", "paper"), "cuda")
    defaults = TaskConfig()
    assert paper.env.commands == defaults.env.commands and paper.env.randomisation_ramp_steps == 0
    assert paper.rewards["motor_temperature_cbf"].weight == 2.0  # table 2
    assert (
        paper.rewards["track_lin_vel_xy_exp"].weight == 1.0 and paper.rewards["feet_air_time"].weight == 0.0
    )
    assert paper.train.ppo.entropy_coef == 0.01 and not paper.train.ppo.symmetry.use_mirror_loss
    for name in ("payload_mass", "com_displacement", "ground_friction", "joint_friction"):
        assert paper.randomisation[name].mode == defaults.randomisation[name].mode, name
    assert paper.train.runner.max_iterations == 6000

    args = _train_args("--preset", "paper", "--preset", "robust_finetune")
    assert args.preset == ["paper", "robust_finetune"]
    layered = resolve_config(args, "cuda")
    assert layered.rewards["motor_temperature_cbf"].weight == 0.02  # the later preset wins
    assert layered.env.num_envs == 8192 and layered.train.ppo.entropy_coef == 0.003


def test_the_training_config_imports_neither_torch_nor_rsl_rl() -> None:
    """Reading a config stays light. The task schema does not reach rsl-rl through the training config;
    it still imports torch, through the reward and randomisation registries."""
    import subprocess
    import sys

    def heavy(module: str) -> str:
        code = f"import sys, {module}; print([m for m in ('torch', 'rsl_rl') if m in sys.modules])"
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout

    assert heavy("legged_thermal.learning.config") == "[]\n"
    assert heavy("legged_thermal.learning.rsl_cfg") == "[]\n"
    assert "rsl_rl" not in heavy("legged_thermal.envs.config")


@pytest.mark.parametrize(
    "key",
    [
        "train.runner.seed=2",
        "train.hio.frame_dim=57",
        "train.hio.history_length=6",
        "train.hio.velocity_obs_scale=2.0",
    ],
)
def test_the_env_facts_are_not_training_settings(key: str) -> None:
    """The seed is the task's top-level ``seed``; the encoder's sizes are ``env.observations``."""
    from legged_thermal.envs.config import TaskConfig

    with pytest.raises(ConfigError, match=f"unknown config key '{key.partition('=')[0]}'"):
        build(TaskConfig, [], [key])


def _train_args(*argv: str) -> argparse.Namespace:
    import importlib.util

    spec = importlib.util.spec_from_file_location("train_script", Path(__file__).parents[1] / "train.py")
    assert spec is not None and spec.loader is not None
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    return script.parse_args(["--task", "a1_thermal", *argv])


def test_a_cpu_run_is_short_and_says_so_up_front() -> None:
    """On the CPU a run that names no length gets CPU_MAX_MINUTES (or the task's shorter budget) and a
    notice of what it is; one that names its length keeps it; the GPU keeps the task's."""
    from legged_thermal.train import CPU_MAX_MINUTES, CPU_NUM_ENVS, cpu_notice, resolve_config

    cpu = resolve_config(_train_args(), "cpu")
    assert cpu.train.runner.max_minutes == CPU_MAX_MINUTES and cpu.env.num_envs == CPU_NUM_ENVS
    notice = cpu_notice(_train_args(), cpu, "mujoco")
    assert f"stops after {CPU_MAX_MINUTES:g} minutes" in notice and "on mujoco" in notice
    assert "python train.py --task a1_thermal on a CUDA machine" in notice
    assert resolve_config(_train_args(), "cuda").train.runner.max_minutes == 0.0  # no cap on a GPU
    shorter = resolve_config(_train_args("--set", "train.runner.max_minutes=2"), "cpu")
    assert shorter.train.runner.max_minutes == 2.0
    longer = _train_args("--set", "train.runner.max_minutes = 30")
    assert resolve_config(longer, "cpu").train.runner.max_minutes == 30.0
    counted = _train_args("--max-iterations", "40")
    cfg = resolve_config(counted, "cpu")
    assert cfg.train.runner.max_minutes == 0.0 and cfg.train.runner.max_iterations == 40
    # 40 iterations of 64 envs x 24 steps at CPU_ENV_STEPS_PER_S (1100): 55.9 s
    assert "40 iterations, about 0.9 minutes on 2 cores" in cpu_notice(counted, cfg, "mujoco")
