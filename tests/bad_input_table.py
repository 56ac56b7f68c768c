"""Every bad input tried at every entry point and the answer it gets, plus the fault-injection trials:
writes docs/BAD_INPUT.md, so that the table stays what the code answers.

    python tests/bad_input_table.py            # run the cases and the trials, write docs/BAD_INPUT.md
    python tests/bad_input_table.py --check    # exit 1 if the table in docs/ differs from the answers

Each case runs an entry point in this process as its command line would (``runpy``, with ``sys.argv``),
and records its exit status and the line it printed; bad input must get exit status 2, one line naming
the value and what was expected, and no traceback (``tests/test_bad_input.py`` checks every case). The
files a case needs (truncated and corrupt checkpoints, a policy of another observation layout, damaged
MCAP and JSON files) are made in a scratch folder, written ``$TMP`` in the table.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import io
import json
import os
import runpy
import shlex
import shutil
import signal
import sys
import tempfile
import traceback
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import fault_trials

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "BAD_INPUT.md"
SHIPPED = ROOT / "resources" / "policies"


@dataclass(frozen=True)
class Case:
    """One bad input: an entry point, its arguments (``{tmp}``: the scratch folder) and what is wrong."""

    entry: str
    """``train.py``, ``play.py`` or a module run with ``python -m``."""
    args: tuple[str, ...]
    what: str
    """The bad input, in words."""
    names: str
    """Text the answer must contain: the value given."""
    code: int = 2
    """The exit status it must get (0: the input is skipped with a warning)."""


def _cases(entry: str, *rows: tuple[str, str, str]) -> list[Case]:
    """The cases of one entry point from ``(arguments as a shell would split them, what, names)``."""
    return [Case(entry, tuple(shlex.split(args)), what, names) for args, what, names in rows]


TRAIN = "--task a1_baseline"
CPU_TRAIN = f"{TRAIN} --backend mujoco --num-envs 2 --log-root {{tmp}}/logs"
"""train.py on the fast CPU path, for the cases that get as far as building an env."""
DRY = f"{TRAIN} --dry-run --set"
CPU = "--device cpu"
PLOTS, CURVES = "--out {tmp}/p", "--out {tmp}/c.png"
BASELINE_RESULT = "docs/results/a1_baseline-endurance.json"
THERMAL_POLICY = "resources/policies/a1_thermal/policy.pt"

CASES = [
    *_cases(
        "train.py",
        ("--task no_such_task", "unknown task", "no_such_task"),
        (f"{TRAIN} --num-envs 0", "zero envs", "'0'"),
        (f"{TRAIN} --num-envs -5", "negative env count", "'-5'"),
        (f"{TRAIN} --max-iterations 0", "zero iterations", "'0'"),
        (f"{TRAIN} --device gpu", "unknown device", "'gpu'"),
        (f"{TRAIN} --preset fastest", "unknown preset", "'fastest'"),
        (f"{TRAIN} --config {{tmp}}/missing.toml", "missing config file", "missing.toml"),
        (f"{TRAIN} --config {{tmp}}/bad.toml", "config file not TOML", "bad.toml"),
        (f"{DRY} env.num_envs=-5", "negative env count (config)", "-5"),
        (f"{DRY} env.nmu_envs=8", "misspelled config key", "nmu_envs"),
        (f"{DRY} env.episode_length_s=0", "zero episode length", "0"),
        (f"{DRY} sim.sim_dt=nan", "NaN physics step", "nan"),
        (f"{DRY} train.runner.max_iterations=-1", "negative iterations (config)", "-1"),
        (f"{DRY} train.runner.max_minutes=-1", "negative time budget", "-1"),
        (f"{DRY} train.runner.num_steps_per_env=0", "zero rollout length", "0"),
        (f"{DRY} 'env.commands.lin_vel_x=[1.0, -1.0]'", "command range with min > max", "(1.0, -1.0)"),
        (
            f"{DRY} 'randomisation.payload_mass.range=[4.0, 0.0]'",
            "randomisation range, min > max",
            "(4.0, 0.0)",
        ),
        (f"{DRY} env.thermal.barrier.t_clip_min=70.0", "temperature band not ordered", "t_clip_min=70.0"),
        (f"{DRY} train.ppo.gamma=1.5", "discount above 1", "1.5"),
        (f"{TRAIN} --checkpoint {{tmp}}/missing.pt", "missing checkpoint", "missing.pt"),
        (f"{TRAIN} --checkpoint {{tmp}}/truncated.pt", "truncated checkpoint", "truncated.pt"),
        (f"{TRAIN} --checkpoint {{tmp}}/corrupt.pt", "corrupt checkpoint", "corrupt.pt"),
        (
            f"{CPU_TRAIN} --init-from {{tmp}}/other_layout.pt",
            "checkpoint of another layout",
            "history_length",
        ),
        (f"{TRAIN} --resume --run-name none --log-root {{tmp}}/logs", "resume without a checkpoint", "none"),
    ),
    Case(
        "train.py",
        tuple(shlex.split(f"{CPU_TRAIN} --resume --run-name damaged --max-iterations 181")),
        "resume whose newest checkpoint is damaged: skipped, the one before taken",
        "model_181.pt",
        code=0,
    ),
    *_cases(
        "play.py",
        ("--policy {tmp}/missing.pt", "missing policy file", "missing.pt"),
        ("--policy no_such_policy", "unknown policy name", "no_such_policy"),
        ("--seconds 0", "zero duration", "'0'"),
        ("--seconds -1", "negative duration", "'-1'"),
        ("--num-envs 0", "zero envs", "'0'"),
        ("--payload -1", "negative payload", "'-1'"),
        ("--command 1,0", "command of two numbers", "'1,0'"),
        ("--command nan,0,0", "NaN command", "'nan,0,0'"),
        ("--governor --governor-set horizon_s=-1", "negative governor horizon", "-1"),
        ("--checkpoint {tmp}/truncated.pt", "checkpoint without --task", "--task"),
        (f"--policy {{tmp}}/other_layout/policy.pt {CPU}", "policy of another layout", "history_length"),
        (f"--policy {{tmp}}/truncated_policy/policy.pt {CPU}", "truncated policy", "truncated_policy"),
        (f"--policy {{tmp}}/not_json/policy.pt {CPU}", "policy.json not JSON", "not_json"),
        (
            f"--checkpoint {{tmp}}/other_layout.pt {TRAIN} {CPU}",
            "checkpoint of another layout",
            "history_length",
        ),
        (f"--checkpoint {{tmp}}/truncated.pt {TRAIN} {CPU}", "truncated checkpoint", "truncated.pt"),
    ),
    *_cases(
        "legged_thermal.eval.endurance",
        ("--minutes -1 --json", "negative duration", "'-1'"),
        ("--minutes 0", "zero duration", "'0'"),
        ("--num-envs 0", "zero envs", "'0'"),
        ("--t-protect nan", "NaN protection temperature", "'nan'"),
        ("--mcap-every 0", "zero logging period", "'0'"),
        ("--policy no_such_policy", "unknown policy name", "no_such_policy"),
        ("--policy {tmp}/missing.pt", "missing policy file", "missing.pt"),
        (f"--policy {{tmp}}/other_layout/policy.pt {CPU}", "policy of another layout", "history_length"),
        (f"{CPU} --set env.num_envs=-5", "negative env count (config)", "-5"),
        ("--joule-scale 0", "zero Joule scale", "'0'"),
        ("--governor --governor-set margn_C=1.5", "unknown governor parameter", "margn_C"),
        ("--governor --governor-set min_scale=2", "governor scale floor above 1", "2.0"),
        ("--governor {tmp}/missing.toml", "missing governor file", "missing.toml"),
        ("--governor-set margin_C=2", "governor override without --governor", "margin_C=2"),
    ),
    *_cases(
        "legged_thermal.eval.calibrate",
        ("--record-seconds 0", "zero recording", "'0'"),
        ("--target-minutes -7", "negative target", "'-7'"),
        ("--num-envs 0", "zero envs", "'0'"),
        ("--policy no_such_policy", "unknown policy name", "no_such_policy"),
    ),
    *_cases(
        "legged_thermal.eval.headroom",
        ("{tmp}/missing.json", "missing endurance result", "missing.json"),
        ("{tmp}/truncated.json", "truncated JSON", "truncated.json"),
        ("{tmp}/null_torques.json", "result without samples", "null"),
        (f"{BASELINE_RESULT} --minutes 0", "zero horizon", "'0'"),
    ),
    *_cases(
        "legged_thermal.eval.plots",
        (f"{{tmp}}/truncated.mcap {PLOTS}", "truncated MCAP", "truncated"),
        (f"{{tmp}}/notes.mcap {PLOTS}", "not an MCAP file", "notes.mcap"),
        (f"{{tmp}}/missing.mcap {PLOTS}", "missing MCAP", "missing.mcap"),
        (f"{{tmp}}/train.mcap {PLOTS}", "a training log, not telemetry", "train.mcap"),
        (f"{{tmp}}/train.mcap {PLOTS} --t-start -1", "negative start time", "'-1'"),
    ),
    *_cases(
        "legged_thermal.eval.curves",
        (f"{{tmp}}/truncated.mcap {CURVES}", "truncated MCAP", "truncated"),
        (f"{{tmp}}/empty_run {CURVES}", "run folder without logs", "empty_run"),
        (f"{{tmp}}/missing {CURVES}", "missing run", "missing"),
    ),
    *_cases(
        "legged_thermal.eval.runaways",
        ("--num-envs 0", "zero envs", "'0'"),
        ("--steps 0", "zero steps", "'0'"),
        ("--action-std -1", "negative action noise", "'-1'"),
        ("--fast 0", "zero speed bound", "'0'"),
        ("--policy no_such_policy", "unknown policy name", "no_such_policy"),
        (f"{CPU} --set sim.runaway_lin_speed=fast", "speed bound not a number (config)", "fast"),
    ),
    *_cases(
        "legged_thermal.eval.run_summary",
        ("{tmp}/empty_run", "run folder without records", "empty_run"),
        ("{tmp}/missing", "missing run", "missing"),
        ("{tmp}/empty_run --wall-s 0", "zero wall time", "0.0"),
    ),
    *_cases(
        "legged_thermal.eval.scorecard",
        ("{tmp}/missing s1", "missing folder", "missing"),
        ("{tmp}/empty_run s1", "folder without the label's results", "s1-*.json"),
        ("{tmp}/scores s1", "result file without its keys", "s1-endurance*.json"),
    ),
    *_cases(
        "legged_thermal.thermal",
        ("--params {tmp}/missing.toml", "missing parameter file", "missing.toml"),
        ("--params {tmp}/bad.toml", "parameter file not TOML", "bad.toml"),
        ("--params {tmp}/negative.toml", "negative capacitance", "-1"),
    ),
    *_cases(
        "legged_thermal.bench",
        ("--num-envs 0", "zero envs", "'0'"),
        ("--steps -1", "negative steps", "'-1'"),
        (f"--task no_such_task {CPU}", "unknown task", "no_such_task"),
    ),
    *_cases(
        "legged_thermal.learning.rebuild",
        ("--policy x --donor {tmp}/truncated.pt --out {tmp}/r.pt", "truncated donor", "truncated.pt"),
        (
            f"--policy {THERMAL_POLICY} --donor {{tmp}}/other_layout.pt --out {{tmp}}/r.pt",
            "other layouts",
            "history_length",
        ),
        ("--policy x --donor y --out z --std 0", "zero action noise", "'0'"),
    ),
    *_cases("legged_thermal.telemetry.layout", ("--env -1", "negative env id", "'-1'")),
    *_cases(
        "legged_thermal.eval.sim2sim",
        ("--minutes 0", "zero duration", "'0'"),
        ("--policy no_such_policy", "unknown policy name", "no_such_policy"),
        ("--condition joule_scale=0", "zero Joule scale", "joule_scale"),
    ),
    *_cases(
        "legged_thermal.deploy",
        ("--policy a1_thermal --robot a1", "no SDK wrapper", "robot_interface"),
        (
            "--policy {tmp}/other_layout --robot sim --lockstep --set safety.damping_s=0.1",
            "policy.json of other sizes",
            "obs_dim",
        ),
        ("--policy a1_thermal --robot sim --loss 2", "loss above 1", "loss"),
    ),
    *_cases("legged_thermal.deploy.evaluate", ("endurance --minutes 0", "zero duration", "'0'")),
    *_cases(
        "legged_thermal.eval.robustness",
        ("--seconds -5", "negative duration", "'-5'"),
        ("--num-envs 0", "zero envs", "'0'"),
    ),
    *_cases(
        "legged_thermal.eval.commands",
        ("--command nope", "unknown command", "'nope'"),
        ("--seconds 0", "zero duration", "'0'"),
    ),
    *_cases(
        "legged_thermal.eval.side_by_side",
        ("--policy a1_baseline --out {tmp}/x.mp4", "one policy", "1 times"),
        ("--policy a1_baseline --policy a1_thermal --speedup 0 --out {tmp}/x.mp4", "zero speed-up", "'0'"),
    ),
    *_cases(
        "legged_thermal.eval.thermal_mismatch",
        ("--condition joule_scale=0", "zero Joule scale", "0"),
        ("--condition speed=2", "unknown condition field", "speed"),
        ("--minutes 0", "zero duration", "'0'"),
        ("--replot {tmp}/not_json/policy.json", "--replot without --out", "--out"),
    ),
]
"""Every bad input tried."""


def make_files(tmp: Path) -> None:
    """The files the cases read, in ``tmp``."""
    import torch

    from legged_thermal.learning.checkpoint import METADATA_KEY, save_checkpoint

    checkpoint = SHIPPED / "a1_baseline" / "checkpoint.pt"
    data = checkpoint.read_bytes()
    (tmp / "truncated.pt").write_bytes(data[: len(data) // 2])
    shutil.copy(checkpoint, tmp / "corrupt.pt")
    fault_trials.corrupt(tmp / "corrupt.pt")
    other = torch.load(checkpoint, map_location="cpu", weights_only=False)
    block = other[METADATA_KEY]
    block["obs_dims"]["policy"] = 5 * block["spec"]["obs_frame_dim"]
    block["spec"]["history_length"] = 5
    save_checkpoint(tmp / "other_layout.pt", other)
    run = tmp / "logs" / "a1_baseline" / "damaged"
    run.mkdir(parents=True)
    shutil.copy(checkpoint, run / "model_180.pt")
    shutil.copy(tmp / "corrupt.pt", run / "model_181.pt")

    policy = SHIPPED / "a1_thermal"
    spec = json.loads((policy / "policy.json").read_text())
    for name, policy_bytes, spec_text in (
        ("other_layout", (policy / "policy.pt").read_bytes(), json.dumps(spec | {"history_length": 5})),
        ("truncated_policy", (policy / "policy.pt").read_bytes()[:5000], json.dumps(spec)),
        ("not_json", (policy / "policy.pt").read_bytes(), "{not json"),
    ):
        (tmp / name).mkdir()
        (tmp / name / "policy.pt").write_bytes(policy_bytes)
        (tmp / name / "policy.json").write_text(spec_text)

    write_train_log(tmp / "train.mcap", iterations=170)
    log = (tmp / "train.mcap").read_bytes()
    (tmp / "truncated.mcap").write_bytes(log[: len(log) * 3 // 5])
    (tmp / "notes.mcap").write_text("notes, not an MCAP file\n")
    (tmp / "empty_run").mkdir()
    (tmp / "bad.toml").write_text("[heat\njoule_coeff = \n")
    thermal = (ROOT / "resources/robots/a1/thermal.toml").read_text()
    (tmp / "negative.toml").write_text(_negative_capacitance(thermal))
    (tmp / "truncated.json").write_text('{"torque_rms_Nm": {')
    endurance = json.loads((ROOT / "docs/results/a1_baseline-endurance.json").read_text())
    endurance["torque_rms_Nm"] = dict.fromkeys(endurance["torque_rms_Nm"])
    (tmp / "null_torques.json").write_text(json.dumps(endurance))
    (tmp / "scores").mkdir()
    (tmp / "scores" / "s1-endurance.json").write_text('{"tripped": 0}')


def write_train_log(path: Path, iterations: int) -> None:
    """A training log as train.py writes it: the logger's scalars, one message per iteration, in small chunks
    so that a cut file keeps some iterations and loses others."""
    from legged_thermal.eval.curves import TOPIC
    from legged_thermal.telemetry import McapWriter

    with McapWriter(path, chunk_size=2048) as writer:
        for it in range(iterations):
            scalars = {"Train/mean_reward": float(it), "tracking/lin_vel_xy_error": 1.0 / (1 + it)}
            writer.log_scalars(
                TOPIC, float(it), scalars | {"Perf/collection_time": 0.5, "Perf/learning_time": 1.0}
            )


def _negative_capacitance(thermal_toml: str) -> str:
    """The thermal parameter file with the FR hip motor's capacitance made -1 J/K."""
    return thermal_toml.replace("\nFR_hip = 400.0\n", "\nFR_hip = -1.0\n", 1)


