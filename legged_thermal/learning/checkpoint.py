"""Checkpoint files: atomic writes, loading with clear errors, and comparison of policy specs.

A checkpoint is rsl-rl's dict (``actor_state_dict``, ``critic_state_dict``, ``optimizer_state_dict``,
``iter``, ``infos``, plus ``hio_optimizer_state_dict`` from HIOPPO) with one more key, ``legged_thermal``,
describing the model: ``format_version``, ``obs_dims`` (group -> size), ``actor_class``, the environment's
policy ``spec`` and, in a checkpoint rebuilt from an export (:mod:`legged_thermal.learning.rebuild`),
``rebuilt_from``. :func:`load_checkpoint` compares that block with what the caller expects before any state
dict is loaded, so a mismatch names what differs instead of failing deep inside ``load_state_dict``.
"""

from __future__ import annotations

import json
import math
import os
import pickle
import re
import tempfile
import warnings
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import torch

from legged_thermal.errors import InputError

CHECKPOINT_FORMAT_VERSION = 1
"""Version of the ``legged_thermal`` block in checkpoints."""

METADATA_KEY = "legged_thermal"
"""Key of the block that describes the model in a checkpoint."""

_CHECKPOINT_NAME = re.compile(r"^model_(\d+)\.pt$")


class CheckpointError(InputError, RuntimeError):
    """A file that is not a readable legged_thermal checkpoint or exported policy (truncated, corrupt, or
    another kind of file)."""


class SpecMismatchError(InputError):
    """A checkpoint or exported policy made for different observations or a different model."""


def atomic_write(path: str | os.PathLike, write: Callable[[IO[bytes]], None]) -> Path:
    """Write a file so that readers see either the old or the complete new file, never a partial one.

    Writes to a temporary file in the same directory, fsyncs it, ``os.replace``s it over ``path`` and fsyncs
    the directory.

    Args:
        path: Destination.
        write: Writes the content to the binary file object it is given.

    Returns:
        ``path`` as a Path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp_name, path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)
    return path


def save_checkpoint(path: str | os.PathLike, data: dict[str, Any]) -> Path:
    """``torch.save`` ``data`` atomically to ``path`` (see :func:`atomic_write`)."""
    return atomic_write(path, lambda f: torch.save(data, f))


def list_checkpoints(run_dir: str | os.PathLike) -> list[Path]:
    """``model_<iteration>.pt`` files in ``run_dir``, sorted by iteration (empty if the directory is
    missing)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in run_dir.iterdir() if (m := _CHECKPOINT_NAME.match(p.name))]
    return [p for _, p in sorted(found)]


def latest_checkpoint(run_dir: str | os.PathLike) -> Path | None:
    """The ``model_<iteration>.pt`` with the highest iteration in ``run_dir``, or None."""
    checkpoints = list_checkpoints(run_dir)
    return checkpoints[-1] if checkpoints else None


def latest_complete_checkpoint(
    run_dir: str | os.PathLike, *, on_skip: Callable[[str], None] | None = None
) -> Path | None:
    """The ``model_<iteration>.pt`` with the highest iteration in ``run_dir`` that loads, or None.

    :func:`save_checkpoint` never leaves a partial ``model_*.pt`` (a process killed mid-write leaves a
    ``.model_*.pt.*.tmp`` file, which this ignores), but a file can still be damaged afterwards (a full
    disk, a copy cut short); such a file is skipped for the one before it.

    Args:
        run_dir: The run folder.
        on_skip: Called with a one-line message naming each newer file skipped; None: ``warnings.warn``.
    """
    for path in reversed(list_checkpoints(run_dir)):
        try:
            load_checkpoint(path, map_location="cpu")
        except CheckpointError as error:
            message = f"{error} Skipped it for the checkpoint before it."
            if on_skip is None:
                warnings.warn(message, stacklevel=2)
            else:
                on_skip(message)
            continue
        return path
    return None


def load_checkpoint(
    path: str | os.PathLike, *, expected: dict[str, Any] | None = None, map_location: str | None = None
) -> dict[str, Any]:
    """Load a checkpoint written by :func:`save_checkpoint`, checking it against the current model.

    Args:
        path: The checkpoint file.
        expected: The ``legged_thermal`` block of the model it is loaded into (see
            :func:`checkpoint_metadata`);
            its keys that the file also has must match. None skips the check.
        map_location: Device for the tensors (as in ``torch.load``).

    Returns:
        The checkpoint dict.

    Raises:
        FileNotFoundError: No such file; the message lists the checkpoints in its directory.
        CheckpointError: The file is truncated, corrupt or not a legged_thermal checkpoint.
        SpecMismatchError: The checkpoint was made for other observation sizes, another actor or another spec.
    """
    path = Path(path)
    if not path.is_file():
        available = list_checkpoints(path.parent)
        listing = ", ".join(p.name for p in available) if available else "none"
        raise FileNotFoundError(f"Checkpoint {path} does not exist. Checkpoints in {path.parent}: {listing}.")
    try:
        check_archive(path)
        data = torch.load(path, map_location=map_location, weights_only=False)
    except (RuntimeError, EOFError, OSError, pickle.UnpicklingError, zipfile.BadZipFile, ValueError) as error:
        raise CheckpointError(
            f"{path} is not a legged_thermal checkpoint or is corrupt/truncated "
            f"({type(error).__name__}: {error})."
        ) from error
    if not isinstance(data, dict) or "actor_state_dict" not in data or METADATA_KEY not in data:
        raise CheckpointError(
            f"{path} is not a legged_thermal checkpoint or is corrupt: it lacks the '{METADATA_KEY}' and "
            "'actor_state_dict' entries."
        )
    if expected is not None:
        stored = data[METADATA_KEY]
        # A checkpoint written without a spec can still be loaded; everything else must be present
        expected = {key: value for key, value in expected.items() if key != "spec" or "spec" in stored}
        differences = spec_differences(stored, expected)
        if differences:
            raise SpecMismatchError(
                f"Checkpoint {path} does not fit the current model/environment:\n  "
                + "\n  ".join(differences)
            )
    return data


