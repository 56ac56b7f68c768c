"""Left-right mirror symmetry of the A1 task for rsl-rl-lib's symmetry extension (Mittal et al., ICRA 2024).

:func:`mirror_a1` is the ``data_augmentation_func`` of rsl-rl's ``Symmetry``: it appends the mirror image
(reflection in the trunk's x-z plane) of every observation and action of a mini-batch, so that PPO's
losses see both (``use_data_augmentation``) or a mirror loss asks the policy to act as its own mirror image
(``use_mirror_loss``). Switched on by ``train.ppo.symmetry``
(:class:`~legged_thermal.learning.config.SymmetryConfig`).

The mirror of one proprioceptive frame is built from the env's observation names (``policy_spec()``):
the legs swap (FR <-> FL, RR <-> RL), hip angles, velocities and actions change sign (the A1's default hip
angles are mirror images, -0.1 and 0.1 rad), temperatures only swap, and the lateral and yaw components
change sign (command v_y and yaw rate, roll and yaw rates, gravity's y). The critic adds the base
velocity and the external force, whose y components change sign. HIOPPO's extra observation keys: the HIO
target (frame and base velocity) mirrors like the critic's start; the encoder output recorded at sampling
time has no mirror image, so the mirrored rows carry NaN and the actor re-encodes them from the mirrored
history (:meth:`~legged_thermal.learning.models.HIOActor.get_latent`).

:class:`MirrorAveragedPolicy` makes an export exactly symmetric: it acts as the mean of the policy and its
mirror image, ``(pi(o) + M pi(M o)) / 2``, where the losses above only ask for it (docs/LEARNING.md,
"Mirror symmetry").
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
from typing import Any

import torch
from tensordict import TensorDict
from torch import nn

from legged_thermal.learning.models import HIO_CODE_KEY, HIO_TARGET_KEY

LEG_MIRROR = {"FR": "FL", "FL": "FR", "RR": "RL", "RL": "RR"}
"""Leg prefixes and their mirror images."""
NEGATED = {"command/vy", "command/yaw_rate", "base_ang_vel/x", "base_ang_vel/z", "projected_gravity/y"}
"""Single components that change sign in the mirror."""
HIP_SIGNED_GROUPS = {"joint_pos", "joint_vel", "last_action"}
"""Per-joint groups whose hip entries change sign (temperatures do not)."""
VECTOR_SIGNS = (1.0, -1.0, 1.0)
"""Mirror of an (x, y, z) vector in the trunk frame (base velocity, external force)."""


@cache
def frame_mirror(names: tuple[str, ...]) -> tuple[tuple[int, ...], tuple[float, ...]]:
    """``(source, sign)`` with ``mirrored[i] = sign[i] * frame[source[i]]`` for a frame of these names.

    Raises:
        ValueError: A name whose mirror image is not in the frame, or a lateral quantity this table does
            not know how to mirror.
    """
    index = {name: i for i, name in enumerate(names)}
    source, sign = [], []
    for name in names:
        group, _, part = name.partition("/")
        leg, _, joint = part.partition("_")
        if leg in LEG_MIRROR:
            partner = f"{group}/{LEG_MIRROR[leg]}_{joint}"
            if partner not in index:
                raise ValueError(f"observation '{name}' has no mirror image '{partner}' in the frame")
            source.append(index[partner])
            sign.append(-1.0 if joint == "hip" and group in HIP_SIGNED_GROUPS else 1.0)
        elif group in {"command", "base_ang_vel", "projected_gravity"}:
            source.append(index[name])
            sign.append(-1.0 if name in NEGATED else 1.0)
        else:
            raise ValueError(
                f"observation '{name}': no mirror rule (legs {sorted(LEG_MIRROR)} or "
                "command / base_ang_vel / projected_gravity components)"
            )
    return tuple(source), tuple(sign)


@cache
def _index_and_sign(
    source: tuple[int, ...], sign: tuple[float, ...], device: torch.device, dtype: torch.dtype
) -> tuple[torch.Tensor, torch.Tensor]:
    """``source`` and ``sign`` as tensors on ``device``, made once (no host-to-device copy per mini-batch)."""
    return torch.as_tensor(source, device=device), torch.as_tensor(sign, device=device, dtype=dtype)


def _mirror_rows(
    x: torch.Tensor, source: tuple[int, ...], sign: tuple[float, ...], block: int
) -> torch.Tensor:
    """Mirror the leading ``len(source)`` columns of every ``block`` columns of ``x`` (B, k * block)."""
    idx, sgn = _index_and_sign(source, sign, x.device, x.dtype)
    frames = x.reshape(x.shape[0], -1, block)
    head = frames[..., idx] * sgn
    return torch.cat([head, frames[..., len(source) :]], dim=-1).reshape(x.shape)


def mirror_observations(obs: TensorDict, frame_names: Sequence[str]) -> TensorDict:
    """The mirror image of a batch of the env's observations (and of HIOPPO's extra keys)."""
    source, sign = frame_mirror(tuple(frame_names))
    frame_dim = len(source)
    critic_source = (*source, *(frame_dim + i for i in range(6)))
    critic_sign = (*sign, *VECTOR_SIGNS, *VECTOR_SIGNS)
    out = obs.copy()  # shallow: every key below gets a new tensor
    out["policy"] = _mirror_rows(obs["policy"], source, sign, frame_dim)
    if "critic" in obs.keys():  # noqa: SIM118 (TensorDict has no plain `in`)
        critic = obs["critic"]
        out["critic"] = _mirror_rows(critic, critic_source, critic_sign, critic.shape[1])
    if HIO_TARGET_KEY in obs.keys():  # noqa: SIM118
        target = obs[HIO_TARGET_KEY]
        n = frame_dim + 3
        out[HIO_TARGET_KEY] = _mirror_rows(target, critic_source[:n], critic_sign[:n], n)
    if HIO_CODE_KEY in obs.keys():  # noqa: SIM118
        out[HIO_CODE_KEY] = torch.full_like(obs[HIO_CODE_KEY], float("nan"))
    return out


def action_mirror(joint_names: Sequence[str]) -> tuple[tuple[int, ...], tuple[float, ...]]:
    """:func:`frame_mirror`'s ``(source, sign)`` for joint actions in ``joint_names`` order."""
    return frame_mirror(tuple(f"last_action/{joint}" for joint in joint_names))


