"""The optimiser side of the graph update (:mod:`legged_thermal.learning.graph_update`), without host reads.

:func:`graph_ready_optimizer` copies an Adam or AdamW into one that is fused and capturable and reads its
learning rate from a 0-d device tensor (which rsl-rl's adaptive schedule, on the device in
:func:`~legged_thermal.learning.rsl_mirror.adaptive_learning_rate`, updates), so that a CUDA graph can replay
its step, while its checkpoints stay those of the eager optimiser.
"""

from __future__ import annotations

from typing import Any

import torch


def graph_ready_optimizer(optimizer: torch.optim.Optimizer, lr: torch.Tensor) -> torch.optim.Optimizer:
    """A fresh copy of ``optimizer`` (Adam or AdamW, one group, no state yet) that steps without a host read:
    fused, capturable, its rate read from ``lr`` (0-d, on the parameters' device; filled here).

    Its ``state_dict()`` is the eager optimiser's (float rate, not fused, steps on the CPU), so checkpoints
    load either way; ``load_state_dict`` puts the tensor rate (with the loaded value), fusion and the
    steps on the device back.

    Raises:
        ValueError: Another optimiser, several parameter groups, state, amsgrad or maximize.
    """
    kind = type(optimizer)
    if kind not in (torch.optim.Adam, torch.optim.AdamW):
        raise ValueError(
            f"train.ppo.graph_update needs optimizer 'adam' or 'adamw' (a fused, capturable step with the "
            f"learning rate on the device), got {kind.__name__}; set train.ppo.graph_update=false."
        )
    group = optimizer.param_groups[0]
    if len(optimizer.param_groups) != 1 or optimizer.state or group["amsgrad"] or group["maximize"]:
        raise ValueError(
            f"graph_ready_optimizer: expected a fresh {kind.__name__} with one parameter group, no amsgrad "
            "and no maximize."
        )
    eager = {key: group[key] for key in ("foreach", "fused", "capturable")}
    kwargs: dict[str, Any] = {key: group[key] for key in ("betas", "eps", "weight_decay")}
    if kind is torch.optim.Adam:
        kwargs["decoupled_weight_decay"] = group["decoupled_weight_decay"]
    lr.fill_(float(group["lr"]))
    ready = kind(group["params"], lr=lr, fused=True, capturable=True, **kwargs)

    def portable(_: torch.optim.Optimizer, state_dict: dict[str, Any]) -> dict[str, Any]:
        groups = [saved | {"lr": float(saved["lr"])} | eager for saved in state_dict["param_groups"]]
        step_dtype = torch.float64 if torch.get_default_dtype() == torch.float64 else torch.float32  # eager's
        state = {
            key: value | {"step": value["step"].detach().to("cpu", step_dtype)}
            for key, value in state_dict["state"].items()
        }
        return {"state": state, "param_groups": groups}

    def restore(opt: torch.optim.Optimizer) -> None:
        for loaded in opt.param_groups:
            lr.fill_(float(loaded["lr"]))
            loaded.update(lr=lr, fused=True, capturable=True, foreach=None)
            for param in loaded["params"]:
                if param in opt.state:
                    opt.state[param]["step"] = opt.state[param]["step"].to(param.device, torch.float32)

    ready.register_state_dict_post_hook(portable)
    ready.register_load_state_dict_post_hook(restore)
    return ready
