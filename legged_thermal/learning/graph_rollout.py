"""The training rollout's env step as CUDA graphs, switched on by ``env.graph_step``
(:class:`~legged_thermal.envs.config.EnvConfig`): :class:`GraphStepEnv`, an ``rsl_rl.env.VecEnv`` around
the env whose ``step`` replays each control step's torch work, captured once, with nothing read to the host
per step.

The runner (:class:`~legged_thermal.learning.runner.ResumableRunner`) hands rsl-rl this env in place of
the env itself, and rsl-rl's own loop collects the rollout: the algorithm's ``act`` and
``process_env_step`` (the policy's inference and the storage write) and the logger's ``process_env_step``
(:class:`~legged_thermal.learning.rsl_mirror.DeferredEpisodeStats`) run eagerly around the replays, none of
them reading the host, so the host runs ahead of the device and their launches overlap its work. A step is
:class:`~legged_thermal.envs.a1_thermal.A1ThermalEnv`'s pieces:

1. host: the env's clocks (step counter, curricula, interval randomisation clocks) and the reset-mode
   randomisation draws, staged for the step (each term draws from its own generator, so the samples are
   those of the eager step; the curriculum changes their range every step, which a graph would freeze);
2. graph A: the env's action bookkeeping and joint targets, from the actions copied into a static buffer;
3. the simulator's step: its own Warp graph (``sim.use_cuda_graph``), launched on the same stream;
4. graph B: the thermal network, commands, terminations, rewards, masked resets (Warp's reset kernels
   captured with torch's, as an external capture), observation history and a NaN flag.

Why two torch graphs around the simulator's graph, and not one graph of everything: MuJoCo-Warp's solver
loop is a conditional (while) node, which Warp builds by pausing and resuming the stream capture; that
gives the capture a new id, and torch's allocator routes a capture's allocations into its graph's pool by
that id, so the torch work after the solver would allocate outside the pool. Nesting the simulator's graph
(a graph launch inside a capture) is not allowed either, and a Warp capture of the torch work would freeze
its random numbers and leave torch's allocator unaware of the capture. (One graph would be possible with
``graph_conditional`` off in MuJoCo-Warp, which unrolls every solver iteration.)

What a replay cannot do runs on the host between the graphs, or the step runs eagerly: a step in which an
interval randomisation term is due (every ``interval_s``; the joint terms refresh the solver's model) runs
eagerly in the env's order. Tensors that the step assigns anew (``env.history``, ``env.commands``, the
randomisation means ...) are copied back into the tensors the graphs read (:class:`StateCarry`), as are
those that outside code replaced between steps (``init_at_random_ep_len``'s episode lengths); a capture
whose Python changed host state (a counter, a flag such as ``sim._model_changes`` from a reset-mode payload
term) fails naming it, as such a step cannot be replayed. The graphs' random draws come from the env's
generators, registered with the graphs. The outputs handed out are copies (a replay overwrites the graph's
own), so that they stay valid as an eager env's do: the policy's storage reads the observations it acted on
after the step, and the logger keeps each step's ``log``.

The graphs' life cycle is :class:`~legged_thermal.learning.graph_capture.GraphCapture`'s: on CUDA the first
:data:`~legged_thermal.learning.graph_capture.WARMUP_STEPS` steps run eagerly on a side stream (real steps),
the next is captured (and replayed), every later one replayed, and a step replayed hands out graph B's
outputs, never those of an eager step before it; a reshaped env tensor captures again. Every
``rollout_steps`` steps (the runner's rollout) the env waits for the device once: it reads its NaN flag
(in place of rsl-rl's per-step check, three host reads a step) or synchronises, so that rsl-rl's collection
time is the rollout's. On the CPU the same steps run eagerly: the tests check that they give the eager
rollout's storage and logs, read nothing to the host, and (through stand-ins for the graphs) keep every
tensor a capture saw in place.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from legged_thermal.learning.graph_capture import GraphCapture, Piece
from legged_thermal.learning.graph_state import StateCarry, host_changes, state_objects, warp_on_torch_stream

ENV_PIECES = ("apply_actions", "read_physics", "advance_clocks", "finish_step", "randomisation", "sim")
"""What :class:`GraphStepEnv` needs of the env (:class:`~legged_thermal.envs.a1_thermal.A1ThermalEnv`'s)."""

StepOutputs = tuple[TensorDict, torch.Tensor, torch.Tensor, dict]
"""``VecEnv.step``'s (observations, rewards (N,), dones (N,), extras)."""


def _device(device: str | torch.device) -> torch.device:
    """``device`` with its index (``cuda`` is the current CUDA device)."""
    device = torch.device(device)
    if device.type == "cuda" and device.index is None:
        return torch.device("cuda", torch.cuda.current_device())
    return device


class GraphStepEnv(VecEnv):
    """The env with each control step run as two CUDA graphs around the simulator's (see the module doc).

    Every other attribute is the env's (``num_envs``, ``cfg``, ``policy_spec()`` ...); assigning
    ``episode_length_buf`` assigns the env's.

    Args:
        env: The env (its step split into :data:`ENV_PIECES`).
        rollout_steps: Steps per rollout, after each of which the env waits for the device (reading the
            NaN flag with ``check_nan``); None: never (a caller that synchronises itself).
        check_nan: Raise after a rollout in which an observation or a reward was NaN.
    """

    def __init__(self, env: Any, *, rollout_steps: int | None = None, check_nan: bool = False) -> None:
        missing = [name for name in ENV_PIECES if not hasattr(env, name)]
        if missing:
            raise ValueError(
                f"env.graph_step needs an env whose step is split into {', '.join(ENV_PIECES)} "
                f"(A1ThermalEnv's); {type(env).__name__} lacks {', '.join(missing)}: set env.graph_step=false"
            )
        self.env = env
        self.rollout_steps = rollout_steps
        self.check_nan = check_nan
        self.device = _device(env.device)
        self.carry = StateCarry(state_objects(env))
        generators = [
            g for g in vars(env).values() if isinstance(g, torch.Generator) and g.device.type == "cuda"
        ]
        self.graphs = GraphCapture(self.device, generators=generators, warp=True)
        """Graphs A and B of the step (on the CPU every step runs eagerly)."""
        self.actions = torch.zeros(env.num_envs, env.num_actions, device=self.device)
        """The actions graph A reads (each step's are copied in)."""
        self.nan = torch.zeros((), dtype=torch.bool, device=self.device)
        """Whether an observation or reward was NaN since the last rollout's end."""
        self.steps_taken = 0

    def __getattr__(self, name: str) -> Any:
        if name == "env":  # not set yet (copying, unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.env, name)

    @property
    def episode_length_buf(self) -> torch.Tensor:
        """The env's episode lengths (N,)."""
        return self.env.episode_length_buf

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        self.env.episode_length_buf = value  # copied into the tensor the graphs read at the next step

    def get_observations(self) -> TensorDict:
        """The env's observations, copied (the env's own change in place at the next step)."""
        return self.env.get_observations().clone()

    def step(self, actions: torch.Tensor) -> StepOutputs:
        """One control step: replayed, or run eagerly (CPU, warm-up, interval randomisation due)."""
        env = self.env
        self.put_back_replaced_tensors()
        self.actions.copy_(actions)
        with warp_on_torch_stream(self.device):
            try:
                if env.randomisation.interval_due():
                    outputs = self.graphs.eager(self._step_in_env_order)
                else:
                    outputs = self.graphs.run(self._graphed_step)
            finally:
                env.randomisation.unstage()
        outputs = self._copy_outputs(outputs)
        self.steps_taken += 1
        if self.rollout_steps is not None and self.steps_taken % self.rollout_steps == 0:
            self._wait_for_device()
        return outputs

    def put_back_replaced_tensors(self) -> None:
        """Put back the env tensors that outside code replaced since the last step, and drop the graphs if
        one could not be put back (another shape)."""
        if self.carry.carry(strict=False) and self.graphs.captured():
            self.graphs.invalidate()

    # ------------------------------------------------------------------------------------------ pieces

    def _host(self) -> None:
        """The host's part: the env's clocks, then the reset-mode draws of this step."""
        env = self.env
        env.advance_clocks()
        env.randomisation.stage("reset", env.num_envs, self.device)

    def _part_a(self) -> None:
        """Graph A: the env's action bookkeeping."""
        self.env.apply_actions(self.actions)
        self.carry.carry()

    def _physics(self) -> None:
        self.env.sim.step(self.env.joint_targets)

    def _part_b(self, between: Callable[[], None] | None = None) -> StepOutputs:
        """Graph B: the rest of the env's step and the NaN flag; ``between`` runs after the thermal step."""
        env = self.env
        physics = env.read_physics()
        if between is not None:
            between()
        outputs = env.finish_step(physics)
        obs, rewards = outputs[:2]
        if self.check_nan:
            self.nan |= torch.stack(
                [*(torch.isnan(t).any() for t in obs.values()), torch.isnan(rewards).any()]
            ).any()
        self.carry.carry()
        return outputs

    def _graphed_step(self, piece: Piece) -> StepOutputs:
        """The step as the graphs run it (eagerly on the CPU): the host's part, graph A, the simulator,
        graph B."""
        if self.graphs.capturing:
            self.carry.track()  # tensors the warm-up steps added (lazily made buffers, new dict entries)
        self._host()
        self._host_unchanged(piece, self._part_a)
        self._physics()
        return self._host_unchanged(piece, self._part_b)

    def _step_in_env_order(self, piece: Piece) -> StepOutputs:
        """The step in the env's own order, run eagerly when an interval term is due: its effects (the
        host's part) must follow the thermal step as in ``env.step``."""
        piece(self._part_a)
        self._physics()
        return piece(lambda: self._part_b(self._host))

    def _host_unchanged(self, piece: Piece, fn: Callable[[], Any]) -> Any:
        """``piece(fn)``; at the capture, raises if that changed host state (its replays would not)."""
        if not self.graphs.capturing:
            return piece(fn)
        before = self.carry.host_state()
        outputs = piece(fn)
        changes = host_changes(before, self.carry.host_state())
        if changes:
            raise RuntimeError(
                "env.graph_step: the captured step changes host state, which its replays would not: "
                f"{'; '.join(changes)}. Run the randomisation term behind it at startup or on an interval, "
                "or set env.graph_step=false."
            )
        return outputs

    def _copy_outputs(self, outputs: StepOutputs) -> StepOutputs:
        """Copies of this step's outputs (the next replay overwrites the graph's), the ``log`` entries as
        0-d views of one stacked tensor.

        Raises:
            ValueError: A ``log`` entry that is not one number on the env's device.
        """
        obs, rewards, dones, extras = outputs
        log = extras.get("log", {})
        for key, value in log.items():
            if not isinstance(value, torch.Tensor) or value.device != self.device or value.numel() != 1:
                raise ValueError(f"env.graph_step: log entry {key!r} must be one number on {self.device}")
        copied = {k: v.clone() if isinstance(v, torch.Tensor) else v for k, v in extras.items() if k != "log"}
        if log:
            values = torch.stack([value.reshape(()) for value in log.values()])
            copied["log"] = dict(zip(log, values.unbind(), strict=True))
        return obs.clone(), rewards.clone(), dones.clone(), copied

    def _wait_for_device(self) -> None:
        """Wait for the device once: read the NaN flag (``check_nan``) or synchronise (CUDA)."""
        if self.check_nan:
            found = bool(self.nan)  # the rollout's one host read
            self.nan.zero_()
            if found:
                raise ValueError(
                    "The environment returned NaN in an observation or reward during the rollout (a bug in "
                    "its step() or reset())."
                )
        elif self.graphs.enabled:
            torch.cuda.synchronize(self.device)
