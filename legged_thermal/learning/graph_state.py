"""What a CUDA graph of Python code needs from the objects it steps: their tensors kept in the
same memory from step to step, a check that the captured code changed nothing on the host, the modules'
buffers put back where a graph reads them, and Warp's launches on torch's stream.

A CUDA graph replays kernels on the memory it saw when it was captured; the Python that issued them does
not run again. So code that assigns a new tensor to an attribute (``self.history = torch.where(...)``)
leaves the next replay reading the old one (:class:`StateCarry` copies it back), and code that changes a
counter or a flag on the host does so at the capture only (:meth:`StateCarry.host_state` finds it).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Iterator
from typing import Any

import torch
from torch import nn

PACKAGE = "legged_thermal"
HOST_TYPES = (bool, int, float, str, type(None))
"""Plain host values, compared by :meth:`StateCarry.host_state`."""


def state_objects(root: Any, depth: int = 3) -> list[Any]:
    """``root`` and the objects of this package reachable from its attributes (and from the dicts, lists and
    tuples among them) within ``depth`` levels: an env's simulator, thermal network, reward and
    randomisation managers and their terms. Modules, tensors and other packages' objects are not entered."""
    found: dict[int, Any] = {id(root): root}
    level = [root]
    for _ in range(depth):
        following = []
        for obj in level:
            for value in vars(obj).values():
                items = value.values() if isinstance(value, dict) else value
                for item in items if isinstance(value, dict | list | tuple) else (value,):
                    module = type(item).__module__
                    ours = module == PACKAGE or module.startswith(PACKAGE + ".")
                    plain = hasattr(item, "__dict__") and not isinstance(item, nn.Module)
                    if ours and plain and id(item) not in found:
                        found[id(item)] = item
                        following.append(item)
        level = following
    return list(found.values())


def _entries(obj: Any) -> Iterator[tuple[Any, Any, Any, str]]:
    """(container, key, value, label) of ``obj``'s attributes and of its dict attributes' items; the label
    reads ``Class.attribute`` or ``Class.attribute['key']``."""
    owner = type(obj).__name__
    for name, value in vars(obj).items():
        yield obj, name, value, f"{owner}.{name}"
        if isinstance(value, dict):
            for key, item in value.items():
                yield value, key, item, f"{owner}.{name}[{key!r}]"


def _get(container: Any, key: Any) -> Any:
    return container.get(key) if isinstance(container, dict) else vars(container).get(key)


def _set(container: Any, key: Any, value: Any) -> None:
    if isinstance(container, dict):
        container[key] = value
    else:
        setattr(container, key, value)


class StateCarry:
    """The tensors held by some objects' attributes and by their dict attributes' values, each kept in one
    tensor (its *static* tensor) from step to step.

    :meth:`carry` copies a tensor that code assigned in place of a static one into the static one and puts
    the static one back: inside a capture the copies become part of the graph, between steps they run
    eagerly (after a step run eagerly, or after outside code replaced a tensor).
    """

    def __init__(self, objects: Iterable[Any]) -> None:
        self.objects = list(objects)
        self.static: dict[tuple[int, Any], tuple[Any, Any, torch.Tensor, str]] = {}
        """(id(container), key) -> (container, key, static tensor, label)."""
        self.track()

    def track(self) -> None:
        """Take the tensors that are not tracked yet (attributes or dict entries added since) as static."""
        for obj in self.objects:
            for container, key, value, label in _entries(obj):
                if isinstance(value, torch.Tensor):
                    self.static.setdefault((id(container), key), (container, key, value, label))

    def carry(self, *, strict: bool = True) -> bool:
        """Copy every tensor that replaced a static one into it and put the static one back.

        Args:
            strict: Raise if a replacing tensor differs in shape, dtype or device (it cannot be copied);
                otherwise it becomes the static tensor (the caller must capture again).

        Returns:
            Whether a static tensor was replaced (only with ``strict=False``).
        """
        replaced = False
        for entry, (container, key, static, label) in list(self.static.items()):
            current = _get(container, key)
            if current is static or not isinstance(current, torch.Tensor):
                continue
            same = (current.shape, current.dtype, current.device) == (
                static.shape,
                static.dtype,
                static.device,
            )
            if same:
                static.copy_(current)
                _set(container, key, static)
            elif strict:
                was = f"{static.dtype} {tuple(static.shape)} on {static.device}"
                raise RuntimeError(
                    f"graph step: {label} became {current.dtype} {tuple(current.shape)} on "
                    f"{current.device} (was {was}); a graph keeps its tensors: set env.graph_step=false"
                )
            else:
                self.static[entry] = (container, key, current, label)
                replaced = True
        return replaced

    def identities(self) -> dict[str, int]:
        """The identity of the tensor held by each attribute and dict entry of the objects, by label: what a
        replay reads must not change between steps (the tests compare these at each replay)."""
        return {
            label: id(value)
            for obj in self.objects
            for _, _, value, label in _entries(obj)
            if isinstance(value, torch.Tensor)
        }

    def host_state(self) -> dict[str, Any]:
        """The objects' plain host values (numbers, strings, flags, None), by attribute or dict entry."""
        state = {}
        for obj in self.objects:
            for _, _, value, label in _entries(obj):
                if isinstance(value, HOST_TYPES):
                    state[label] = value
        return state