@dataclass(frozen=True)
class Answer:
    """What an entry point did with a case."""

    code: int
    """Exit status (1 for an uncaught exception, as the interpreter gives)."""
    lines: tuple[str, ...]
    """Its ``error:`` and ``warning:`` lines, ``$TMP`` for the scratch folder."""
    traceback: bool
    """It ended in a traceback."""

    @property
    def line(self) -> str:
        return " / ".join(self.lines)


def answer(case: Case, tmp: Path) -> Answer:
    """Run ``case`` in this process as its command line would, from the repository (the relative paths of
    the cases); ``tmp`` is the scratch folder."""
    args = [arg.format(tmp=tmp) for arg in case.args]
    output = io.StringIO()
    saved = sys.argv, signal.getsignal(signal.SIGTERM), os.getcwd()
    code, failed = 0, False
    try:
        os.chdir(ROOT)
        with contextlib.redirect_stdout(output), contextlib.redirect_stderr(output):
            try:
                if case.entry.endswith(".py"):
                    sys.argv = [case.entry, *args]
                    runpy.run_path(str(ROOT / case.entry), run_name="__main__")
                else:
                    sys.argv = [case.entry, *args]
                    runpy.run_module(case.entry, run_name="__main__", alter_sys=True)
            except SystemExit as error:
                code = error.code if isinstance(error.code, int) else (0 if error.code is None else 1)
                if isinstance(error.code, str):
                    print(error.code, file=sys.stderr)
            except Exception:
                traceback.print_exc()
                code, failed = 1, True
    finally:
        sys.argv, handler, cwd = saved
        signal.signal(signal.SIGTERM, handler)
        os.chdir(cwd)
    text = output.getvalue().replace(str(tmp), "$TMP").replace(str(ROOT) + "/", "")
    lines = tuple(line for line in text.splitlines() if ": error: " in line or ": warning: " in line)
    return Answer(code, lines, failed or "Traceback (most recent call last)" in text)


