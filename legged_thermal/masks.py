"""Per-env boolean masks: in-place row updates and means over the selected envs, without a host sync.

Resets and randomisation take a mask ``(N,)`` bool of the envs to change and values for all N envs, and
write the selected rows with ``torch.where``. Unlike indices (``mask.nonzero()``), or boolean indexing,
this runs the same kernels whatever the mask holds, so the GPU never waits for the host to learn how
many envs are done.
"""

from __future__ import annotations

import torch


def rows(mask: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """``mask`` (N,) shaped (N, 1, ...) to broadcast over the trailing dimensions of ``like`` (N, ...)."""
    return mask.view(-1, *(1,) * (like.dim() - 1))


def assign_rows(dst: torch.Tensor, mask: torch.Tensor, src: torch.Tensor) -> None:
    """``dst[i] = src[i]`` in place for the envs ``i`` in ``mask`` (N,) bool; one kernel.

    Args:
        dst: (N, ...) tensor or view to update.
        mask: (N,) bool, the rows to write.
        src: values that broadcast to ``dst``: (N, ...) or a row (...) shared by all envs.
    """
    torch.where(rows(mask, dst), src, dst, out=dst)


def masked_mean(values: torch.Tensor, mask: torch.Tensor, fallback: torch.Tensor) -> torch.Tensor:
    """Mean of ``values`` (N, ...) over the envs in ``mask`` (N,) bool; ``fallback`` (...) if none is.

    A new tensor each call (never a buffer updated in place), so a logger may keep it.
    """
    count = mask.sum()
    total = torch.where(rows(mask, values), values, 0.0).sum(dim=0)
    return torch.where(count > 0, total / count.clamp(min=1), fallback)
