"""Tests of legged_thermal.learning's runner, checkpoints, export, time budget, console and logging on CPU,
with the tiny fake environment of learning_fakes."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch
from learning_fakes import FRAME, HISTORY, FakeEnv, small_cfg
from tensordict import TensorDict

from legged_thermal.learning.checkpoint import (
    CheckpointError,
    SpecMismatchError,
    latest_checkpoint,
    load_checkpoint,
    save_checkpoint,
)
from legged_thermal.learning.config import TrainConfig
from legged_thermal.learning.export import export_policy, load_exported_policy
from legged_thermal.learning.runner import make_runner, train


def test_train_writes_checkpoint_export_and_logs(tmp_path: Path) -> None:
    env = FakeEnv()
    calls: list[tuple[int, dict[str, float]]] = []
    result = train(
        env,
        small_cfg(),
        tmp_path,
        export_spec=env.policy_spec(),
        on_iteration=lambda i, s: calls.append((i, s)),
    )
    assert [i for i, _ in calls] == [0, 1]
    scalars = calls[-1][1]
    for tag in (
        "Loss/hio_vel_mse",
        "Loss/hio_swap",
        "Loss/hio_vel_error_mps",
        "Perf/total_fps",
        "Loss/value",
    ):
        assert math.isfinite(scalars[tag]), tag
    assert "thermal/max_temperature" in scalars
    assert result.checkpoint == tmp_path / "model_1.pt" and result.checkpoint.is_file()
    assert latest_checkpoint(tmp_path) == tmp_path / "model_1.pt"
    assert result.next_iteration == 2
    assert {"policy.pt", "policy.json", "policy.onnx"} <= {p.name for p in (tmp_path / "exported").iterdir()}
    assert list(tmp_path.glob("events.out.tfevents*"))
    assert (tmp_path / "train_config.json").is_file()
    assert not list(tmp_path.glob(".*tmp"))  # no temporary files left behind


def _state(runner) -> dict:
    alg = runner.alg
    return {
        "actor": alg.actor.state_dict(),
        "critic": alg.critic.state_dict(),
        "optimizer": alg.optimizer.state_dict()["state"],
        "hio_optimizer": alg.encoder.optimizer.state_dict()["state"],
        "lr": alg.learning_rate,
    }


def _assert_equal(a: object, b: object) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            _assert_equal(a[key], b[key])
    elif isinstance(a, torch.Tensor):
        assert torch.equal(a, b)
    else:
        assert a == b


def test_resume_restores_state_and_continues_at_next_iteration(tmp_path: Path) -> None:
    env = FakeEnv()
    first = train(env, small_cfg(max_iterations=2), tmp_path / "a", export_spec=env.policy_spec())
    saved = _state(first.runner)
    assert saved["hio_optimizer"] and saved["optimizer"]  # both Adams have moments to restore

    resumed = make_runner(env, small_cfg(max_iterations=4), None, policy_spec=env.policy_spec())
    resumed.load(first.checkpoint)
    _assert_equal(_state(resumed), saved)
    assert resumed.current_learning_iteration == 2

    calls: list[int] = []
    result = train(
        env,
        small_cfg(max_iterations=4),
        tmp_path / "b",
        resume_from=first.checkpoint,
        export_spec=env.policy_spec(),
        on_iteration=lambda i, s: calls.append(i),
    )
    assert calls == [2, 3]
    assert result.checkpoint == tmp_path / "b" / "model_3.pt"
    assert load_checkpoint(result.checkpoint)["iter"] == 3


def test_init_from_takes_the_networks_of_another_task(tmp_path: Path) -> None:
    env = FakeEnv()
    baseline_spec = env.policy_spec() | {"task": "baseline"}
    thermal_spec = env.policy_spec() | {"task": "thermal"}
    first = train(env, small_cfg(max_iterations=2), tmp_path / "a", export_spec=baseline_spec)
    stored = load_checkpoint(first.checkpoint)

    with pytest.raises(SpecMismatchError, match=r"spec\.task"):  # a resume must be of the same task
        make_runner(env, small_cfg(), None, policy_spec=thermal_spec).load(first.checkpoint)
    calls: list[int] = []
    result = train(
        env,
        small_cfg(max_iterations=0),
        tmp_path / "b",
        init_from=first.checkpoint,
        export_spec=thermal_spec,
        on_iteration=lambda i, s: calls.append(i),
    )
    assert calls == [] and result.next_iteration == 0  # iterations start fresh
    _assert_equal(result.runner.alg.actor.state_dict(), stored["actor_state_dict"])
    _assert_equal(result.runner.alg.critic.state_dict(), stored["critic_state_dict"])
    # The Adams go on too (fresh ones would move every weight by the full learning rate at once)
    _assert_equal(result.runner.alg.optimizer.state_dict(), stored["optimizer_state_dict"])
    _assert_equal(result.runner.alg.encoder.optimizer.state_dict(), stored["hio_optimizer_state_dict"])
    assert result.runner.alg.learning_rate == stored["optimizer_state_dict"]["param_groups"][0]["lr"]

    weights_only = {k: v for k, v in stored.items() if "optimizer" not in k}
    save_checkpoint(tmp_path / "weights.pt", weights_only)
    with pytest.raises(CheckpointError, match="no optimiser state"):
        train(
            env,
            small_cfg(max_iterations=0),
            tmp_path / "e",
            init_from=tmp_path / "weights.pt",
            export_spec=thermal_spec,
        )

    other_obs = env.policy_spec() | {
        "task": "thermal",
        "obs_names": ["x", *env.policy_spec()["obs_names"][1:]],
    }
    with pytest.raises(SpecMismatchError, match=r"spec\.obs_names"):  # only the task may differ
        train(
            env,
            small_cfg(max_iterations=0),
            tmp_path / "c",
            init_from=first.checkpoint,
            export_spec=other_obs,
        )
    with pytest.raises(ValueError, match="not both"):
        train(
            env,
            small_cfg(),
            tmp_path / "d",
            resume_from=first.checkpoint,
            init_from=first.checkpoint,
            export_spec=baseline_spec,
        )


def test_exported_policy_matches_actor(tmp_path: Path) -> None:
    env = FakeEnv()
    cfg = small_cfg()
    cfg = TrainConfig(policy=type(cfg.policy)(actor_obs_normalization=True), runner=cfg.runner)
    runner = make_runner(env, cfg, None)
    actor = runner.alg.get_policy()
    actor.update_normalization(
        TensorDict({"policy": 3.0 * torch.randn(64, HISTORY * FRAME) + 1.0}, batch_size=[64])
    )
    with torch.no_grad():
        for p in actor.encoder.history_encoder.parameters():  # make sure the encoder output matters
            p.add_(0.1 * torch.randn_like(p))
    actor.eval()
    policy_path = export_policy(actor, env.policy_spec(), tmp_path)
    module, spec = load_exported_policy(policy_path, env.policy_spec())
    assert spec["obs_dim"] == HISTORY * FRAME and spec["has_encoder"]
    history = torch.randn(32, HISTORY * FRAME)
    obs = TensorDict({"policy": history}, batch_size=[32])
    with torch.no_grad():
        expected = actor(obs)
        exported = module(history)
        velocity = module.estimate_velocity(history)
    torch.testing.assert_close(exported, expected, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(velocity, actor.estimate_velocity(obs), rtol=1e-5, atol=1e-6)
    onnx_reference = pytest.importorskip("onnx.reference")
    session = onnx_reference.ReferenceEvaluator(str(tmp_path / "policy.onnx"))
    (onnx_actions,) = session.run(None, {"obs_history": history.numpy()})
    torch.testing.assert_close(torch.from_numpy(onnx_actions), expected, rtol=1e-4, atol=1e-5)
    # Without the encoder the actions would differ: the export really contains it
    with torch.no_grad():
        zeroed = torch.jit.load(str(policy_path))
        for p in zeroed.history_encoder.parameters():
            p.zero_()
        assert not torch.allclose(zeroed(history), expected)


def test_checkpoint_errors_are_clear(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"model_7\.pt does not exist.*none"):
        load_checkpoint(tmp_path / "model_7.pt")
    (tmp_path / "garbage.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="not a legged_thermal checkpoint or is corrupt"):
        load_checkpoint(tmp_path / "garbage.pt")

    env = FakeEnv()
    result = train(env, small_cfg(max_iterations=1), tmp_path, export_spec=env.policy_spec())
    with pytest.raises(FileNotFoundError, match=r"model_0\.pt"):
        load_checkpoint(tmp_path / "model_9.pt")  # lists what exists
    data = result.checkpoint.read_bytes()
    (tmp_path / "truncated.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(tmp_path / "truncated.pt")
    save_checkpoint(tmp_path / "plain.pt", {"actor_state_dict": {}})
    with pytest.raises(CheckpointError, match="not a legged_thermal checkpoint"):
        load_checkpoint(tmp_path / "plain.pt")

    other_spec = env.policy_spec() | {"obs_names": ["renamed", *env.policy_spec()["obs_names"][1:]]}
    runner = make_runner(env, small_cfg(), None, policy_spec=other_spec)
    with pytest.raises(SpecMismatchError, match=r"spec\.obs_names: stored"):
        runner.load(result.checkpoint)


def test_exported_policy_spec_errors(tmp_path: Path) -> None:
    env = FakeEnv()
    runner = make_runner(env, small_cfg(), None)
    export_policy(runner.alg.get_policy(), env.policy_spec(), tmp_path)
    wrong = env.policy_spec() | {"history_length": 5, "obs_names": ["x"]}
    with pytest.raises(
        SpecMismatchError, match=r"policy\.json history_length: stored 6 != expected 5"
    ) as info:
        load_exported_policy(tmp_path / "policy.pt", wrong)
    assert "obs_names" in str(info.value)
    (tmp_path / "policy.json").unlink()
    with pytest.raises(FileNotFoundError, match=r"policy\.json is missing"):
        load_exported_policy(tmp_path)


def test_time_budget_stops_with_a_checkpoint_and_resumes(tmp_path: Path) -> None:
    env = FakeEnv()
    first = train(
        env, small_cfg(max_iterations=50, max_minutes=1e-6), tmp_path, export_spec=env.policy_spec()
    )
    assert first.next_iteration == 1  # stopped after the first iteration that exceeded the budget
    assert latest_checkpoint(tmp_path) == tmp_path / "model_0.pt"
    assert (tmp_path / "exported" / "policy.pt").is_file()  # exported at the stop, too
    second = train(
        env,
        small_cfg(max_iterations=3),
        tmp_path,
        resume_from=first.checkpoint,
        export_spec=env.policy_spec(),
    )
    assert (second.first_iteration, second.next_iteration) == (1, 3)


def test_episode_statistics_match_rsl_rl_without_a_host_sync_per_step(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The logger's deferred bookkeeping gives rsl-rl's episode returns and lengths, in rsl-rl's order,
    and finds the finished episodes without ``nonzero()`` during the steps."""
    from types import SimpleNamespace

    from rsl_rl.utils.logger import Logger

    from legged_thermal.learning.logger import IterationLogger

    args = (None, {"algorithm": {}}, {}, 5, False, 1, 0, "cpu")
    reference, deferred = Logger(*args), IterationLogger(*args)
    for logger in (reference, deferred):
        logger.writer = SimpleNamespace()  # "rank 0 with a writer" for process_env_step
    generator = torch.Generator().manual_seed(0)
    steps = [
        (torch.randn(5, generator=generator), torch.rand(5, generator=generator) < 0.3) for _ in range(40)
    ]
    for rewards, dones in steps:
        reference.process_env_step(rewards, dones.float(), {"log": {}})
    with monkeypatch.context() as patch:
        patch.setattr(torch.Tensor, "nonzero", lambda *a, **k: pytest.fail("nonzero() in a step"))
        for rewards, dones in steps:
            deferred.process_env_step(rewards, dones.float(), {"log": {}})
    assert len(deferred.rewbuffer) == 0  # nothing reaches the host before the iteration is logged
    deferred.episodes.flush()
    assert len(reference.rewbuffer) > 10
    assert list(deferred.rewbuffer) == pytest.approx(list(reference.rewbuffer))
    assert list(deferred.lenbuffer) == list(reference.lenbuffer)
    assert torch.allclose(deferred.cur_reward_sum, reference.cur_reward_sum)
    assert torch.equal(deferred.cur_episode_length, reference.cur_episode_length)
    assert len(deferred.ep_extras) == len(reference.ep_extras) == 40


