"""Learning: the HIO encoder, the rsl-rl actor and PPO that use it, checkpoints, export and the training
runner.

Modules (rsl-rl 5.5.1):

- ``hio``: :class:`HIOEncoder` (history -> velocity estimate + latent), its SwAV/velocity losses and
optimiser.
- ``models``: :class:`HIOActor`, the rsl-rl actor model that contains the encoder.
- ``ppo``: :class:`HIOPPO`, PPO that stores the HIO targets and updates the encoder once per mini-batch.
- ``checkpoint``: atomic saves, loading with clear errors (CRCs checked), the newest checkpoint that loads,
  spec comparison.
- ``export``: TorchScript/ONNX export with ``policy.json``, and loading with a spec check.
- ``config``: the frozen training config dataclasses (no torch, no rsl-rl).
- ``rsl_cfg``: rsl-rl's ``train_cfg`` dict from the config and the env's observation layout.
- ``logger``: rsl-rl's logger with an iteration callback, a one-line console and a time budget.
- ``rsl_private``: the one place that uses rsl-rl's private state (the logger's episode buffers).
- ``runner``: :class:`HIORunner` (atomic checkpoints, correct resume) and :func:`train`.

Names are imported lazily, so ``import legged_thermal.learning`` does not import torch.
"""

from __future__ import annotations

from legged_thermal.lazy import lazy_exports

_EXPORTS = {
    "HIOEncoder": "hio",
    "sinkhorn_knopp": "hio",
    "HIOActor": "models",
    "HIOPPO": "ppo",
    "CheckpointError": "checkpoint",
    "SpecMismatchError": "checkpoint",
    "latest_checkpoint": "checkpoint",
    "latest_complete_checkpoint": "checkpoint",
    "load_checkpoint": "checkpoint",
    "save_checkpoint": "checkpoint",
    "export_policy": "export",
    "load_exported_policy": "export",
    "HIOConfig": "config",
    "PPOConfig": "config",
    "PolicyConfig": "config",
    "RunnerConfig": "config",
    "SymmetryConfig": "config",
    "TrainConfig": "config",
    "make_train_cfg": "rsl_cfg",
    "observation_layout": "rsl_cfg",
    "HIORunner": "runner",
    "TrainResult": "runner",
    "make_runner": "runner",
    "train": "runner",
}

__all__ = sorted(_EXPORTS)


__getattr__ = lazy_exports(__name__, _EXPORTS)
