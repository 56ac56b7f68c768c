"""The scorecard: each criterion met, failed or not run, from hand-made result files at its bounds."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from legged_thermal.cli import run_main
from legged_thermal.errors import InputError
from legged_thermal.eval.scorecard import main, scorecard


def walk(tripped: int = 0, falls: int = 0, error: float = 0.05, yaw: float = 0.01) -> dict:
    return {
        "tripped": tripped,
        "minutes_to_protection": 20.0 if tripped else None,
        "falls": falls,
        "vx_error_mean": error,
        "yaw_rate_mean": yaw,
        "max_temperature_C": {"FR_calf": 55.0, "FL_calf": 57.5},
        "base_height_mean_m": 0.31,
        "pitch_mean_rad": -0.02,
    }


def command(
    name: str, velocity: list[float], error: float, falls: int = 0, in_paper_range: bool = True
) -> dict:
    row = {"command": name, "velocity": velocity, "falls": falls, "in_paper_range": in_paper_range}
    return row | {"vx_error_mean": error, "vy_error_mean": error, "yaw_rate_error_mean": error}


def write(folder: Path, name: str, result: dict) -> None:
    (folder / f"s1-{name}.json").write_text(json.dumps(result))


def judged(folder: Path) -> dict[str, bool | None]:
    return {row["criterion"]: row["met"] for row in scorecard(folder, "s1")}


def test_each_criterion_at_its_bounds(tmp_path: Path) -> None:
    write(tmp_path, "endurance", walk(error=0.10, yaw=-0.05))  # both on the bound: met
    write(tmp_path, "endurance-rough", walk(yaw=0.051))  # curving
    write(tmp_path, "sim2sim", walk(tripped=1))
    good = {"condition": "nominal", "falls": 0, "vx_error_mean": 0.15}
    write(tmp_path, "robustness-0", {"rows": [good]})
    write(tmp_path, "robustness-1", {"rows": [good | {"condition": "push_60N", "vx_error_mean": 0.151}]})
    mismatch = {"condition": "joule_scale=1.5", "tripped": 16, "falls": 0, "vx_mean": 0.9}
    write(tmp_path, "mismatch-0", {"rows": [mismatch]})
    write(tmp_path, "governor-0", {"rows": [mismatch | {"tripped": 0, "vx_mean": 0.4}]})
    write(tmp_path, "vx0-endurance", walk(falls=1))
    rows = [
        command("backward_0.5", [-0.5, 0.0, 0.0], 0.16),  # within a third (0.167)
        command("left_0.3", [0.0, 0.3, 0.0], 0.09),
        command("turn_left_0.6", [0.0, 0.0, 0.6], 0.2),
        command("fast_backward", [-1.5, 0.0, 0.0], 1.0, falls=3, in_paper_range=False),  # not a criterion
    ]
    write(tmp_path, "commands", {"rows": rows})
    assert judged(tmp_path) == {
        "30 min, flat": True,
        "30 min, rough ground": False,
        "robustness table": False,
        "30 min, Menagerie's A1": False,
        "thermal mismatch: no fall": True,
        "thermal mismatch with the governor: no trip": True,
        "standing 30 min": False,
        "command table": True,
    }
    measured = {row["criterion"]: row["measured"] for row in scorecard(tmp_path, "s1")}
    assert "over 0.15 in push_60N" in measured["robustness table"]
    assert measured["standing 30 min"].endswith("trunk 0.31 m, pitch -0.02 rad")

    rows[1] = command("left_0.3", [0.0, 0.3, 0.0], 0.11)  # a third of 0.3 is 0.1
    write(tmp_path, "commands", {"rows": rows})
    assert judged(tmp_path)["command table"] is False
    rows[1] = command("left_0.3", [0.0, 0.3, 0.0], 0.09)
    rows.append(command("forward_1.2", [1.2, 0.0, 0.0], 0.05, falls=1))
    write(tmp_path, "commands", {"rows": rows})
    assert judged(tmp_path)["command table"] is False  # a fall in the paper's ranges


def test_missing_files_are_not_run_and_a_table_may_be_one_file(tmp_path: Path) -> None:
    write(tmp_path, "robustness", {"rows": [{"condition": "nominal", "falls": 2, "vx_error_mean": 0.1}]})
    verdict = judged(tmp_path)
    assert verdict.pop("robustness table") is False
    assert set(verdict.values()) == {None}


def test_bad_input_is_one_line_and_exit_status_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(InputError, match="no result files 's1-"):
        scorecard(tmp_path, "s1")
    with pytest.raises(InputError, match="no folder"):
        scorecard(tmp_path / "absent", "s1")
    (tmp_path / "s1-endurance.json").write_text("{truncated")
    assert run_main(lambda: main([str(tmp_path), "s1"])) == 2
    error = capsys.readouterr().err.strip()
    assert error.count("\n") == 0 and "s1-endurance.json: expected an evaluation's JSON" in error
    write(tmp_path, "endurance", {"tripped": 0})  # another tool's JSON
    with pytest.raises(
        InputError, match=r"s1-endurance\*\.json in .*: expected the result of .* KeyError: 'yaw_rate_mean'"
    ):
        scorecard(tmp_path, "s1")
    write(tmp_path, "endurance", walk())
    write(tmp_path, "commands", {"rows": [command("stand", [0.0, 0.0, 0.0], 0.0)]})
    with pytest.raises(InputError, match=re.escape("no rows ['backward_0.5', 'left_0.3', 'turn_left_0.6']")):
        scorecard(tmp_path, "s1")


def test_the_command_line_prints_a_line_per_criterion_or_json(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    write(tmp_path, "endurance", walk(tripped=16))
    main([str(tmp_path), "s1"])
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 8 and lines[0].startswith("NOT MET  30 min, flat: 16 trip (median 20.0 min)")
    assert lines[1].startswith("not run  30 min, rough ground")
    main([str(tmp_path), "s1", "--json"])
    printed = json.loads(capsys.readouterr().out)
    assert printed["label"] == "s1" and printed["rows"][0]["met"] is False


def test_several_labels_print_one_markdown_table_a_column_each(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """Seeds side by side: a row per criterion with its target, a cell per seed; a label without files
    is an error, a repeated one a usage error (exit status 2)."""
    write(tmp_path, "endurance", walk(tripped=16))
    (tmp_path / "s2-endurance.json").write_text(json.dumps(walk()))
    main([str(tmp_path), "s1", "s2", "--markdown"])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "| evaluation | target | s1 | s2 |" and lines[1] == "|---|---|---|---|"
    assert len(lines) == 2 + 8
    flat = [cell.strip() for cell in lines[2].strip("|").split("|")]
    assert flat[:2] == ["30 min, flat", "no trip or fall, error <= 0.1 m/s, yaw rate <= 0.05 rad/s"]
    assert flat[2].startswith("NOT MET: 16 trip (median 20.0 min)") and flat[3].startswith("met: 0 trip")
    assert lines[3].endswith("| not run | not run |")
    main([str(tmp_path), "s1", "s2"])
    plain = capsys.readouterr().out.splitlines()
    assert plain[0] == "== s1" and plain[9] == "== s2" and plain[10].startswith("met      30 min, flat")
    with pytest.raises(InputError, match="no result files 's3-"):
        main([str(tmp_path), "s1", "s3", "--markdown"])
    with pytest.raises(SystemExit) as usage:
        main([str(tmp_path), "s1", "s1"])
    assert usage.value.code == 2 and "labels repeat: ['s1', 's1']" in capsys.readouterr().err
