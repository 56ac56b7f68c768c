"""The endurance evaluation: the paper's headline scenario in simulation.

Flat ground, a payload on the back, a constant forward command, and overheat protection as on the
robot: the first motor to reach the protection temperature (T_max, 60 C by default) stops that robot and
ends its run. A fall ends it too. The statistics are taken over the time each robot was walking.

    python -m legged_thermal.eval.endurance --policy resources/policies/a1_thermal/policy.pt --json

The last line of ``--json`` output is one JSON object (see :func:`summarise`).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

WINDOW_STEPS = 50
"""Forward velocity is averaged over this many control steps (1 s, a few strides) for the tracking error."""
POLICY_HELP = (
    "exported policy.pt, or a shipped policy's name (a1_baseline, a1_thermal); default: a1_thermal when "
    "shipped, else a1_baseline"
)


def policy_path(arg: str | None) -> Path:
    """The ``policy.pt`` that a ``--policy`` argument names (see :data:`POLICY_HELP`)."""
    from legged_thermal.resources import default_policy, shipped_policy

    if arg is None:
        return default_policy()
    if "/" not in arg and not arg.endswith(".pt"):
        return shipped_policy(arg)
    return Path(arg)


@dataclass(frozen=True)
class Scenario:
    """What the robots are asked to do."""

    minutes: float = 30.0
    """Simulated duration [min]."""
    payload: float = 3.0
    """Payload mass on the back [kg]."""
    payload_com: tuple[float, float, float] = (0.0, 0.0, 0.03)
    """Shift of the trunk's centre of mass by the payload [m] (3 kg strapped on top of a 4.7 kg trunk)."""
    command: tuple[float, float, float] = (1.0, 0.0, 0.0)
    """v_x, v_y [m/s], yaw rate [rad/s]."""
    ambient: float = 25.0
    """Ambient temperature [C]."""
    init_temp: float = 35.0
    """Initial temperature of every motor and the PC [C]."""
    t_protect: float | None = None
    """Protection temperature [C]; None = the policy's T_max."""
    num_envs: int = 16
    """Robots evaluated in parallel (different noise seeds)."""
    warmup_s: float = 3.0
    """Start-up time excluded from the tracking statistics [s]."""
    seed: int = 0
    """Seed of the simulator and sensor noise."""
    stop_when_all_stopped: bool = True
    """End early once every robot has stopped."""


class Tally:
    """Per-env running sums (float64) over the steps each robot was walking, after warm-up."""

    def __init__(self, n: int, device: Any) -> None:
        import torch

        def zeros(*shape: int) -> Any:
            return torch.zeros(n, *shape, device=device, dtype=torch.float64)

        self.steps, self.vx, self.height, self.pitch = zeros(), zeros(), zeros(), zeros()
        self.vx_abs_err, self.vx_abs_err_instant = zeros(), zeros()
        self.tau_sq = zeros(12)
        self.vx_window = zeros(WINDOW_STEPS)
        """Forward velocity of the last WINDOW_STEPS steps, a ring buffer [m/s]."""


def scenario_overrides(scenario: Scenario) -> list[str]:
    """Config overrides that turn a training task into the evaluation scenario."""
    from legged_thermal.envs.randomisation import RANDOMISATION_TERMS

    vx, vy, yaw = scenario.command
    return [
        f"env.num_envs={scenario.num_envs}",
        f"seed={scenario.seed}",
        'sim.terrain="plane"',
        f"env.episode_length_s={scenario.minutes * 60.0 + 60.0}",
        f"env.commands.lin_vel_x=[{vx}, {vx}]",
        f"env.commands.lin_vel_y=[{vy}, {vy}]",
        f"env.commands.ang_vel_yaw=[{yaw}, {yaw}]",
        "env.commands.resample_time_s=0.0",
        "env.commands.standing_fraction=0.0",
        "env.commands.small_command_threshold=0.0",
        f"env.thermal.initial_temperature={scenario.init_temp}",
        f"env.thermal.ambient={scenario.ambient}",
        *[f"randomisation.{name}.enabled=false" for name in RANDOMISATION_TERMS.names()],
    ]


def make_env(task: str, scenario: Scenario, device: str, backend: str = "newton", extra: list[str] = ()):
    """The env of ``task`` set up for ``scenario``, with the payload on."""
    import torch

    from legged_thermal.config import build
    from legged_thermal.envs.a1_thermal import A1ThermalEnv
    from legged_thermal.envs.config import TaskConfig
    from legged_thermal.envs.tasks import TASKS

    cfg = build(TaskConfig, TASKS.get(task).files(), [*scenario_overrides(scenario), *extra])
    env = A1ThermalEnv(cfg, device=device, backend=backend)
    env.payload_mass[:] = scenario.payload
    env.com_offset[:] = torch.tensor(scenario.payload_com, device=env.device)
    env.sim.set_payload(env.all_envs, env.payload_mass, env.com_offset)
    return env


