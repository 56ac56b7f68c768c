"""Export of a trained actor (encoder included) to TorchScript and ONNX, with its ``policy.json`` spec.

Files written by :func:`export_policy` into ``out_dir``:

- ``policy.pt``: TorchScript, ``forward(obs_history (B, H*F)) -> actions (B, 12)``, the deterministic mean;
the
  history is the raw ``policy`` observation (newest frame first); normalisation, when enabled, is inside. An
  HIO export also has ``estimate_velocity(obs_history) -> (B, 3)`` [m/s].
- ``policy.json``: the environment's ``policy_spec()`` plus ``format_version``, ``obs_dim``, ``has_encoder``,
  ``mirror_averaged`` and ``command_ranges`` (the velocity ranges it was trained on, that a controller holds
  commands to).
- ``policy.onnx``: the same function (input ``obs_history``, output ``actions``), only if ``onnx`` is
installed.

rsl-rl's own ``export_policy_to_jit`` copies only ``MLPModel``'s MLP; :class:`HIOActor` overrides ``as_jit``
so
that it also keeps the encoder, but use this module to get the spec file and the checks.
"""

from __future__ import annotations

import importlib.util
import json
import os
import warnings
import zipfile
from pathlib import Path
from typing import Any

import torch
from rsl_rl.models import MLPModel

from legged_thermal.learning.checkpoint import (
    CheckpointError,
    SpecMismatchError,
    atomic_write,
    check_archive,
    spec_differences,
    to_json_value,
)
from legged_thermal.learning.models import HIOActor
from legged_thermal.learning.symmetry import MirrorAveragedPolicy

POLICY_FORMAT_VERSION = 1
"""Version of the exported policy format (``policy.json`` and the module's signature)."""

REQUIRED_SPEC_KEYS = ("obs_frame_dim", "history_length", "num_actions", "obs_names")
"""Keys that every spec passed to :func:`export_policy` must have."""


def export_policy(
    actor_model: MLPModel,
    spec: dict[str, Any],
    out_dir: str | os.PathLike,
    *,
    command_ranges: dict[str, list[float]] | None = None,
    mirror_averaged: bool = False,
) -> Path:
    """Write ``policy.pt``, ``policy.json`` and (if onnx is importable) ``policy.onnx`` to ``out_dir``.

    Args:
        actor_model: The trained actor (:class:`HIOActor`, or a plain ``MLPModel`` on the ``policy`` history).
        spec: The environment's ``policy_spec()``: JSON-able, with at least :data:`REQUIRED_SPEC_KEYS`.
        out_dir: Output directory (created).
        command_ranges: The trained command ranges (:attr:`~legged_thermal.envs.config.CommandConfig.ranges`);
            None: those of the spec's ``task`` in the package, if it names one.
        mirror_averaged: Export the mean of the actor and its mirror image
            (:class:`~legged_thermal.learning.symmetry.MirrorAveragedPolicy`; an HIO actor only).

    Returns:
        Path of ``policy.pt``.

    Raises:
        ValueError: The spec lacks a required key or does not match the actor's input/output sizes, or
            ``mirror_averaged`` is asked of an actor without the HIO encoder or a spec without
            ``joint_names``.
    """
    missing = [key for key in REQUIRED_SPEC_KEYS if key not in spec]
    if missing:
        raise ValueError(f"The policy spec lacks {missing}; it has {sorted(spec)}.")
    obs_dim = int(spec["obs_frame_dim"]) * int(spec["history_length"])
    if actor_model.obs_dim != obs_dim:
        raise ValueError(
            f"The actor reads {actor_model.obs_dim} inputs but the spec describes history_length "
            f"{spec['history_length']} x obs_frame_dim {spec['obs_frame_dim']} = {obs_dim}."
        )
    if isinstance(actor_model, HIOActor) and (
        actor_model.frame_dim != spec["obs_frame_dim"] or actor_model.history_length != spec["history_length"]
    ):
        raise ValueError(
            f"The HIO actor was built for frame_dim {actor_model.frame_dim}, history_length "
            f"{actor_model.history_length}; the spec says {spec['obs_frame_dim']}, {spec['history_length']}."
        )

    if mirror_averaged and not isinstance(actor_model, HIOActor):
        raise ValueError(f"mirror_averaged needs an HIO actor; got {type(actor_model).__name__}.")
    if mirror_averaged and "joint_names" not in spec:
        raise ValueError(f"mirror_averaged needs the spec's joint_names; it has {sorted(spec)}.")

    def export_module(module: torch.nn.Module) -> torch.nn.Module:
        if mirror_averaged:
            module = MirrorAveragedPolicy(module, spec["obs_names"], spec["joint_names"])
        return module.to("cpu").eval()

    out_dir = Path(out_dir)
    module = export_module(actor_model.as_jit())
    num_actions = module(torch.zeros(1, obs_dim)).shape[-1]
    if num_actions != spec["num_actions"]:
        raise ValueError(f"The actor outputs {num_actions} actions; the spec says {spec['num_actions']}.")

    scripted = torch.jit.script(module)
    policy_path = atomic_write(out_dir / "policy.pt", lambda f: torch.jit.save(scripted, f))
    document = {
        **to_json_value(spec),
        "format_version": POLICY_FORMAT_VERSION,
        "obs_dim": obs_dim,
        "has_encoder": isinstance(actor_model, HIOActor),
        "mirror_averaged": mirror_averaged,
    }
    if command_ranges is None and "task" in spec:
        from legged_thermal.envs.tasks import TASKS
        from legged_thermal.envs.tasks import command_ranges as task_ranges

        command_ranges = task_ranges(spec["task"]) if spec["task"] in TASKS else None
    if command_ranges is not None:
        document["command_ranges"] = to_json_value(command_ranges)
    text = json.dumps(document, indent=2, sort_keys=True) + "\n"
    atomic_write(out_dir / "policy.json", lambda f: f.write(text.encode()))
    if importlib.util.find_spec("onnx") is not None:
        _export_onnx(export_module(actor_model.as_onnx(verbose=False)), obs_dim, out_dir / "policy.onnx")
    return policy_path


