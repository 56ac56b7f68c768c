"""Training curves from train.mcap files written as train.py writes them."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from legged_thermal.errors import InputError
from legged_thermal.eval.curves import TOPIC, load_run, main, plot_curves, wall_minutes
from legged_thermal.telemetry import McapWriter
from legged_thermal.telemetry.mcap_log import TopicNotFoundError, load_arrays


def write_run(path: Path, iterations: int, *, thermal: bool, start: int = 0) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with McapWriter(path) as writer:
        for it in range(start, start + iterations):
            scalars = {
                "Train/mean_reward": float(it),
                "tracking/lin_vel_xy_error": 1.0 / (1 + it),
                "Loss/learning_rate": 1e-3,
                "Perf/collection_time": 0.5,
                "Perf/learning_time": 1.0,
            }
            if thermal:
                scalars["reward/motor_temperature_cbf"] = -0.01 * it
            writer.log_scalars(TOPIC, float(it), scalars)
    return path


def test_curves_of_two_runs(tmp_path: Path) -> None:
    baseline = write_run(tmp_path / "baseline" / "train.mcap", 40, thermal=False)
    thermal = write_run(tmp_path / "thermal" / "train.mcap", 20, thermal=True)
    assert wall_minutes(load_arrays(baseline, TOPIC)) == pytest.approx(40 * 1.5 / 60.0)
    out = main([str(baseline), str(thermal), "--out", str(tmp_path / "figs" / "curves.png")])
    image = matplotlib.image.imread(out)
    assert image.shape[0] > 300 and image.shape[1] > 1000


def test_a_file_that_is_not_a_train_log_and_mismatched_labels_are_errors(tmp_path: Path) -> None:
    other = tmp_path / "robot.mcap"
    with McapWriter(other) as writer:
        writer.log_scalars("/env0/joint_states", 0.0, {"q": 1.0})
    with pytest.raises(TopicNotFoundError, match="/train/scalars"):
        plot_curves([other], tmp_path / "x.png")
    run = write_run(tmp_path / "run" / "train.mcap", 3, thermal=False)
    with pytest.raises(ValueError, match="one label per file"):
        plot_curves([run], tmp_path / "x.png", ["a", "b"])


def test_a_run_folder_joins_the_segments_of_resumed_commands_by_iteration(tmp_path: Path) -> None:
    run = tmp_path / "m0.2"
    # train.py --resume names the segments of later commands train_<date>.mcap.
    write_run(run / "train.mcap", 5, thermal=False)
    write_run(run / "train_2026-12-14_02-27-45.mcap", 3, thermal=True, start=5)
    scalars = load_run(run)
    np.testing.assert_array_equal(scalars["t"], np.arange(8.0))
    np.testing.assert_array_equal(scalars["Train/mean_reward"], np.arange(8.0))
    cbf = scalars["reward/motor_temperature_cbf"]
    assert np.isnan(cbf[:5]).all() and np.allclose(cbf[5:], [-0.05, -0.06, -0.07])
    assert wall_minutes(scalars) == pytest.approx(8 * 1.5 / 60.0)
    out = main([str(run), "--out", str(tmp_path / "curves.png")])
    assert out.is_file()
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="without train"):
        load_run(tmp_path / "empty")


def test_a_killed_command_s_truncated_segment_gives_what_it_logged(tmp_path: Path) -> None:
    """A command killed hard leaves its train.mcap without an end: in a run folder its iterations before
    the damage are plotted with a warning; the same file given alone is an error."""
    from legged_thermal.telemetry.mcap_log import McapReadError

    run = tmp_path / "killed"
    killed = write_run(run / "train.mcap", 50, thermal=False)
    write_run(run / "train_2026-12-16_21-00-00.mcap", 3, thermal=False, start=50)
    data = killed.read_bytes()
    killed.write_bytes(data[: len(data) // 2])
    with pytest.warns(UserWarning, match=r"train\.mcap is truncated"):
        scalars = load_run(run)
    logged = scalars["t"][scalars["t"] < 50]
    assert len(logged) > 0
    np.testing.assert_allclose(logged, np.arange(len(logged)), atol=1e-9)  # the iterations before the cut
    np.testing.assert_allclose(scalars["t"][-3:], [50.0, 51.0, 52.0])
    with pytest.raises(McapReadError, match="truncated"):
        load_run(killed)


def test_a_resume_from_an_older_checkpoint_replaces_the_iterations_logged_after_it(tmp_path: Path) -> None:
    """A command stopped at iteration 24 whose last checkpoint was 19 resumes at 20: the run keeps the
    second command's iterations 20-24, once each; a segment of a command killed before its first
    iteration is left out with a warning."""
    run = tmp_path / "resumed"
    write_run(run / "train.mcap", 25, thermal=False)
    resumed = write_run(run / "train_2026-12-25_13-14-02.mcap", 10, thermal=True, start=20)
    never = run / "train_2026-12-25_13-30-00.mcap"
    never.write_bytes(resumed.read_bytes()[:40])  # its header, and no iteration
    with pytest.warns(UserWarning, match="holds no iteration"):
        scalars = load_run(run)
    np.testing.assert_allclose(scalars["t"], np.arange(30.0), atol=1e-9)
    cbf = scalars["reward/motor_temperature_cbf"]
    assert np.isnan(cbf[:20]).all() and np.allclose(cbf[20:], -0.01 * np.arange(20, 30))
    assert wall_minutes(scalars) == pytest.approx(30 * 1.5 / 60.0)
    (run / "train.mcap").unlink()
    resumed.unlink()
    with pytest.warns(UserWarning), pytest.raises(InputError, match="no iteration is logged"):
        load_run(run)