def mirror_actions(actions: torch.Tensor, joint_names: Sequence[str]) -> torch.Tensor:
    """The mirror image of a batch of joint actions (B, 12), joints in ``joint_names`` order."""
    source, sign = action_mirror(joint_names)
    return _mirror_rows(actions, source, sign, len(source))


def mirror_a1(
    env: Any, obs: TensorDict | None = None, actions: torch.Tensor | None = None
) -> tuple[TensorDict | None, torch.Tensor | None]:
    """rsl-rl's ``data_augmentation_func``: ``obs`` and ``actions`` with their mirror images appended
    (originals first, shape 2B); either may be None."""
    spec = env.policy_spec()
    if obs is not None:
        obs = torch.cat([obs, mirror_observations(obs, spec["obs_names"])], dim=0)
    if actions is not None:
        actions = torch.cat([actions, mirror_actions(actions, spec["joint_names"])], dim=0)
    return obs, actions


class MirrorAveragedPolicy(nn.Module):
    """An HIO export made left-right symmetric: ``(pi(o) + M pi(M o)) / 2`` for the mirror ``M`` of the
    observation history (every frame) and of the actions, and the same mean for the velocity estimate.

    For any policy the result commutes with the mirror exactly (the mirror is an involution), so on a
    left-right symmetric robot a straight command gives no mean turn; for a policy trained with the mirror
    loss both halves are close, and the mean changes its actions little. Same interface as
    :class:`~legged_thermal.learning.models.HIOPolicyExport` (TorchScript and ONNX).
    """

    def __init__(self, policy: nn.Module, obs_names: Sequence[str], joint_names: Sequence[str]) -> None:
        """Wrap ``policy`` (``forward`` and ``estimate_velocity`` on histories of frames named ``obs_names``,
        actions in ``joint_names`` order)."""
        super().__init__()
        obs_source, obs_sign = frame_mirror(tuple(obs_names))
        action_source, action_sign = action_mirror(joint_names)
        self.policy = policy
        self.frame_dim = len(obs_source)
        self.register_buffer("obs_source", torch.tensor(obs_source))
        self.register_buffer("obs_sign", torch.tensor(obs_sign))
        self.register_buffer("action_source", torch.tensor(action_source))
        self.register_buffer("action_sign", torch.tensor(action_sign))
        self.register_buffer("velocity_sign", torch.tensor(VECTOR_SIGNS))
        self.input_names = ["obs_history"]
        self.output_names = ["actions"]

    def mirror_history(self, obs_history: torch.Tensor) -> torch.Tensor:
        """The mirror image of histories (B, H*F): each frame mirrored in place."""
        frames = obs_history.reshape(obs_history.shape[0], -1, self.frame_dim)
        return (frames.index_select(2, self.obs_source) * self.obs_sign).reshape(obs_history.shape)

    def both(self, obs_history: torch.Tensor) -> torch.Tensor:
        """The histories and their mirror images in one batch (2B, H*F), for one pass of the policy."""
        return torch.cat([obs_history, self.mirror_history(obs_history)], dim=0)

    def forward(self, obs_history: torch.Tensor) -> torch.Tensor:
        """Mean actions (B, A) of the policy and its mirror image."""
        actions, mirrored = self.policy(self.both(obs_history)).chunk(2, dim=0)
        return 0.5 * (actions + mirrored.index_select(1, self.action_source) * self.action_sign)

    @torch.jit.export
    def estimate_velocity(self, obs_history: torch.Tensor) -> torch.Tensor:
        """Mean base-velocity estimate [m/s] (B, 3) of the policy's encoder and its mirror image."""
        velocity, mirrored = self.policy.estimate_velocity(self.both(obs_history)).chunk(2, dim=0)
        return 0.5 * (velocity + mirrored * self.velocity_sign)

    @torch.jit.export
    def reset(self) -> None:
        """No recurrent state (kept for rsl-rl's export interface)."""