def host_changes(before: dict[str, Any], after: dict[str, Any]) -> list[str]:
    """The entries of two :meth:`StateCarry.host_state` snapshots that differ, as ``name: old -> new``."""
    missing = "(none)"
    changed = [
        n
        for n in sorted(set(before) | set(after))
        if n not in before or n not in after or before[n] != after[n]
    ]
    return [f"{n}: {before.get(n, missing)!r} -> {after.get(n, missing)!r}" for n in changed]


class ModuleBuffers:
    """The modules' buffers as a graph reads them; :meth:`restore` puts back those a module replaced (rsl-rl's
    observation normaliser assigns a new ``_std`` at each update), with the new values."""

    def __init__(self, modules: Iterable[nn.Module]) -> None:
        self.modules = list(modules)
        self.pinned: dict[tuple[int, str], torch.Tensor] = {}

    def pin(self) -> None:
        """Remember the current buffers (at a capture)."""
        self.pinned = {(id(m), name): b for m in self.modules for name, b in m.named_buffers()}

    def restore(self) -> None:
        """Copy each replaced buffer into the pinned one and put that back (same shapes; else re-pin)."""
        for module in self.modules:
            for name, buffer in list(module.named_buffers()):
                pinned = self.pinned.get((id(module), name))
                if pinned is None or pinned is buffer:
                    continue
                if pinned.shape != buffer.shape or pinned.dtype != buffer.dtype:
                    self.pinned[(id(module), name)] = buffer
                    continue
                pinned.copy_(buffer)
                owner, _, leaf = name.rpartition(".")
                setattr(module.get_submodule(owner), leaf, pinned)

    def addresses(self) -> tuple[int, ...]:
        """Memory of the modules' parameters and buffers."""
        tensors = [t for m in self.modules for t in (*m.parameters(), *m.buffers())]
        return tuple(t.data_ptr() for t in tensors)


_WARP_STREAMS: dict[int, Any] = {}


def _warp_stream(device: torch.device) -> Any:
    """Warp's handle of torch's current stream on ``device`` (made once per stream)."""
    import warp as wp

    stream = torch.cuda.current_stream(device)
    if stream.cuda_stream not in _WARP_STREAMS:
        _WARP_STREAMS[stream.cuda_stream] = wp.stream_from_torch(stream)
    return _WARP_STREAMS[stream.cuda_stream]


@contextlib.contextmanager
def warp_on_torch_stream(
    device: torch.device, *, capturing: bool = False, keep: list[Any] | None = None
) -> Iterator[None]:
    """Issue Warp's launches on torch's current stream of ``device`` (none on a CPU).

    Args:
        device: The torch device.
        capturing: Torch is capturing that stream: tell Warp (an external capture, in torch's global
            mode), so that its allocations go into the graph; Warp's handle of the capture is appended to
            ``keep``, which must outlive the graph (it keeps Warp's kernels loaded).
        keep: See ``capturing``.
    """
    if device.type != "cuda":
        yield
        return
    import warp as wp

    stream = _warp_stream(device)
    with wp.ScopedStream(stream, sync_enter=not capturing):
        if not capturing:
            yield
            return
        wp.capture_begin(stream=stream, external=True, capture_mode=wp.CaptureMode.GLOBAL)
        try:
            yield
        finally:
            handle = wp.capture_end(stream=stream)
            if keep is not None:
                keep.append(handle)