def answers(tmp: Path) -> list[tuple[Case, Answer]]:
    """Every case of :data:`CASES` with its answer, the files made in ``tmp``."""
    make_files(tmp)
    return [(case, answer(case, tmp)) for case in CASES]


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def table(rows: list[tuple[Case, Answer]]) -> list[str]:
    """The markdown rows of the bad-input table."""
    lines = ["| entry point | bad input | arguments | exit | answer |", "|---|---|---|---|---|"]
    for case, result in rows:
        args = " ".join(case.args).replace("{tmp}", "$TMP").replace(str(ROOT) + "/", "")
        entry = case.entry if case.entry.endswith(".py") else f"`-m {case.entry}`"
        lines.append(
            f"| {entry} | {case.what} | `{_cell(args)}` | {result.code} | {_cell(result.line) or '(none)'} |"
        )
    return lines


def document(rows: list[tuple[Case, Answer]], kills: list, nonfinite: list) -> str:
    """docs/BAD_INPUT.md."""
    kill_counts = Counter(
        (k.mode, "mid-write" if k.killed_mid_write else "between writes", k.ok) for k in kills
    )
    nonfinite_counts = Counter((o.backend, o.injected, o.ok) for o in nonfinite)
    today = datetime.date.today().isoformat()
    parts = [
        "# Bad input and faults: what each gets",
        "",
        "Generated by `python tests/bad_input_table.py` (CPU, "
        f"{today}); `python tests/bad_input_table.py --check` and `tests/test_bad_input.py` fail when the "
        "table below is no longer what the code answers. How the answers are made: docs/RELIABILITY.md.",
        "",
        "## Bad input",
        "",
        "Every case must exit with status 2 and one line naming the value and what was expected, without a "
        "traceback, except the damaged newest checkpoint, which is skipped with a warning naming it "
        "(exit 0). "
        "`$TMP` is a scratch folder with the damaged files (see `make_files` in the script).",
        "",
        *table(rows),
        "",
        "## Fault-injection trials",
        "",
        f"Training killed with SIGKILL ({len(kills)} trials, `tests/fault_trials.py`: the tiny CPU run, a "
        "checkpoint every iteration; `random`: after its second iteration and a random delay, `write`: at "
        "the first checkpoint write after that delay, the moment its temporary file appears; every third "
        "trial's newest checkpoint damaged before the resume). A trial passes when every `model_*.pt` left "
        "loads, the newest complete one (the one before it when damaged, with a warning naming it) holds "
        "exactly the parameters and optimiser states of an uninterrupted run of the same seed at that "
        "iteration, and `--resume` runs the next iteration from it.",
        "",
        "| kill | landed | trials | passed |",
        "|---|---|---|---|",
        *_count_rows(kill_counts),
        "",
        f"Non-finite worlds ({len(nonfinite)} injections, `nonfinite_trials`: an a1_thermal env of 8 worlds "
        "and a twin taking the same actions; every other step one more world gets a NaN joint speed, an inf "
        "trunk position or both). An injection passes when every observation, reward and HIO target of the "
        "step is finite, the world ends its episode as a time-out with reward 0 and restarts, and every "
        "world never injected is bit-identical to the twin's.",
        "",
        "| backend | injected | trials | passed |",
        "|---|---|---|---|",
        *_count_rows(nonfinite_counts),
        "",
    ]
    return "\n".join(parts)


