"""Report on a thermal parameter file: ``python -m legged_thermal.thermal [--json] [--params PATH]``.

Prints gamma_T (eq. 8), the network's time constants, the rest temperatures and how long the calf
motors take to reach T_max under constant torque. With ``--json`` the last line is one JSON object with
the keys ``gamma_T``, ``time_constants_s``, ``rest_temperatures_C``, ``minutes_to_tmax`` (and a few more).
T_max and the eq. 8 reference are :class:`~legged_thermal.thermal.cbf.CBFConfig`'s defaults, a task's
``env.thermal.barrier`` unless the task sets it.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

from legged_thermal.cli import ArgumentParser, run_main

CALF_TORQUES = (6.0, 8.0, 10.0, 12.0)
"""Constant calf RMS torques of the heating scenarios [N m]; thigh 0.6x, hip 0.3x."""
THIGH_SHARE, HIP_SHARE = 0.6, 0.3
START_TEMPERATURE = 35.0  # [C] all motors and the PC
AMBIENT = 25.0  # [C]
HORIZON = 7200.0  # [s] "never" beyond this
REPORT_STEP = 1.0  # [s] step of the heating simulation (the ZOH is exact at any step)


def build_report(params_path: str | None = None) -> dict[str, Any]:
    """The report as a JSON-ready dict."""
    import torch

    from .network import ThermalNetwork, time_constants
    from .params import load_thermal_params

    params = load_thermal_params(params_path)
    m = params.num_motors
    network = ThermalNetwork(params, 1, "cpu", dtype=torch.float64)
    rest = network.steady_state(torch.zeros(m), torch.zeros(m), AMBIENT)
    return {
        "params": params.note,
        "joule_coeff": params.joule_coeff,
        "gamma_T": network.gamma_T,
        "gamma_T_reference": dataclasses.asdict(network.cbf),
        "cbf_reference_rate_K_per_min": dict(
            zip(params.motor_names, network.cbf_reference_rate.tolist(), strict=True)
        ),
        "time_constants_s": time_constants(params).tolist(),
        "rest_temperatures_C": dict(zip(params.node_names, rest.tolist(), strict=True)),
        "minutes_to_tmax": _minutes_to_tmax(params, network.cbf.t_max),
    }


def _minutes_to_tmax(params: Any, t_max: float) -> dict[str, float | None]:
    """Minutes until the first calf motor reaches t_max for each calf torque; None if not in HORIZON."""
    import torch

    from .network import ThermalNetwork

    share = {"hip": HIP_SHARE, "thigh": THIGH_SHARE, "calf": 1.0}
    kinds = params.node_kinds
    weights = torch.tensor([share.get(kinds[name], 1.0) for name in params.motor_names], dtype=torch.float64)
    calves = [i for i, name in enumerate(params.motor_names) if kinds[name] == "calf"]
    calves = calves or list(range(params.num_motors))  # a network without calf motors: all motors
    count = len(CALF_TORQUES)
    network = ThermalNetwork(params, count, "cpu", dt=REPORT_STEP, dtype=torch.float64)
    every_env = torch.ones(count, dtype=torch.bool)
    network.reset(every_env, torch.full((count,), START_TEMPERATURE), torch.full((count,), AMBIENT))
    tau = torch.tensor(CALF_TORQUES, dtype=torch.float64)[:, None] * weights
    speed = torch.zeros_like(tau)
    steps = round(HORIZON / REPORT_STEP)
    hottest_calf = torch.empty(steps + 1, count, dtype=torch.float64)  # [C] per step and scenario
    hottest_calf[0] = network.motor_temperature[:, calves].amax(dim=1)
    for k in range(1, steps + 1):
        network.step(tau, speed)
        hottest_calf[k] = network.motor_temperature[:, calves].amax(dim=1)
    reached: list[float | None] = []
    for trace in hottest_calf.T:
        above = torch.nonzero(trace >= t_max)
        if len(above) == 0 or int(above[0]) == 0:
            reached.append(None if len(above) == 0 else 0.0)
            continue
        k = int(above[0])  # first sample at or above t_max: interpolate inside the step before it
        fraction = float((t_max - trace[k - 1]) / (trace[k] - trace[k - 1]))
        reached.append((k - 1 + fraction) * REPORT_STEP / 60.0)
    return {f"{t:g}": r for t, r in zip(CALF_TORQUES, reached, strict=True)}


def _print_report(report: dict[str, Any]) -> None:
    print(f"thermal network: {report['params']}")
    print(f"joule_coeff: {report['joule_coeff']:.4g} W/(N m)^2")
    ref = report["gamma_T_reference"]
    print(
        f"gamma_T (eq. 8): {report['gamma_T']:.4f} 1/min  (nodes at {ref['t_clip_max']} C, ambient "
        f"{ref['reference_ambient']} C, constant heat {'on' if ref['include_constant_heat'] else 'off'}, "
        f"T_max {ref['t_max']} C)"
    )
    print("time constants [s]: " + ", ".join(f"{t:.0f}" for t in report["time_constants_s"]))
    print(f"rest temperatures at zero torque, ambient {AMBIENT} C:")
    for name, value in report["rest_temperatures_C"].items():
        print(f"  {name:10s} {value:6.2f} C")
    print(
        f"minutes until a calf motor reaches T_max from {START_TEMPERATURE} C "
        f"(thigh {THIGH_SHARE}x, hip {HIP_SHARE}x the calf torque, zero joint speed):"
    )
    for torque, minutes in report["minutes_to_tmax"].items():
        text = f"{minutes:.2f} min" if minutes is not None else f"not within {HORIZON / 60:.0f} min"
        print(f"  calf {torque:>3s} N m: {text}")


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    parser = ArgumentParser(prog="python -m legged_thermal.thermal", description=__doc__.splitlines()[0])
    parser.add_argument("--params", default=None, help="thermal TOML file (default: the packaged A1 file)")
    parser.add_argument("--json", action="store_true", help="print the report as JSON on the last line")
    args = parser.parse_args(argv)
    report = build_report(args.params)
    _print_report(report)
    if args.json:
        from legged_thermal.provenance import run_info

        print(json.dumps({**report, "run_info": run_info("cpu")}, allow_nan=False))


if __name__ == "__main__":
    raise SystemExit(run_main(main))
