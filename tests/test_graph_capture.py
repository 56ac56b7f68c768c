"""The CUDA graphs' life cycle (legged_thermal.learning.graph_capture's GraphCapture) on the CPU, through
stand-ins for the side stream and the graphs that the rollout's and the update's tests use too: the warm-up
count per key, one capture, replays that hand out the capture's tensors, a capture again after
invalidation, an eager step amid the replays whose outputs never stand in for a replay's, a failed capture
that leaves no graphs. The real capture of a toy step is in ``tests/test_gpu.py``."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import torch

from legged_thermal.learning.graph_capture import WARMUP_STEPS, CapturedGraph, GraphCapture, Piece


def copy_into(made: Any, new: Any) -> None:
    """Copy the tensors of ``new`` into those of ``made`` (tuples, dicts and TensorDicts of tensors)."""
    if isinstance(made, torch.Tensor):
        made.copy_(new)
    elif isinstance(made, tuple | list):
        for a, b in zip(made, new, strict=True):
            copy_into(a, b)
    elif hasattr(made, "keys"):  # dicts and TensorDicts
        for key in made.keys():  # noqa: SIM118 (TensorDict)
            copy_into(made[key], new[key])


class StandInGraph:
    """A CUDA graph on the CPU. Capturing ran nothing; a replay runs the captured function again and copies
    what it made into the tensors that the first replay made, and hands those out, as a real replay writes
    and hands out the tensors of its capture. With ``seen``, every replay must see what the first one saw."""

    def __init__(self, fn: Callable[[], Any], calls: list[str], seen: Callable[[], dict] | None) -> None:
        self.fn, self.calls, self.seen = fn, calls, seen
        self.outputs: Any = None
        self.first_saw: dict | None = None
        self.replays = 0

    def replay(self) -> Any:
        self.calls.append("replay")
        if self.seen is not None:
            now = self.seen()
            self.first_saw = now if self.first_saw is None else self.first_saw
            assert now == self.first_saw, [k for k in self.first_saw if now.get(k) != self.first_saw[k]]
        made = self.fn()
        if self.replays == 0:
            self.outputs = made
        else:
            copy_into(self.outputs, made)
        self.replays += 1
        return self.outputs


class StandIns:
    """The CUDA control flow of a :class:`GraphCapture` on the CPU: a warm-up step runs on the current
    stream, a capture returns a :class:`StandInGraph`; every warm-up, capture, replay and eager step is
    listed in :attr:`calls`.

    Args:
        graphs: The helper whose flow to run.
        monkeypatch: Undoes the stand-ins.
        seen: What a replay reads (the identities of the tensors its capture saw), checked at every replay.
    """

    def __init__(
        self, graphs: GraphCapture, monkeypatch: pytest.MonkeyPatch, seen: Callable[[], dict] | None = None
    ) -> None:
        self.calls: list[str] = []
        eager = graphs.eager

        @contextlib.contextmanager
        def side_stream() -> Iterator[None]:
            self.calls.append("warm-up")
            yield

        def new_graph(fn: Callable[[], Any]) -> StandInGraph:
            self.calls.append("capture")
            return StandInGraph(fn, self.calls, seen)

        monkeypatch.setattr(graphs, "enabled", True)
        monkeypatch.setattr(graphs, "_side_stream", side_stream)
        monkeypatch.setattr(graphs, "_new_graph", new_graph)
        monkeypatch.setattr(graphs, "eager", lambda body: self.calls.append("eager") or eager(body))

    def take(self) -> list[str]:
        calls = list(self.calls)
        self.calls.clear()  # in place: the stand-in graphs append to it
        return calls


CAPTURE = ["capture", "replay", "capture", "replay"]
"""A captured step of two pieces: each captured and replayed once."""
REPLAY = ["replay", "replay"]


class Toy:
    """A step of two pieces with host work between, as the rollout's: ``doubled = 2 x``; the host writes its
    count of steps into ``offset``; ``total = doubled + offset``. Returns (doubled, total)."""

    def __init__(self, graphs: GraphCapture) -> None:
        self.graphs = graphs
        self.x = torch.zeros(3)
        self.offset = torch.zeros(())
        self.host_steps = 0
        self.capturing: list[bool] = []
        self.fail_after_first_piece = False

    def body(self, piece: Piece) -> tuple[torch.Tensor, torch.Tensor]:
        self.capturing.append(self.graphs.capturing)
        doubled = piece(lambda: self.x * 2)
        if self.fail_after_first_piece:
            raise ValueError("the host's part failed")
        self.host_steps += 1
        self.offset.fill_(self.host_steps)
        return doubled, piece(lambda: doubled + self.offset)

    def step(self, value: float, run: Callable | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """One step with ``x`` set to ``value`` in place; checks the outputs against the step's math."""
        self.x.fill_(value)
        doubled, total = (run or self.graphs.run)(self.body)
        assert torch.equal(doubled, torch.full_like(self.x, 2.0 * value)), doubled
        assert torch.equal(total, torch.full_like(self.x, 2.0 * value + self.host_steps)), total
        return doubled, total


