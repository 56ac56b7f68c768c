"""A training killed hard (SIGKILL), also in the middle of a checkpoint write, loses nothing but the
iterations since its last checkpoint: ``--resume`` continues from the newest complete one, whose parameters
are those of an uninterrupted run; a damaged newest checkpoint is skipped with a warning naming it."""

from __future__ import annotations

import random
from pathlib import Path

import fault_trials
import pytest
import torch

from legged_thermal.learning.checkpoint import (
    METADATA_KEY,
    CheckpointError,
    latest_complete_checkpoint,
    load_checkpoint,
    save_checkpoint,
)

WRITE_ATTEMPTS = 3
"""Kill trials of the ``write`` mode tried until one dies inside a checkpoint write."""


def test_sigkill_mid_write_and_at_random_then_resume(tmp_path: Path) -> None:
    """Bounded trials of the tiny CPU training: killed as a checkpoint is being written (retried until a
    kill lands inside the write) and at a random moment; the second resume finds its newest checkpoint
    damaged."""
    rng = random.Random(25)
    reference = fault_trials.reference_run(tmp_path)
    mid_write = None
    for attempt in range(WRITE_ATTEMPTS):
        outcome = fault_trials.kill_trial(tmp_path, f"write{attempt}", "write", rng, reference)
        assert outcome.ok, outcome
        if outcome.killed_mid_write:
            mid_write = outcome
            break
    assert mid_write is not None, f"no kill landed inside a checkpoint write in {WRITE_ATTEMPTS} trials"
    outcome = fault_trials.kill_trial(tmp_path, "random", "random", rng, reference, corrupt_newest=True)
    assert outcome.ok and outcome.warned, outcome


def _checkpoint(iteration: int) -> dict:
    weights = torch.arange(1000.0) + iteration
    return {"actor_state_dict": {"w": weights}, "iter": iteration, METADATA_KEY: {"format_version": 1}}


def test_the_newest_checkpoint_that_loads_is_taken_with_a_warning_for_each_skipped(tmp_path: Path) -> None:
    for iteration in range(3):
        save_checkpoint(tmp_path / f"model_{iteration}.pt", _checkpoint(iteration))
    (tmp_path / ".model_3.pt.abc123.tmp").write_bytes(b"partial")  # a write cut short by a kill
    assert latest_complete_checkpoint(tmp_path) == tmp_path / "model_2.pt"

    fault_trials.corrupt(tmp_path / "model_2.pt")  # damaged bytes inside: torch.load alone would take them
    data = (tmp_path / "model_1.pt").read_bytes()
    (tmp_path / "model_1.pt").write_bytes(data[: len(data) // 2])  # truncated
    skipped: list[str] = []
    assert latest_complete_checkpoint(tmp_path, on_skip=skipped.append) == tmp_path / "model_0.pt"
    assert len(skipped) == 2
    assert str(tmp_path / "model_2.pt") in skipped[0] and "CRC" in skipped[0]
    assert str(tmp_path / "model_1.pt") in skipped[1]
    with pytest.warns(UserWarning) as warned:  # without on_skip
        latest_complete_checkpoint(tmp_path)
    assert [str(w.message) for w in warned] == skipped
    with pytest.raises(CheckpointError, match=r"model_2\.pt .*corrupt"):
        load_checkpoint(tmp_path / "model_2.pt")
    assert latest_complete_checkpoint(tmp_path / "missing") is None
