"""The endurance evaluation: the paper's headline scenario in simulation.

Flat ground (``--terrain rough``: the training heightfield), a payload on the back, a constant forward
command, and overheat protection as on the robot: the first motor to reach the protection temperature
(the policy's T_max, ``t_max_C`` of its ``policy.json``) stops that robot and ends its run. A fall ends
it too. The statistics are taken over the time each robot was walking.

    python -m legged_thermal.eval.endurance --policy resources/policies/a1_thermal/policy.pt --json

The last line of ``--json`` output is one JSON object: the statistics of
:func:`legged_thermal.scenario.tally.summarise` and the run's policy, backend, scenario, wall time and
provenance (``run_info``); :func:`evaluate` is that run, for :mod:`legged_thermal.eval.sim2sim` too.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from legged_thermal.cli import POLICY_HELP, policy_path
from legged_thermal.scenario.config import TERRAINS, THERMAL_SCALES, Scenario
from legged_thermal.sim import default_backend


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    from legged_thermal.cli import (
        ArgumentParser,
        add_governor_arguments,
        device_name,
        finite_float,
        non_negative_float,
        positive_float,
        positive_int,
    )
    from legged_thermal.progress import add_quiet_argument
    from legged_thermal.sim import BACKENDS

    p = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", help=POLICY_HELP)
    p.add_argument("--minutes", type=positive_float, default=30.0, help="simulated minutes (default 30)")
    p.add_argument(
        "--payload", type=non_negative_float, default=3.0, help="payload on the back [kg] (default 3)"
    )
    p.add_argument("--vx", type=finite_float, default=1.0, help="forward command [m/s] (default 1.0)")
    p.add_argument("--ambient", type=finite_float, default=25.0, help="ambient temperature [C] (default 25)")
    p.add_argument(
        "--init-temp", type=finite_float, default=35.0, help="initial motor temperature [C] (default 35)"
    )
    p.add_argument(
        "--t-protect", type=finite_float, help="protection temperature [C] (default: the policy's T_max)"
    )
    p.add_argument(
        "--joule-scale",
        type=positive_float,
        default=1.0,
        help="factor on every motor's Joule coefficient: motors that heat faster (> 1) or slower than the "
        "model (default 1)",
    )
    p.add_argument(
        "--capacitance-scale",
        type=positive_float,
        default=1.0,
        help="factor on every motor's heat capacity (default 1)",
    )
    p.add_argument(
        "--ambient-resistance-scale",
        type=positive_float,
        default=1.0,
        help="factor on every motor's thermal resistance to the ambient (default 1)",
    )
    p.add_argument("--num-envs", type=positive_int, default=16, help="robots (default 16)")
    p.add_argument("--device", type=device_name, help="cuda or cpu (default: cuda when present)")
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        help="simulator: newton (Warp, batched) or mujoco (plain MuJoCo, CPU only); "
        "default mujoco on the CPU, newton otherwise",
    )
    p.add_argument(
        "--terrain",
        choices=TERRAINS,
        default="flat",
        help="flat (default) or rough: the training heightfield (+-2 cm noise, 2 %% slopes), periodic, "
        "robots moved back by whole periods at its edge",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--mcap", help="write telemetry of env 0 to this MCAP file")
    p.add_argument(
        "--mcap-every", type=positive_int, default=5, help="log every N-th control step (default 5)"
    )
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="task config override")
    add_governor_arguments(p)
    p.add_argument("--json", action="store_true", help="print the result as one JSON line, last")
    add_quiet_argument(p)
    return p.parse_args(argv)


def evaluate(
    source: Path,
    scenario: Scenario,
    device: str,
    *,
    extra: list[str] = (),  # type: ignore[assignment]
    mcap: str | None = None,
    mcap_every: int = 5,
    progress: bool | None = False,
) -> dict[str, Any]:
    """The endurance result of the exported policy ``source`` in ``scenario`` on ``device``.

    Args:
        source: ``policy.pt`` (its ``policy.json`` beside it).
        scenario: The run; the protection temperature defaults to the policy's ``t_max_C``.
        device: Where the env runs.
        extra: Further task config overrides (``--set``).
        mcap: Telemetry of env 0 to this MCAP file, or None.
        mcap_every: Log every N-th control step.
        progress: Show a progress bar (:class:`~legged_thermal.progress.SimProgress`); None: when stderr
            is a terminal.

    Returns:
        The statistics of :func:`legged_thermal.scenario.tally.summarise` and the run's ``wall_s``,
        ``policy``, ``backend``, ``scenario`` (payload, ambient, initial temperature, terrain, robot, the
        thermal scalings of :data:`~legged_thermal.scenario.config.THERMAL_SCALES` and the Joule coefficient
        ``joule_coeff`` [W/(N m)^2] they give) and ``run_info``.
    """
    from legged_thermal.eval.scenario import load_policy_for_eval, open_telemetry, run
    from legged_thermal.progress import SimProgress
    from legged_thermal.provenance import run_info

    env, policy, spec = load_policy_for_eval(source, scenario, device, extra=extra)
    t_protect = scenario.t_protect if scenario.t_protect is not None else float(spec["t_max_C"])
    scales = {name: getattr(scenario, name) for name in THERMAL_SCALES}
    print(
        f"endurance: {source} on {device} ({scenario.backend}), {scenario.num_envs} envs, "
        f"{scenario.minutes:g} min, {scenario.payload:g} kg, v_x {scenario.vx:g} m/s, "
        f"protection at {t_protect:g} C, ambient {scenario.ambient:g} C"
        + (", rough ground" if scenario.terrain == "rough" else "")
        + (f", robot model {scenario.robot}" if scenario.robot != "a1" else "")
        + "".join(f", {name} {factor:g}" for name, factor in scales.items() if factor != 1.0)
        + (", thermal governor on" if scenario.governor is not None else "")
    )
    start = time.perf_counter()
    bar = SimProgress(scenario.minutes * 60.0, desc="endurance", enabled=progress)
    governed = scenario.governor is not None
    with open_telemetry(mcap, env, governor=governed) as telemetry, bar:
        result = run(
            env,
            policy,
            scenario,
            t_protect=t_protect,
            telemetry=telemetry,
            log_every=mcap_every,
            progress=bar,
        )
    result["wall_s"] = round(time.perf_counter() - start, 1)
    result["policy"] = str(source)
    result["backend"] = scenario.backend
    result["scenario"] = {
        "payload_kg": scenario.payload,
        "ambient_C": scenario.ambient,
        "init_temp_C": scenario.init_temp,
        "terrain": scenario.terrain,
        "robot": scenario.robot,
        **scales,
        "joule_coeff": round(env.thermal.params.joule_coeff * scenario.joule_scale, 6),
    }
    result["run_info"] = run_info(device, scenario.seed)
    if mcap:
        print(f"telemetry written to {mcap}")
    return result


def summary_line(result: dict[str, Any]) -> str:
    """One line of an :func:`evaluate` result: protection, falls, hottest motor, tracking."""
    n = result["num_envs"]

    def stopped(count: int, median: float | None) -> str:
        return f"{count}/{n}" + ("" if median is None else f" (median {median} min)")

    line = (
        f"tripped protection {stopped(result['tripped'], result['minutes_to_protection'])}, "
        f"fell {stopped(result['falls'], result['minutes_to_fall'])}, "
        f"hottest {result['hottest_motor']}, "
        f"v_x {_number(result['vx_mean'])} m/s (error {_number(result['vx_error_mean'])}), "
        f"yaw rate {_number(result['yaw_rate_mean'])} rad/s (error {_number(result['yaw_rate_error_mean'])})"
    )
    if result.get("curve"):
        line += " - walks a curve"
    if result.get("governor") is not None:
        from legged_thermal.eval.governed import summary_text

        line += f"; {summary_text(result['governor'])}"
    return line


def _number(value: float | None) -> str:
    """A statistic for the summary line: 3 decimals, or ``n/a`` (null: no robot walked past warm-up)."""
    return "n/a" if value is None else f"{value:.3f}"


def print_result(result: dict[str, Any], *, as_json: bool) -> None:
    """Print the :func:`summary_line` of ``result``, and with ``as_json`` the result as one JSON line."""
    print(summary_line(result))
    if as_json:
        print(json.dumps(result))


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from legged_thermal.device import default_device
    from legged_thermal.interrupts import interrupt_on_sigterm
    from legged_thermal.thermal.governor import governor_config

    governor = governor_config(args)
    interrupt_on_sigterm()
    device = args.device or default_device()
    scenario = Scenario(
        minutes=args.minutes,
        payload=args.payload,
        command=(args.vx, 0.0, 0.0),
        ambient=args.ambient,
        init_temp=args.init_temp,
        t_protect=args.t_protect,
        num_envs=args.num_envs,
        seed=args.seed,
        backend=args.backend or default_backend(device),
        terrain=args.terrain,
        joule_scale=args.joule_scale,
        capacitance_scale=args.capacitance_scale,
        ambient_resistance_scale=args.ambient_resistance_scale,
        governor=governor,
    )
    result = evaluate(
        policy_path(args.policy),
        scenario,
        device,
        extra=args.set,
        mcap=args.mcap,
        mcap_every=args.mcap_every,
        progress=False if args.quiet else None,
    )
    print_result(result, as_json=args.json)
    return 0


if __name__ == "__main__":
    from legged_thermal.cli import run_main

    raise SystemExit(run_main(main))