def read_policy_spec(path: str | os.PathLike) -> tuple[Path, dict[str, Any]]:
    """The ``policy.pt`` path and the spec of its ``policy.json``, without loading the module.

    Args:
        path: ``policy.pt`` or the directory that holds it.

    Raises:
        FileNotFoundError: ``policy.pt`` or the ``policy.json`` beside it is missing.
        CheckpointError: ``policy.json`` is not a JSON object.
        SpecMismatchError: ``policy.json`` has another format version.
    """
    path = Path(path)
    policy_path = path / "policy.pt" if path.is_dir() else path
    spec_path = policy_path.with_name("policy.json")
    if not policy_path.is_file():
        raise FileNotFoundError(f"Exported policy {policy_path} does not exist.")
    if not spec_path.is_file():
        raise FileNotFoundError(
            f"{spec_path} is missing: {policy_path} has no policy.json beside it (observation order, "
            "scales, history length); re-export it with legged_thermal.learning.export."
        )
    try:
        spec = json.loads(spec_path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CheckpointError(f"{spec_path} is not a policy spec: not JSON ({error}).") from None
    if not isinstance(spec, dict):
        raise CheckpointError(f"{spec_path} is not a policy spec: JSON {type(spec).__name__}, not an object.")
    if spec.get("format_version") != POLICY_FORMAT_VERSION:
        raise SpecMismatchError(
            f"{spec_path} has format_version {spec.get('format_version')!r}; "
            f"this code reads {POLICY_FORMAT_VERSION}."
        )
    return policy_path, spec


def load_exported_policy(
    path: str | os.PathLike, expected_spec: dict[str, Any] | None = None
) -> tuple[torch.jit.ScriptModule, dict[str, Any]]:
    """Load ``policy.pt`` and its ``policy.json``, checking the spec against the environment's.

    Args:
        path: ``policy.pt`` or the directory that holds it.
        expected_spec: The environment's ``policy_spec()``; every key it has must match ``policy.json``.
            None skips the check.

    Returns:
        The TorchScript module (on CPU) and the spec read from ``policy.json``.

    Raises:
        FileNotFoundError: ``policy.pt`` or the ``policy.json`` beside it is missing.
        CheckpointError: ``policy.pt`` is truncated, corrupt or not TorchScript, or ``policy.json`` not JSON.
        SpecMismatchError: The spec differs; the message names each differing key with both values.
    """
    policy_path, spec = read_policy_spec(path)
    spec_path = policy_path.with_name("policy.json")
    if expected_spec is not None:
        differences = spec_differences(spec, expected_spec)
        if differences:
            raise SpecMismatchError(
                f"{spec_path} differs from the environment's policy spec:\n  "
                + "\n  ".join(f"policy.json {line}" for line in differences)
            )
    try:
        check_archive(policy_path)
        module = torch.jit.load(str(policy_path), map_location="cpu")
    except (RuntimeError, OSError, ValueError, zipfile.BadZipFile) as error:
        raise CheckpointError(
            f"{policy_path} is not an exported policy or is corrupt/truncated ({type(error).__name__}: "
            f"{error})."
        ) from None
    return module, spec


def _export_onnx(module: torch.nn.Module, obs_dim: int, path: Path) -> None:
    """ONNX export of the CPU module (optional: a failure only warns)."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        torch.onnx.export(
            module,
            (torch.zeros(1, obs_dim),),
            str(tmp),
            export_params=True,
            opset_version=18,
            input_names=["obs_history"],
            output_names=["actions"],
            dynamic_axes={"obs_history": {0: "batch"}, "actions": {0: "batch"}},
            dynamo=False,
        )
        os.replace(tmp, path)
    except Exception as error:  # optional artefact: never fail a training run over it
        tmp.unlink(missing_ok=True)
        warnings.warn(f"ONNX export to {path} failed, skipped: {error}", stacklevel=2)