def _count_rows(counts: Counter) -> list[str]:
    """``| a | b | trials | passed |`` rows from a Counter keyed (a, b, ok)."""
    groups: dict[tuple[str, str], list[int]] = {}
    for (a, b, ok), n in sorted(counts.items()):
        total = groups.setdefault((a, b), [0, 0])
        total[0] += n
        total[1] += n if ok else 0
    return [f"| {a} | {b} | {n} | {passed} |" for (a, b), (n, passed) in groups.items()]


def documented_rows(text: str) -> list[str]:
    """The bad-input table rows of a BAD_INPUT.md text."""
    section = text.split("## Bad input", 1)[-1].split("## Fault-injection trials", 1)[0]
    return [line for line in section.splitlines() if line.startswith("|")]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with docs/BAD_INPUT.md, write nothing")
    parser.add_argument("--kill-trials", type=int, default=6, help="SIGKILL trials (default 6)")
    parser.add_argument("--nonfinite-trials", type=int, default=6, help="injections per backend (default 6)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        rows = answers(Path(scratch))
        if args.check:
            stale = table(rows) != documented_rows(DOC.read_text())
            print(f"{DOC}: {'differs from' if stale else 'matches'} the answers")
            return int(stale)
        kills = fault_trials.kill_trials(Path(scratch) / "kills", args.kill_trials)
        os.chdir(scratch)  # MuJoCo's warnings of the bad states go to MUJOCO_LOG.TXT here
        nonfinite = [
            outcome
            for backend in ("newton", "mujoco")
            for outcome in fault_trials.nonfinite_trials(backend, args.nonfinite_trials)
        ]
        os.chdir(ROOT)
    DOC.write_text(document(rows, kills, nonfinite))
    print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