def test_a_step_warms_up_then_is_captured_once_then_replays_the_captures_tensors(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    graphs = GraphCapture("cpu")
    stand_ins, toy = StandIns(graphs, monkeypatch), Toy(graphs)
    outputs = [toy.step(float(value)) for value in range(WARMUP_STEPS + 3)]
    assert stand_ins.take() == ["warm-up"] * WARMUP_STEPS + CAPTURE + REPLAY * 2
    assert toy.host_steps == WARMUP_STEPS + 3  # the host's part runs at every step
    assert toy.capturing == [False] * WARMUP_STEPS + [True, False, False]
    captured = outputs[WARMUP_STEPS]
    for replayed in outputs[WARMUP_STEPS + 1 :]:  # the capture's tensors, holding each replay's values
        assert all(r is c for r, c in zip(replayed, captured, strict=True))
    assert graphs.captured() and len(graphs.graphs[None]) == 2 and graphs.warmup_left() == 0


def test_each_key_warms_up_and_is_captured_apart(monkeypatch: pytest.MonkeyPatch) -> None:
    graphs = GraphCapture("cpu")
    stand_ins, toy = StandIns(graphs, monkeypatch), Toy(graphs)
    for _ in range(WARMUP_STEPS):
        toy.step(1.0, lambda body: graphs.run(body, key=32))
    toy.step(2.0, lambda body: graphs.run(body, key=16))
    assert graphs.warmup_left(32) == 0 and graphs.warmup_left(16) == WARMUP_STEPS - 1
    toy.step(3.0, lambda body: graphs.run(body, key=32))
    assert stand_ins.take() == ["warm-up"] * (WARMUP_STEPS + 1) + CAPTURE
    assert list(graphs.graphs) == [32] and graphs.warmup_left(16) == WARMUP_STEPS - 1


def test_invalidate_warms_up_and_captures_again(monkeypatch: pytest.MonkeyPatch) -> None:
    graphs = GraphCapture("cpu")
    stand_ins, toy = StandIns(graphs, monkeypatch), Toy(graphs)
    first = [toy.step(1.0) for _ in range(WARMUP_STEPS + 2)][-1]
    graphs.keep.append("a capture's handle")
    graphs.invalidate()
    assert not graphs.captured() and graphs.warmup_left() == WARMUP_STEPS and graphs.keep == []
    toy.x = torch.zeros(5)  # another shape, which the old graphs could not read
    stand_ins.take()
    again = [toy.step(4.0) for _ in range(WARMUP_STEPS + 2)]
    assert stand_ins.take() == ["warm-up"] * WARMUP_STEPS + CAPTURE + REPLAY
    assert again[-1][0].shape == (5,) and all(a is not b for a, b in zip(again[-1], first, strict=True))
    assert all(a is b for a, b in zip(again[-1], again[-2], strict=True))  # the new capture's tensors


def test_an_eager_step_amid_the_replays_never_stands_in_for_a_replays_outputs(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The eager step's outputs are its own; the next replay hands out the capture's tensors with its own
    values (a helper that handed out the last step's outputs would freeze them at the eager step's)."""
    graphs = GraphCapture("cpu")
    stand_ins, toy = StandIns(graphs, monkeypatch), Toy(graphs)
    toy.step(0.0, graphs.eager)  # before the capture: not a warm-up step
    assert graphs.warmup_left() == WARMUP_STEPS
    replayed = [toy.step(1.0) for _ in range(WARMUP_STEPS + 2)][-1]
    stand_ins.take()
    eager = toy.step(7.0, graphs.eager)
    assert all(e is not r for e, r in zip(eager, replayed, strict=True))
    assert torch.equal(replayed[0], torch.full((3,), 2.0))  # the eager step wrote nothing of the graphs'
    after = toy.step(9.0)  # checks 18 and 18 + the host's count, not the eager step's 14
    assert all(a is r for a, r in zip(after, replayed, strict=True))
    assert stand_ins.take() == ["eager", *REPLAY]  # the graphs kept: no warm-up, no capture


def test_a_capture_that_fails_leaves_no_graphs(monkeypatch: pytest.MonkeyPatch) -> None:
    graphs = GraphCapture("cpu")
    stand_ins, toy = StandIns(graphs, monkeypatch), Toy(graphs)
    for _ in range(WARMUP_STEPS):
        toy.step(1.0)
    toy.fail_after_first_piece = True
    with pytest.raises(ValueError, match="the host's part failed"):
        toy.step(1.0)
    assert not graphs.captured() and not graphs.capturing and graphs.warmup_left() == WARMUP_STEPS
    toy.fail_after_first_piece = False
    stand_ins.take()
    toy.step(2.0)
    assert stand_ins.take() == ["warm-up"]


def test_a_replayed_step_runs_the_pieces_of_its_capture(monkeypatch: pytest.MonkeyPatch) -> None:
    graphs = GraphCapture("cpu")
    StandIns(graphs, monkeypatch)
    toy = Toy(graphs)
    for _ in range(WARMUP_STEPS + 1):
        toy.step(1.0)
    with pytest.raises(RuntimeError, match="the 2 pieces of its capture, and ran fewer"):
        graphs.run(lambda piece: piece(lambda: toy.x))
    with pytest.raises(RuntimeError, match="the 2 pieces of its capture, and ran more"):
        graphs.run(lambda piece: [piece(lambda: toy.x) for _ in range(3)])


def test_on_the_cpu_every_step_runs_eagerly() -> None:
    graphs = GraphCapture("cpu")
    toy = Toy(graphs)
    outputs = [toy.step(float(value)) for value in range(WARMUP_STEPS + 2)]
    assert not graphs.enabled and graphs.stream is None and not graphs.captured()
    assert toy.capturing == [False] * (WARMUP_STEPS + 2)
    assert all(a is not b for a, b in zip(outputs[-1], outputs[-2], strict=True))  # each step's own


def test_a_captured_graph_replays_into_the_tensors_of_its_capture() -> None:
    class Graph:
        replays = 0

        def replay(self) -> None:
            self.replays += 1

    outputs = (torch.zeros(2),)
    graph = CapturedGraph(Graph(), outputs)
    assert graph.replay() is outputs and graph.replay() is outputs and graph.graph.replays == 2