def curriculum_start(data: dict[str, Any]) -> int:
    """The iteration at which a run started from checkpoint ``data`` (``--init-from``) begins the curricula:
    the one after the checkpoint's last (``iter`` + 1; the policy has trained through the curricula that
    far), or 0 for a checkpoint rebuilt from an export, which has no training of its own."""
    if "rebuilt_from" in data[METADATA_KEY]:
        return 0
    return int(data["iter"]) + 1


def rebuilt_note(path: str | os.PathLike, data: dict[str, Any]) -> str | None:
    """A one-line note that the checkpoint ``data`` read from ``path`` was rebuilt from an export, or None."""
    source = data[METADATA_KEY].get("rebuilt_from")
    if source is None:
        return None
    return (
        f"note: {path} is rebuilt from the export {source['policy']} (its actor and encoder; the critic, "
        f"action noise and optimisers from {source['donor']}, {source['donor_task']} iteration "
        f"{source['donor_iteration']}): it has no training iterations of its own"
    )


def check_archive(path: str | os.PathLike) -> None:
    """Raise ``zipfile.BadZipFile`` unless ``path`` is a zip archive (``torch.save``'s and TorchScript's
    format) whose every member matches its CRC: ``torch.load`` does not check them, and would load damaged
    bytes as weights."""
    with zipfile.ZipFile(path) as archive:
        damaged = archive.testzip()
    if damaged is not None:
        raise zipfile.BadZipFile(f"member {damaged} fails its CRC check")


def checkpoint_metadata(
    obs_dims: dict[str, int], actor_class: str, spec: dict[str, Any] | None
) -> dict[str, Any]:
    """The ``legged_thermal`` block stored in (and compared on loading) a checkpoint.

    Args:
        obs_dims: Size of each observation group, e.g. ``{"policy": 342, "critic": 63}``.
        actor_class: The actor's ``class_name``.
        spec: The environment's ``policy_spec()`` (JSON-able), or None if unknown.
    """
    meta: dict[str, Any] = {
        "format_version": CHECKPOINT_FORMAT_VERSION,
        "obs_dims": dict(obs_dims),
        "actor_class": actor_class,
    }
    if spec is not None:
        meta["spec"] = to_json_value(spec)
    return meta


def to_json_value(value: Any) -> Any:
    """``value`` as it comes back from a JSON round trip (tuples become lists, numpy scalars numbers)."""
    return json.loads(json.dumps(value, default=_json_default))


def spec_differences(stored: dict[str, Any], expected: dict[str, Any], prefix: str = "") -> list[str]:
    """Human-readable differences between a stored spec and the expected one.

    Only keys present in both are compared, except that a key the expected spec has and the stored one lacks
    is reported; nested dicts are compared key by key and floats with a relative tolerance of 1e-9.

    Args:
        stored: The spec read from a file.
        expected: The spec of the current environment/model.
        prefix: Key path of nested dicts (internal).

    Returns:
        One line per differing key, e.g. ``"obs_names: stored [...] != expected [...]"``; empty if they agree.
    """
    stored, expected = to_json_value(stored), to_json_value(expected)
    lines = []
    for key, want in expected.items():
        name = f"{prefix}{key}"
        if key not in stored:
            lines.append(f"{name}: missing from the stored spec (expected {_short(want)})")
            continue
        have = stored[key]
        if isinstance(have, dict) and isinstance(want, dict):
            lines.extend(spec_differences(have, want, prefix=f"{name}."))
        elif not _values_equal(have, want):
            lines.append(f"{name}: stored {_short(have)} != expected {_short(want)}")
    return lines


def _values_equal(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, int | float) and isinstance(b, int | float):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_values_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_values_equal(a[k], b[k]) for k in a)
    return a == b


def _short(value: Any, limit: int = 200) -> str:
    text = json.dumps(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _json_default(value: Any) -> Any:
    if hasattr(value, "tolist"):  # numpy arrays and scalars, torch tensors
        return value.tolist()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise TypeError(f"Value {value!r} of type {type(value).__name__} is not JSON-serialisable.")
