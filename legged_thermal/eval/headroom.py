"""How much a policy's torques must drop for its motors to stay under T_max: the thermal headroom.

    python -m legged_thermal.eval.headroom docs/results/a1_baseline-endurance.json [--json]

Reads an endurance result (``python -m legged_thermal.eval.endurance --json``: its RMS torque per motor
and its scenario), scales those torques by a range of factors, all motors alike and the front legs only,
and replays each as a constant input through the thermal network from the scenario's initial and ambient
temperatures: minutes until the first motor reaches the protection temperature (None: not within the
horizon). Joint speeds are taken as zero (the friction heat, 0.2 N m x |speed|, is a few percent of the
Joule heat at these torques), so the times are slightly optimistic. This answers "what must a
thermal-aware policy change" before training one: e.g. the shipped baseline needs its front legs'
torques about a quarter lower.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import torch

from legged_thermal.cli import ArgumentParser, positive_float, run_main
from legged_thermal.errors import InputError
from legged_thermal.eval.calibrate import minutes_to_protection_grid

FACTORS = (1.0, 0.95, 0.9, 0.85, 0.8, 0.75, 0.7, 0.65, 0.6)
"""Torque scale factors tried [-]."""
FRONT_LEGS = ("FR_", "FL_")


def torque_headroom(
    params: Any,
    torque_rms: dict[str, float],
    *,
    init_temp: float,
    ambient: float,
    t_protect: float,
    minutes: float = 30.0,
    factors: tuple[float, ...] = FACTORS,
    dt: float = 1.0,
) -> dict[str, dict[str, float | None]]:
    """Minutes to protection for the torques scaled by each factor, all motors and front legs only.

    Args:
        params: thermal parameters (motor names and Joule coefficient).
        torque_rms: RMS torque per motor name [N m]; every motor of ``params`` must be present.
        init_temp, ambient, t_protect: the scenario [C].
        minutes: horizon of the replay [min].
        factors: torque scale factors.
        dt: replay step [s] (the network's zero-order hold is exact for a constant input).

    Returns:
        ``{"all_motors": {factor: minutes or None}, "front_legs": {...}}``, factors as strings.

    Raises:
        KeyError: If a motor of the network has no torque.
    """
    missing = [name for name in params.motor_names if name not in torque_rms]
    if missing:
        raise KeyError(f"torque_rms has no value for the motors {missing}; it has {sorted(torque_rms)}")
    tau = torch.tensor([torque_rms[name] for name in params.motor_names], dtype=torch.float32)
    front = torch.tensor([name.startswith(FRONT_LEGS) for name in params.motor_names])
    cases = {"all_motors": torch.ones_like(front), "front_legs": front}
    scale = torch.tensor(factors, dtype=torch.float32).view(-1, 1)
    result: dict[str, dict[str, float | None]] = {}
    for case, scaled in cases.items():
        trace = (tau * torch.where(scaled, scale, 1.0)).unsqueeze(0)  # (1 step, one env per factor, M)
        first = minutes_to_protection_grid(
            params, trace, torch.zeros_like(trace), (params.joule_coeff,), minutes=minutes,
            init_temp=init_temp, ambient=ambient, t_protect=t_protect, dt=dt,
        )[0]  # fmt: skip
        result[case] = {
            f"{f:g}": (None if math.isinf(m) else float(m)) for f, m in zip(factors, first, strict=True)
        }
    return result


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    from legged_thermal.provenance import run_info
    from legged_thermal.thermal import load_thermal_params

    p = ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "endurance_json", type=Path, help="result of `python -m legged_thermal.eval.endurance --json`"
    )
    p.add_argument("--minutes", type=positive_float, default=30.0, help="horizon (default 30)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON line, last")
    args = p.parse_args(argv)
    try:
        endurance = json.loads(args.endurance_json.read_text())
        torque_rms, scenario = endurance["torque_rms_Nm"], endurance["scenario"]
        t_protect = float(endurance["t_protect_C"])
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise InputError(
            f"{args.endurance_json}: expected an endurance result with 'torque_rms_Nm', 'scenario' and "
            f"'t_protect_C' (python -m legged_thermal.eval.endurance --json): {error!r}"
        ) from None
    if None in torque_rms.values():
        raise InputError(
            f"{args.endurance_json}: its torque_rms_Nm are null (no robot walked past the warm-up); expected "
            "the torques of a run"
        )
    params = load_thermal_params()
    headroom = torque_headroom(
        params, torque_rms, init_temp=float(scenario["init_temp_C"]), ambient=float(scenario["ambient_C"]),
        t_protect=t_protect, minutes=args.minutes,
    )  # fmt: skip
    print(f"{args.endurance_json}: minutes until a motor reaches {t_protect:g} C, torques scaled by f")
    print(f"  {'f':>5}  {'all motors':>12}  {'front legs':>12}")
    for f in headroom["all_motors"]:
        cells = [headroom[case][f] for case in ("all_motors", "front_legs")]
        text = [f"{m:12.2f}" if m is not None else f"{'> ' + format(args.minutes, 'g'):>12}" for m in cells]
        print(f"  {f:>5}  {text[0]}  {text[1]}")
    if args.json:
        result = {"source": str(args.endurance_json), "t_protect_C": t_protect, **headroom}
        print(json.dumps({**result, "run_info": run_info("cpu")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(run_main(main))
