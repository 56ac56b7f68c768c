"""Loading a policy together with the environment it expects, for play and the evaluations."""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from legged_thermal.eval.endurance import Scenario, make_env


def load_policy_for_eval(
    policy_path: Path,
    scenario: Scenario,
    device: str,
    *,
    extra: list[str] = (),  # type: ignore[assignment]
    backend: str = "newton",
) -> tuple[Any, Callable, dict[str, Any]]:
    """(env, policy, spec) for an exported ``policy.pt``: the env of the policy's task in ``scenario``.

    The policy's ``policy.json`` must match the env's observation layout, or this raises.
    """
    from legged_thermal.learning.export import load_exported_policy, read_policy_spec

    task = read_policy_spec(policy_path)[1].get("task", "a1_thermal")
    env = make_env(task, scenario, device, backend=backend, extra=extra)
    module, spec = load_exported_policy(policy_path, env.policy_spec())
    module = module.to(env.device)
    return env, module, spec


def load_checkpoint_for_eval(
    checkpoint: Path, task: str, scenario: Scenario, device: str, *, backend: str = "newton"
) -> tuple[Any, Callable, dict[str, Any]]:
    """(env, policy, spec) for a training checkpoint of ``task``."""
    from legged_thermal.learning.runner import load_inference_policy

    env = make_env(task, scenario, device, backend=backend)
    policy = load_inference_policy(env, env.cfg.train, checkpoint, device=str(env.device))
    return env, policy, env.policy_spec()


@contextlib.contextmanager
def open_telemetry(path: str | Path | None, env: Any, env_ids: list[int] = (0,)) -> Iterator[Any]:  # type: ignore[assignment]
    """A :class:`RobotTelemetry` writing ``path`` for ``env_ids`` (closed on exit), or None."""
    if path is None:
        yield None
        return
    from legged_thermal.provenance import run_info
    from legged_thermal.telemetry import McapWriter, RobotTelemetry

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    metadata = {"run_info": json.dumps(run_info(str(env.device), env.cfg.seed))}
    with McapWriter(path, metadata=metadata) as writer:
        yield RobotTelemetry(writer, list(env.sim.joint_names), list(env.sim.body_names), list(env_ids))
