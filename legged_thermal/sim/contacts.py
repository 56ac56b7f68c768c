"""Contact flags shared by the simulator backends (Newton and plain MuJoCo)."""

from __future__ import annotations

import torch

CONTACT_THRESHOLD = 1.0
"""A body counts as touching the ground when its contact force exceeds this [N]."""


class ContactFlags:
    """Boolean contact read-outs from the ``*_contact_force`` tensors a backend keeps up to date."""

    foot_contact_force: torch.Tensor
    trunk_contact_force: torch.Tensor
    thigh_contact_force: torch.Tensor

    @property
    def foot_contact(self) -> torch.Tensor:
        """(N, 4) bool: foot ground-reaction force above ``CONTACT_THRESHOLD``."""
        return self.foot_contact_force.norm(dim=-1) > CONTACT_THRESHOLD

    @property
    def trunk_contact(self) -> torch.Tensor:
        """(N,) bool: the trunk touches the ground (termination signal)."""
        return self.trunk_contact_force.norm(dim=-1) > CONTACT_THRESHOLD

    @property
    def thigh_contact(self) -> torch.Tensor:
        """(N, 4) bool: each thigh touches the ground."""
        return self.thigh_contact_force.norm(dim=-1) > CONTACT_THRESHOLD
