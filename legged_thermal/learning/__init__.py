"""Learning: the HIO encoder, the rsl-rl actor and PPO that use it, checkpoints, export and the training
runner.

Modules (rsl-rl 5.5.1):

- ``hio``: :class:`HIOEncoder` (history -> velocity estimate + latent), its SwAV/velocity losses and
optimiser.
- ``models``: :class:`HIOActor`, the rsl-rl actor model that contains the encoder.
- ``ppo``: :class:`HIOPPO`, PPO that stores the HIO targets and updates the encoder once per mini-batch.
- ``checkpoint``: atomic saves, loading with clear errors, spec comparison.
- ``export``: TorchScript/ONNX export with ``policy.json``, and loading with a spec check.
- ``runner``: frozen training config dataclasses, :class:`HIORunner`, :func:`train`.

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
    "load_checkpoint": "checkpoint",
    "save_checkpoint": "checkpoint",
    "export_policy": "export",
    "load_exported_policy": "export",
    "HIOConfig": "runner",
    "HIORunner": "runner",
    "PPOConfig": "runner",
    "PolicyConfig": "runner",
    "RunnerConfig": "runner",
    "TrainConfig": "runner",
    "TrainResult": "runner",
    "make_runner": "runner",
    "make_train_cfg": "runner",
    "train": "runner",
}

__all__ = sorted(_EXPORTS)


__getattr__ = lazy_exports(__name__, _EXPORTS)
