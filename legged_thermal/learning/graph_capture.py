"""The life cycle of a step run as CUDA graphs, for every graph of this package: warm-up, capture, replay,
and a capture again when what the graphs read has moved (:class:`GraphCapture`).

A step is a function ``body(piece)``: its device work is in pieces, each a function ``fn`` run by
``piece(fn)``, and the host work between the pieces runs at every step. :meth:`GraphCapture.run` runs it:

1. on a CPU, eagerly: ``piece(fn)`` is ``fn()``;
2. its first :data:`WARMUP_STEPS` steps, eagerly on a side stream (real steps);
3. the next, captured: each piece recorded as a graph of its own and replayed once (a real step, so the host
   work after a piece sees its results); the graphs are kept with the outputs their capture made;
4. every later one, replayed: ``piece(fn)`` replays the next graph and returns the outputs of its capture,
   without running ``fn``.

The outputs of a piece leave it only as what ``piece(fn)`` returns: a replay returns the tensors its capture
made, which it has just overwritten, whatever an eager step (:meth:`GraphCapture.eager`, a step a replay
cannot do) returned since. So an eager step amid the replays cannot stand in for the next replay's outputs;
a caller that keeps outputs past the next replay copies them.

Steps are told apart by a key (the update's mini-batch size): each key has its own warm-up count and its own
graphs. :meth:`GraphCapture.invalidate` forgets all of them, when a tensor that the graphs read has moved or
changed shape: the next steps warm up and capture again.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Callable, Hashable, Iterable, Iterator
from typing import Any

import torch

from legged_thermal.learning.graph_state import warp_on_torch_stream

WARMUP_STEPS = 3
"""Steps run eagerly on a side stream before a capture, as PyTorch's whole-network capture example does:
lazily made buffers and optimiser state, cuBLAS workspaces and the allocator settle."""

Piece = Callable[[Callable[[], Any]], Any]
"""``piece(fn)``: ``fn`` run eagerly, captured, or replayed; returns its outputs (see the module doc)."""


def _eager(fn: Callable[[], Any]) -> Any:
    return fn()


class CapturedGraph:
    """A CUDA graph and the outputs that its capture made (each replay overwrites them)."""

    def __init__(self, graph: torch.cuda.CUDAGraph, outputs: Any) -> None:
        self.graph = graph
        self.outputs = outputs

    def replay(self) -> Any:
        """Replay the graph; returns the capture's outputs, which now hold this replay's values."""
        self.graph.replay()
        return self.outputs


class GraphCapture:
    """Runs a step eagerly, warms it up, captures it and replays it (see the module doc).

    Args:
        device: The device; on any but CUDA every step runs eagerly.
        generators: CUDA generators that the pieces draw from, registered with every graph (each replay
            draws new numbers from them).
        warp: The pieces launch Warp kernels: during the warm-up Warp launches on the side stream, and a
            capture records them with torch's (an external capture; see
            :func:`~legged_thermal.learning.graph_state.warp_on_torch_stream`).
    """

    def __init__(
        self, device: str | torch.device, *, generators: Iterable[torch.Generator] = (), warp: bool = False
    ) -> None:
        self.device = torch.device(device)
        self.enabled = self.device.type == "cuda"
        """Warm up, capture and replay (CUDA); otherwise every step runs eagerly."""
        self.generators = list(generators)
        self.warp = warp
        self.graphs: dict[Hashable, list[CapturedGraph]] = {}
        """Per key: the graphs of the step's pieces, in the order the step runs them."""
        self._warmups_left: dict[Hashable, int] = {}
        """Per key that has not been captured yet: the eager steps left before its capture."""
        self.keep: list[Any] = []
        """Warp's handles of the captures (they keep its kernels loaded while the graphs live)."""
        self.capturing = False
        """Whether the step now running is the captured one, the last run of the Python behind the graphs:
        what the replays need set up (tensors kept in place, addresses to compare) is set up then."""
        self.stream = torch.cuda.Stream(self.device) if self.enabled else None
        """The side stream of the warm-up steps and the captures."""

    def run(self, body: Callable[[Piece], Any], key: Hashable = None) -> Any:
        """One step of ``key``: eagerly (not CUDA), a warm-up step, the captured one or a replay.

        Returns:
            What ``body`` returns.

        Raises:
            RuntimeError: A replayed step that ran other pieces than its capture's.
        """
        if not self.enabled:
            return body(_eager)
        graphs = self.graphs.get(key)
        if graphs is not None:
            return self._replay(body, graphs)
        left = self._warmups_left.setdefault(key, WARMUP_STEPS)
        if left > 0:
            self._warmups_left[key] = left - 1
            with self._side_stream():
                return body(_eager)
        return self._capture(body, key)

    def eager(self, body: Callable[[Piece], Any]) -> Any:
        """A step that a replay cannot do, run eagerly on the current stream: the graphs and the warm-up
        counts stay as they are, and the next replay returns its own outputs, not this step's."""
        return body(_eager)

    def captured(self) -> bool:
        """Whether any step has its graphs."""
        return bool(self.graphs)

    def warmup_left(self, key: Hashable = None) -> int:
        """The warm-up steps that ``key`` has left before its capture (0 once captured)."""
        return 0 if key in self.graphs else self._warmups_left.get(key, WARMUP_STEPS)

    def invalidate(self) -> None:
        """Forget every graph and warm-up count: the next steps warm up and capture again."""
        self.graphs.clear()
        self._warmups_left.clear()
        self.keep.clear()

    def _replay(self, body: Callable[[Piece], Any], graphs: list[CapturedGraph]) -> Any:
        """A step with each piece replayed, in the order of the capture."""
        replays = iter(graphs)
        mismatch = f"a replayed step must run the {len(graphs)} pieces of its capture"

        def piece(fn: Callable[[], Any]) -> Any:
            graph = next(replays, None)
            if graph is None:
                raise RuntimeError(f"{mismatch}, and ran more")
            return graph.replay()

        outputs = body(piece)
        if next(replays, None) is not None:
            raise RuntimeError(f"{mismatch}, and ran fewer")
        return outputs

    def _capture(self, body: Callable[[Piece], Any], key: Hashable) -> Any:
        """A step with each piece captured and replayed once; a step that raises leaves no graphs."""
        graphs: list[CapturedGraph] = []

        def piece(fn: Callable[[], Any]) -> Any:
            graphs.append(self._new_graph(fn))
            return graphs[-1].replay()  # capturing ran nothing on the device

        self.capturing = True
        try:
            outputs = body(piece)
        except BaseException:
            self.invalidate()
            raise
        finally:
            self.capturing = False
        self.graphs[key] = graphs
        return outputs

    def _new_graph(self, fn: Callable[[], Any]) -> CapturedGraph:
        """Record ``fn`` as a CUDA graph on the side stream, in a private memory pool."""
        graph = torch.cuda.CUDAGraph()
        for generator in self.generators:
            graph.register_generator_state(generator)
        with torch.cuda.graph(graph, stream=self.stream), self._warp_on_stream(capturing=True):
            outputs = fn()
        return CapturedGraph(graph, outputs)

    @contextlib.contextmanager
    def _side_stream(self) -> Iterator[None]:
        """Run on the side stream, after the current stream's work and before its next."""
        current = torch.cuda.current_stream(self.device)
        self.stream.wait_stream(current)
        try:
            with torch.cuda.stream(self.stream), self._warp_on_stream(), warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=".*capturable=True.*")  # uncaptured on purpose
                yield
        finally:
            current.wait_stream(self.stream)

    def _warp_on_stream(self, *, capturing: bool = False) -> contextlib.AbstractContextManager:
        if not self.warp:
            return contextlib.nullcontext()
        return warp_on_torch_stream(self.device, capturing=capturing, keep=self.keep)