def test_the_private_rsl_rl_state_is_checked_by_name() -> None:
    """rsl_mirror's logger check passes on rsl-rl's own Logger and names an attribute that a release dropped
    or retyped."""
    from collections import deque

    from rsl_rl.utils.logger import Logger

    from legged_thermal.learning.rsl_mirror import check_logger

    logger = Logger(None, {"algorithm": {}}, {}, 5, False, 1, 0, "cpu")
    check_logger(logger)  # rsl-rl-lib 5.5.1, as installed
    del logger.rewbuffer
    with pytest.raises(RuntimeError, match=r"Logger\.rewbuffer is missing, expected a deque"):
        check_logger(logger)
    logger.rewbuffer, logger.cur_reward_sum = deque(), [0.0] * 5
    with pytest.raises(RuntimeError, match=r"Logger\.cur_reward_sum is a list, expected a Tensor"):
        check_logger(logger)


def test_the_iteration_s_extras_log_rsl_rl_s_values_with_one_host_copy(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """The env ``log`` means that the logger writes are rsl-rl's own, bit for bit (0-d and (N,) tensors,
    Python numbers, a bool tensor, a key missing from some steps), and reach the host in one copy."""
    from rsl_rl.utils import LogWriter
    from rsl_rl.utils.logger import Logger

    from legged_thermal.learning.logger import IterationLogger, ScalarRecorder
    from legged_thermal.learning.rsl_mirror import step_means_on_host

    class Writer(LogWriter):
        def __init__(self) -> None:
            self.scalars: dict[str, float] = {}

        def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
            self.scalars[tag] = float(scalar_value)

    def steps() -> list[dict]:
        generator = torch.Generator().manual_seed(3)
        out = []
        for i in range(24):
            step = {
                "reward/track": torch.rand((), generator=generator) * 1e-3,
                "per_env/speed": torch.randn(5, generator=generator),
                "flag/overflow": torch.rand(5, generator=generator) < 0.5,
                "plain": 0.1 * i,
            }
            if i % 3:
                step["sometimes/count"] = torch.tensor(float(i))
            out.append(step)
        return out

    cfg = {"algorithm": {}, "num_steps_per_env": 24}
    args = (str(tmp_path), cfg, {}, 5, False, 1, 0, "cpu")  # a LogWriter's log_dir is searched for videos
    scalars: dict[str, float] = {}
    reference = Logger(*args)
    ours = IterationLogger(*args, console="quiet", on_iteration=lambda it, logged: scalars.update(logged))
    reference.writer, ours.writer = Writer(), ScalarRecorder(Writer())
    reference.ep_extras, ours.ep_extras = steps(), steps()
    log_args = {
        "loss_dict": {"value": 0.5},
        "learning_rate": 1e-3,
        "action_std": torch.ones(12),
        "rnd_weight": None,
    }
    reference.log(0, 0, 1, 1.0, 1.0, **log_args)
    ours.log(0, 0, 1, 1.0, 1.0, **log_args)
    capsys.readouterr()
    extras = {
        k: v for k, v in reference.writer.scalars.items() if k.split("/")[0] not in ("Perf", "Loss", "Policy")
    }
    assert len(extras) == 5 and all(scalars[tag] == value for tag, value in extras.items())
    assert ours.ep_extras == [] and ours.device == "cpu"
    copies: list[torch.Tensor] = []
    original_cpu = torch.Tensor.cpu
    monkeypatch.setattr(torch.Tensor, "cpu", lambda t, *a, **k: copies.append(t) or original_cpu(t, *a, **k))
    means = step_means_on_host(steps(), "cpu")
    assert len(copies) == 1 and list(means) == [
        "reward/track",
        "per_env/speed",
        "flag/overflow",
        "plain",
        "sometimes/count",
    ]
    assert all(m.device.type == "cpu" and m.dim() == 0 for m in means.values())


def test_the_scalar_recorder_passes_every_call_on_and_keeps_the_iteration_scalars() -> None:
    from rsl_rl.utils import LogWriter

    from legged_thermal.learning.logger import ScalarRecorder

    class Writer(LogWriter):
        def __init__(self) -> None:
            self.calls: list[tuple] = []

        def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
            self.calls.append((tag, scalar_value, global_step))

        def save_model(self, model_path: str, it: int) -> None:
            self.calls.append(("save_model", model_path, it))

        def stop(self) -> None:
            self.calls.append(("stop",))

    inner = Writer()
    recorder = ScalarRecorder(inner)
    recorder.add_scalar("Loss/value", torch.tensor(0.5), 3)
    recorder.add_scalar("Train/mean_reward/time", 2.0, 17)  # against wall time: passed on, not recorded
    recorder.save_model("model_3.pt", 3)
    assert recorder.take() == {"Loss/value": 0.5}
    assert recorder.take() == {}
    recorder.stop()
    assert inner.calls[0][0] == "Loss/value" and inner.calls[1:] == [
        ("Train/mean_reward/time", 2.0, 17),
        ("save_model", "model_3.pt", 3),
        ("stop",),
    ]


def test_the_console_eta_ends_at_the_time_budget() -> None:
    """With a time budget the ETA is the earlier of the iterations' and the budget's end."""
    import time

    from legged_thermal.learning.logger import IterationLogger

    logger = IterationLogger(None, {"algorithm": {}}, {}, 5, False, 1, 0, "cpu")
    logger.elapsed_s = 10.0  # 10 s for the first iteration: 99 more take 990 s
    assert logger.line(0, 0, 100, {}).endswith("ETA 0:16:30")
    logger.deadline = time.monotonic() + 120.5
    assert logger.line(0, 0, 100, {}).endswith("ETA 0:02:00")
    logger.deadline = time.monotonic() - 5.0  # past: nothing left
    assert logger.line(0, 0, 100, {}).endswith("ETA 0:00:00")