def run(
    env: Any,
    policy: Callable,
    scenario: Scenario,
    *,
    t_protect: float,
    telemetry: Any = None,
    log_every: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """Run ``policy`` in ``env`` for the scenario; return :func:`summarise`'s statistics."""
    import torch

    n, dev, dt = env.num_envs, env.device, env.dt
    num_steps = round(scenario.minutes * 60.0 / dt)
    warmup_steps = round(scenario.warmup_s / dt)
    stopped = torch.zeros(n, dtype=torch.bool, device=dev)
    tripped = torch.zeros(n, dtype=torch.bool, device=dev)
    fell = torch.zeros(n, dtype=torch.bool, device=dev)
    stop_step = torch.full((n,), num_steps, dtype=torch.long, device=dev)
    max_temperature = env.thermal.motor_temperature.clone()
    tally = Tally(n, dev)
    obs = env.get_observations()
    start, next_report = time.perf_counter(), 60.0
    for step in range(num_steps):
        with torch.inference_mode():
            actions = policy(obs["policy"])
        obs, _, dones, extras = env.step(actions)
        temperature = env.thermal.motor_temperature
        walking = ~stopped
        newly_fell = walking & dones & ~extras["time_outs"]
        over = walking & ~newly_fell & (temperature >= t_protect).any(dim=1)
        fell |= newly_fell
        tripped |= over
        now_stopped = newly_fell | over
        stop_step = torch.where(now_stopped, torch.full_like(stop_step, step + 1), stop_step)
        stopped |= now_stopped
        active = walking & ~newly_fell
        max_temperature = torch.where(
            active.unsqueeze(1), torch.maximum(max_temperature, temperature), max_temperature
        )
        tally.vx_window[:, step % WINDOW_STEPS] = env.sim.base_lin_vel_b[:, 0]
        if step >= max(warmup_steps, WINDOW_STEPS):
            _accumulate(tally, env, active & ~over, scenario.command[0])
        if telemetry is not None and step % log_every == 0:
            telemetry.log_step((step + 1) * dt, env.snapshot())
        sim_s = (step + 1) * dt
        if progress and sim_s >= next_report:
            next_report += 60.0
            print(
                f"  {sim_s / 60:5.1f} min  walking {int(walking.sum())}/{n}  "
                f"max T {float(temperature.max()):5.1f} C  wall {time.perf_counter() - start:6.1f} s",
                flush=True,
            )
        if scenario.stop_when_all_stopped and step % 50 == 0 and bool(stopped.all()):
            break
    return summarise(env, scenario, tally, tripped, fell, stop_step, max_temperature, t_protect)


def _accumulate(tally: Tally, env: Any, mask: Any, vx_cmd: float) -> None:
    import torch

    sim = env.sim
    m = mask.double()
    vx = sim.base_lin_vel_b[:, 0].double()
    g = sim.projected_gravity_b.double()
    tally.steps += m
    tally.vx += m * vx
    tally.vx_abs_err += m * torch.abs(vx_cmd - tally.vx_window.mean(dim=1))
    tally.vx_abs_err_instant += m * torch.abs(vx_cmd - vx)
    tally.tau_sq += m.unsqueeze(1) * sim.torque_rms.double() ** 2
    tally.height += m * sim.base_height.double()
    tally.pitch += m * torch.atan2(g[:, 0], -g[:, 2])


def summarise(
    env: Any,
    scenario: Scenario,
    tally: Tally,
    tripped: Any,
    fell: Any,
    stop_step: Any,
    max_temperature: Any,
    t_protect: float,
) -> dict[str, Any]:
    """The result: times to protection, temperatures, tracking, torques and posture while walking.

    Keys: ``minutes_to_protection`` (median over envs, a robot that never tripped counting as longer than
    the run; null when the median robot did not trip), ``minutes_to_protection_per_env`` (null where it
    did not trip), ``tripped``, ``falls``, ``hottest_motor``, ``max_temperature_C`` per motor,
    ``vx_mean``, ``vx_error_mean`` [m/s] (mean |v_x^cmd - v_x| of the 1 s moving average of v_x, so the
    velocity swing within a stride is not counted as error), ``vx_error_instant_mean`` (the same of the
    raw v_x), ``torque_rms_Nm`` per joint,
    ``base_height_mean_m``, ``pitch_mean_rad`` (positive = nose down).
    """
    import torch

    names = list(env.sim.joint_names)
    minutes = (stop_step.double() * env.dt / 60.0).cpu()
    per_env = [float(m) if bool(t) else None for m, t in zip(minutes, tripped.cpu(), strict=True)]
    ranked = sorted(float(m) if bool(t) else math.inf for m, t in zip(minutes, tripped.cpu(), strict=True))
    median = ranked[(len(ranked) - 1) // 2]
    steps = tally.steps.sum().clamp(min=1.0)
    motor_max = max_temperature.max(dim=0).values.cpu()
    hottest = names[int(torch.argmax(max_temperature.mean(dim=0)))]
    tau_rms = torch.sqrt(tally.tau_sq.sum(dim=0) / steps).cpu()
    return {
        "minutes_to_protection": None if math.isinf(median) else round(median, 3),
        "minutes_to_protection_per_env": [None if m is None else round(m, 3) for m in per_env],
        "tripped": int(tripped.sum()),
        "falls": int(fell.sum()),
        "num_envs": env.num_envs,
        "minutes": scenario.minutes,
        "t_protect_C": t_protect,
        "hottest_motor": hottest,
        "max_temperature_C": {n: round(float(t), 2) for n, t in zip(names, motor_max, strict=True)},
        "vx_command": scenario.command[0],
        "vx_mean": round(float(tally.vx.sum() / steps), 4),
        "vx_error_mean": round(float(tally.vx_abs_err.sum() / steps), 4),
        "vx_error_instant_mean": round(float(tally.vx_abs_err_instant.sum() / steps), 4),
        "torque_rms_Nm": {n: round(float(t), 3) for n, t in zip(names, tau_rms, strict=True)},
        "base_height_mean_m": round(float(tally.height.sum() / steps), 4),
        "pitch_mean_rad": round(float(tally.pitch.sum() / steps), 4),
        "walking_minutes_mean": round(float(tally.steps.mean()) * env.dt / 60.0, 3),
    }


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", help=POLICY_HELP)
    p.add_argument("--minutes", type=float, default=30.0, help="simulated minutes (default 30)")
    p.add_argument("--payload", type=float, default=3.0, help="payload on the back [kg] (default 3)")
    p.add_argument("--vx", type=float, default=1.0, help="forward command [m/s] (default 1.0)")
    p.add_argument("--ambient", type=float, default=25.0, help="ambient temperature [C] (default 25)")
    p.add_argument("--init-temp", type=float, default=35.0, help="initial motor temperature [C] (default 35)")
    p.add_argument("--t-protect", type=float, help="protection temperature [C] (default: the policy's T_max)")
    p.add_argument("--num-envs", type=int, default=16, help="robots (default 16)")
    p.add_argument("--device", help="cuda or cpu (default: cuda when present)")
    p.add_argument(
        "--backend",
        choices=("newton", "mujoco"),
        help="simulator: newton (Warp, batched) or mujoco (plain MuJoCo, CPU only); "
        "default mujoco on the CPU, newton otherwise",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--mcap", help="write telemetry of env 0 to this MCAP file")
    p.add_argument("--mcap-every", type=int, default=5, help="log every N-th control step (default 5)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="task config override")
    p.add_argument("--json", action="store_true", help="print the result as one JSON line, last")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from legged_thermal.eval.policy import load_policy_for_eval, open_telemetry
    from legged_thermal.interrupts import interrupt_on_sigterm
    from legged_thermal.provenance import run_info
    from legged_thermal.train import default_device

    interrupt_on_sigterm()
    device = args.device or default_device()
    backend = args.backend or ("mujoco" if device.startswith("cpu") else "newton")
    scenario = Scenario(
        minutes=args.minutes,
        payload=args.payload,
        command=(args.vx, 0.0, 0.0),
        ambient=args.ambient,
        init_temp=args.init_temp,
        t_protect=args.t_protect,
        num_envs=args.num_envs,
        seed=args.seed,
    )
    source = policy_path(args.policy)
    env, policy, spec = load_policy_for_eval(source, scenario, device, extra=args.set, backend=backend)
    t_protect = scenario.t_protect if scenario.t_protect is not None else float(spec["t_max_C"])
    print(
        f"endurance: {source} on {device} ({backend}), {scenario.num_envs} envs, "
        f"{scenario.minutes:g} min, {scenario.payload:g} kg, v_x {args.vx:g} m/s, "
        f"protection at {t_protect:g} C"
    )
    start = time.perf_counter()
    with open_telemetry(args.mcap, env) as telemetry:
        result = run(
            env, policy, scenario, t_protect=t_protect, telemetry=telemetry, log_every=args.mcap_every
        )
    result["wall_s"] = round(time.perf_counter() - start, 1)
    result["policy"] = str(source)
    result["backend"] = backend
    result["scenario"] = {
        "payload_kg": scenario.payload,
        "ambient_C": scenario.ambient,
        "init_temp_C": scenario.init_temp,
    }
    result["run_info"] = run_info(device, scenario.seed)
    if args.mcap:
        print(f"telemetry written to {args.mcap}")
    mtp = result["minutes_to_protection"]
    print(
        f"minutes to protection (median): {mtp if mtp is not None else 'none within the run'}; "
        f"tripped {result['tripped']}/{env.num_envs}, falls {result['falls']}, "
        f"hottest {result['hottest_motor']}, "
        f"v_x {result['vx_mean']:.3f} m/s (error {result['vx_error_mean']:.3f})"
    )
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
