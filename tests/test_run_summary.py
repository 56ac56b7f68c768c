"""The training run summary from a run folder written as train.py and rsl-rl's TensorBoard logger write it."""

from __future__ import annotations

import datetime
import json
from pathlib import Path

import pytest

from legged_thermal.eval.curves import TOPIC
from legged_thermal.eval.run_summary import main, summarise
from legged_thermal.telemetry import McapWriter

START = datetime.datetime(2026, 12, 24, 12, 0, 0, tzinfo=datetime.UTC)


def write_part(run_dir: Path, first: int, iterations: int, start_offset_s: float, suffix: str = "") -> None:
    """One command's records: run_info, train.mcap and TensorBoard events, its first iteration logged 100 s
    after its start and then one iteration a second."""
    from torch.utils.tensorboard import SummaryWriter

    start = START + datetime.timedelta(seconds=start_offset_s)
    info = {
        "date": start.isoformat(),
        "command": f"train.py {suffix}",
        "seed": 3,
        "task": "a1_thermal",
        "num_envs": 10,
        "device_name": "card",
        "git_commit": "abc",
        "versions": {"torch": "x"},
    }
    (run_dir / f"run_info{suffix}.json").write_text(json.dumps(info))
    events = SummaryWriter(str(run_dir), filename_suffix=suffix)
    with McapWriter(run_dir / f"train{suffix}.mcap") as log:
        for it in range(first, first + iterations):
            hot = 150.0 if it == 2 else 60.0
            fast = 3.5 if it in (1, 5) else 1.0
            scalars = {
                "Perf/total_fps": 1000.0 * (it + 1),
                "thermal/max_temperature_C": hot,
                "tracking/max_base_speed_mps": fast,
                "tracking/fast_trunks": 2.0 if fast > 3.0 else 0.0,
                "sim/nonfinite_resets": float(it % 2),
                "tracking/lin_vel_xy_error": 0.5 / (it + 1),
            }
            log.log_scalars(TOPIC, float(it), scalars)
            events.add_scalar(
                "Perf/total_fps",
                scalars["Perf/total_fps"],
                it,
                walltime=start.timestamp() + 100.0 + (it - first),
            )
    events.close()


def run_folder(tmp_path: Path) -> Path:
    run_dir = tmp_path / "a1_thermal" / "s3"
    run_dir.mkdir(parents=True)
    (run_dir / "train_config.json").write_text(json.dumps({"runner": {"num_steps_per_env": 24}}))
    write_part(run_dir, 0, 4, 0.0)
    write_part(run_dir, 4, 6, 1000.0, suffix="_resumed")
    return run_dir


def test_summary_of_a_resumed_run(tmp_path: Path) -> None:
    summary = summarise(run_folder(tmp_path), wall_s=1500.0)
    assert summary["iterations"] == 10 and summary["last_iteration"] == 9
    assert summary["env_steps"] == 10 * 24 * 10
    assert summary["wall_s_total"] == 1500.0
    first, resumed = summary["parts"]
    assert (first["iterations_logged"], first["seconds_to_first_iteration"]) == (4, 100.0)
    assert first["seconds_first_to_last_iteration"] == 3.0
    assert (resumed["iterations_logged"], resumed["seconds_first_to_last_iteration"]) == (6, 5.0)
    assert resumed["command"] == "train.py _resumed"
    assert summary["seconds_per_card"] == {"card": (100.0 + 3.0) + (100.0 + 5.0)}
    # 1000..10000 env-steps/s: median 5500, 10th percentile 1900, 90th 9100 (linear interpolation)
    assert summary["env_steps_per_s"] == {"median": 5500, "p10": 1900, "p90": 9100}
    assert summary["max_temperature_C"] == 150.0 and summary["iterations_with_a_motor_over_100C"] == 1
    assert summary["iterations_with_a_trunk_over_3mps"] == 2
    assert summary["trunks_over_3mps_per_step"] == 0.4  # 2 robots in 2 of 10 iterations
    assert summary["put_back_robots_per_step"] == {"mean": 0.5, "max_iteration_mean": 1.0}
    assert summary["final_iteration"] == {
        "tracking/lin_vel_xy_error": 0.05,
        "thermal/max_temperature_C": 60.0,
    }


def test_summary_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run_dir = run_folder(tmp_path)
    main([str(run_dir)])
    printed = json.loads(capsys.readouterr().out)
    assert printed["wall_s_total"] is None and printed["seed"] == 3


def test_a_log_without_the_fast_trunk_count_gives_null(tmp_path: Path) -> None:
    """Runs logged before the count existed: null, not 0."""
    run_dir = tmp_path / "old"
    run_dir.mkdir()
    (run_dir / "train_config.json").write_text(json.dumps({"runner": {"num_steps_per_env": 24}}))
    (run_dir / "run_info.json").write_text(json.dumps({"date": START.isoformat(), "command": "train.py"}))
    with McapWriter(run_dir / "train.mcap") as log:
        log.log_scalars(TOPIC, 0.0, {"tracking/max_base_speed_mps": 1.0})
    summary = summarise(run_dir)
    assert summary["trunks_over_3mps_per_step"] is None
    assert summary["put_back_robots_per_step"]["mean"] is None
