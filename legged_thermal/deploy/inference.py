"""The exported policy as a function of one ``obs_history``: ``policy.pt`` (TorchScript) or ``policy.onnx``
(onnxruntime, the ``deploy`` extra of setup.cfg), one CPU thread, no gradients."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from legged_thermal.errors import InputError

RUNTIMES = ("torch", "onnx")
"""``--runtime`` choices: TorchScript ``policy.pt`` or ONNX ``policy.onnx`` beside it."""

PolicyFunction = Callable[[np.ndarray], np.ndarray]
"""``policy(obs_history (obs_dim,) float32) -> action (12,)``."""


def load_policy_function(policy_pt: Path, runtime: str, obs_dim: int) -> PolicyFunction:
    """The policy of ``policy_pt`` (or the ``policy.onnx`` beside it) as a numpy function.

    Args:
        policy_pt: The ``policy.pt`` of :func:`~legged_thermal.deploy.observation.load_deploy_spec`.
        runtime: One of :data:`RUNTIMES`.
        obs_dim: The input size ``policy.json`` gives, checked against the module's.

    Raises:
        InputError: onnxruntime is missing, ``policy.onnx`` is absent, or the module does not take
            ``obs_dim`` inputs and give 12 actions.
    """
    if runtime == "onnx":
        function = _onnx_function(policy_pt.with_name("policy.onnx"))
    else:
        function = _torch_function(policy_pt)
    try:
        action = function(np.zeros(obs_dim, dtype=np.float32))
    except Exception as error:  # a module of another input size fails inside its runtime
        raise InputError(
            f"{policy_pt.parent}: the {runtime} policy does not take the {obs_dim} inputs policy.json "
            f"describes ({type(error).__name__})"
        ) from None
    if action.shape != (12,):
        raise InputError(f"{policy_pt.parent}: the {runtime} policy gives {action.size} actions; expected 12")
    return function


def _torch_function(path: Path) -> PolicyFunction:
    import torch

    from legged_thermal.learning.export import load_exported_policy

    torch.set_num_threads(1)  # one robot: a second thread only adds synchronisation
    module, _ = load_exported_policy(path)

    def policy(obs: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return module(torch.from_numpy(obs).unsqueeze(0))[0].numpy().astype(float)

    return policy


def _onnx_function(path: Path) -> PolicyFunction:
    try:
        import onnxruntime
    except ImportError:
        raise InputError(
            "--runtime onnx needs onnxruntime: pip install -e '.[deploy]' (or pip install onnxruntime)"
        ) from None
    if not path.is_file():
        raise InputError(
            f"{path} does not exist: export the policy with onnx installed, or use --runtime torch"
        )
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    session = onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])

    def policy(obs: np.ndarray) -> np.ndarray:
        return session.run(["actions"], {"obs_history": obs[None]})[0][0].astype(float)

    return policy
