"""Where this process computes: the default torch device and its place in a torchrun launch.

Light to import: torch loads only when :func:`default_device` is called.
"""

from __future__ import annotations

import os


def default_device() -> str:
    """``cuda:<LOCAL_RANK>`` under torchrun, else ``cuda`` when a GPU is present, else ``cpu``."""
    import torch

    if not torch.cuda.is_available():
        return "cpu"
    return f"cuda:{os.environ['LOCAL_RANK']}" if world_size() > 1 else "cuda"


def world_size() -> int:
    """Processes of a torchrun launch (1 when not launched by torchrun)."""
    return int(os.environ.get("WORLD_SIZE", "1"))


def rank() -> int:
    """This process's global rank (0 when not launched by torchrun)."""
    return int(os.environ.get("RANK", "0"))
