"""Learning: the HIO encoder, the rsl-rl actor and PPO that use it, checkpoints, export and the training
runner.

Modules (rsl-rl 5.5.1):

- ``hio``: :class:`HIOEncoder` (history -> velocity estimate + latent), its SwAV/velocity losses and
optimiser.
- ``models``: :class:`HIOActor`, the rsl-rl actor model that contains the encoder.
- ``ppo``: :class:`HIOPPO`, PPO that stores the HIO targets and updates the encoder once per mini-batch.
- ``graph_update``: :class:`GraphUpdateHIOPPO`, HIOPPO with its update as CUDA graphs
  (``train.ppo.graph_update`` names it as the algorithm class).
- ``graph_rollout``: :class:`GraphStepEnv`, the env with its steps as CUDA graphs (``env.graph_step``); with
  ``graph_state`` (what a graph of Python code needs from the objects it steps) and ``graph_optim``
  (graph-ready optimisers).
- ``checkpoint``: atomic saves, loading with clear errors (CRCs checked), the newest checkpoint that loads,
  spec comparison.
- ``export``: TorchScript/ONNX export with ``policy.json``, and loading with a spec check.
- ``config``: the frozen training config dataclasses (no torch, no rsl-rl).
- ``rsl_cfg``: rsl-rl's ``train_cfg`` dict (the algorithm class included) from the config and the env's
  observation layout.
- ``logger``: rsl-rl's logger with an iteration callback, a one-line console and a time budget.
- ``rsl_mirror``: the one place that copies rsl-rl code or writes its private state (the logger's episode
  buffers, ``PPO.update``'s mini-batch step for the graph update), each copy pinned to rsl-rl's source by a
  hash that the tests check.
- ``runner``: :class:`ResumableRunner` (atomic checkpoints, correct resume, time budget) and :func:`train`.

Everything plugs into rsl-rl through its own extension points: ``class_name`` for the actor and the
algorithm, the ``VecEnv`` contract for the env, the runner's logger; ``OnPolicyRunner.learn`` runs every
training loop.

Names are imported lazily, so ``import legged_thermal.learning`` does not import torch.
"""

from __future__ import annotations

from legged_thermal.lazy import lazy_exports

_EXPORTS = {
    "HIOEncoder": "hio",
    "sinkhorn_knopp": "hio",
    "HIOActor": "models",
    "HIOPPO": "ppo",
    "GraphUpdateHIOPPO": "graph_update",
    "GraphStepEnv": "graph_rollout",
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
    "ResumableRunner": "runner",
    "TrainResult": "runner",
    "make_runner": "runner",
    "train": "runner",
}

__all__ = sorted(_EXPORTS)


__getattr__ = lazy_exports(__name__, _EXPORTS)
