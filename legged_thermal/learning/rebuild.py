"""Rebuild a training checkpoint from an exported policy, to fine-tune a shipped policy that has none.

    python -m legged_thermal.learning.rebuild --policy resources/policies/a1_thermal_adaptive/policy.pt \\
        --donor resources/policies/a1_baseline/checkpoint.pt --out logs/a1_thermal_adaptive/rebuilt/model_0.pt
    python train.py --task a1_thermal_adaptive --init-from logs/a1_thermal_adaptive/rebuilt/model_0.pt ...

An export (:func:`~legged_thermal.learning.export.export_policy`) keeps the actor's deterministic path only:
the observation normaliser, the HIO history encoder and the MLP head. Those come from the export; everything
else comes from the donor, a checkpoint of the same model for the same observations: the critic, the action
noise (``distribution.std_param``, or ``--std``), the encoder's training-only parts (target network and
prototypes) and both optimisers' states. The critic then values the donor's rewards, not the new task's,
until the first updates have fitted it.

The rebuilt checkpoint is its own: its spec names the export's task, its ``iter`` is 0 and its
``legged_thermal`` block records ``rebuilt_from`` (the export, the donor, the donor's task and iteration and
the action noise), so that a run started from it (``--init-from``) begins the task's curricula at their
start rather than at the donor's iteration (:func:`~legged_thermal.learning.checkpoint.curriculum_start`).
"""

from __future__ import annotations

import argparse
import copy
import os
from typing import Any

import torch

from legged_thermal.cli import ArgumentParser, positive_float, run_main
from legged_thermal.learning.checkpoint import (
    METADATA_KEY,
    SpecMismatchError,
    load_checkpoint,
    save_checkpoint,
)
from legged_thermal.learning.export import REQUIRED_SPEC_KEYS, load_exported_policy

EXPORT_TO_ACTOR_PREFIX = {"history_encoder.": "encoder.history_encoder."}
"""Export state-dict prefixes renamed in the actor's (:class:`~legged_thermal.learning.models.HIOPolicyExport`
copies ``model.encoder.history_encoder``; ``mlp`` and ``obs_normalizer`` keep their names)."""


def _actor_key(export_key: str) -> str:
    for old, new in EXPORT_TO_ACTOR_PREFIX.items():
        if export_key.startswith(old):
            return new + export_key[len(old) :]
    return export_key


def rebuild_checkpoint(
    policy_path: str | os.PathLike,
    donor: dict[str, Any],
    std: float | None = None,
    *,
    donor_path: str | None = None,
) -> dict[str, Any]:
    """The donor checkpoint with the exported policy's actor parameters (a new dict; ``donor`` is unchanged).

    Args:
        policy_path: An exported ``policy.pt`` with its ``policy.json``.
        donor: A checkpoint dict (:func:`~legged_thermal.learning.checkpoint.load_checkpoint`) of the same
            model for the same observations.
        std: Action noise for every joint instead of the donor's (a positive number), or None.
        donor_path: Where the donor was read from, for ``rebuilt_from`` (None: not recorded).

    Raises:
        SpecMismatchError: The export's ``policy.json`` differs from the donor's spec in the observation
            layout (:data:`~legged_thermal.learning.export.REQUIRED_SPEC_KEYS`), or one of its parameters
            has no counterpart of the same shape in the donor's actor.
        ValueError: ``std`` is not positive, or the export is mirror-averaged: the mean of the actor and its
            mirror image is no single actor (its run's checkpoint is what to fine-tune).
    """
    if std is not None and not std > 0:
        raise ValueError(f"std must be a positive action noise, got {std}")
    donor_spec = donor[METADATA_KEY].get("spec", {})
    module, export_spec = load_exported_policy(
        policy_path, {key: donor_spec[key] for key in REQUIRED_SPEC_KEYS if key in donor_spec}
    )
    if export_spec.get("mirror_averaged"):
        raise ValueError(
            f"{policy_path}: policy.json mirror_averaged is true: the export is the mean of the actor and "
            "its mirror image, not one actor; fine-tune from its run's checkpoint instead"
        )
    exported = module.state_dict()
    rebuilt = copy.deepcopy(donor)
    actor = rebuilt["actor_state_dict"]
    for key, value in exported.items():
        target = _actor_key(key)
        if target not in actor or actor[target].shape != value.shape:
            have = tuple(actor[target].shape) if target in actor else "missing"
            raise SpecMismatchError(
                f"{policy_path}: parameter '{key}' {tuple(value.shape)} has no counterpart '{target}' of "
                f"that shape in the donor's actor ({have})"
            )
        actor[target] = value.to(actor[target].dtype).clone()
    if std is not None:
        actor["distribution.std_param"] = torch.full_like(actor["distribution.std_param"], std)
    rebuilt["iter"] = 0
    rebuilt["infos"] = {"parameters_from_export": sorted(exported)}
    meta = rebuilt[METADATA_KEY]
    if "spec" in meta:
        meta["spec"]["task"] = export_spec.get("task", donor_spec.get("task"))
    meta["rebuilt_from"] = {
        "policy": str(policy_path),
        "donor": donor_path,
        "donor_task": donor_spec.get("task"),
        "donor_iteration": int(donor["iter"]),
        "std": std,
    }
    return rebuilt


def main(argv: list[str] | None = None) -> None:
    parser = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", required=True, help="exported policy.pt (with its policy.json)")
    parser.add_argument(
        "--donor", required=True, help="checkpoint of the same model (critic, noise, optimisers)"
    )
    parser.add_argument("--out", required=True, help="checkpoint file to write")
    parser.add_argument(
        "--std", type=positive_float, help="action noise of every joint (default: the donor's)"
    )
    args = parser.parse_args(argv)
    donor = load_checkpoint(args.donor, map_location="cpu")
    rebuilt = rebuild_checkpoint(args.policy, donor, std=args.std, donor_path=args.donor)
    out = save_checkpoint(args.out, rebuilt)
    print(f"wrote {out}: actor from {args.policy}, the rest from {args.donor}")


if __name__ == "__main__":
    raise SystemExit(run_main(main))
