"""The endurance evaluation: the paper's headline scenario in simulation.

Flat ground (``--terrain rough``: the training heightfield), a payload on the back, a constant forward
command, and overheat protection as on the robot: the first motor to reach the protection temperature
(the policy's T_max, ``t_max_C`` of its ``policy.json``) stops that robot and ends its run. A fall ends
it too. The statistics are taken over the time each robot was walking.

    python -m legged_thermal.eval.endurance --policy resources/policies/a1_thermal/policy.pt --json

The last line of ``--json`` output is one JSON object: the statistics of
:func:`legged_thermal.eval.scenario.summarise` and the run's policy, backend, scenario, wall time and
provenance (``run_info``).
"""

from __future__ import annotations

import argparse
import json
import time

from legged_thermal.eval.scenario import POLICY_HELP, TERRAINS, Scenario, default_backend, policy_path


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    from legged_thermal.sim import BACKENDS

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
    p.add_argument("--mcap-every", type=int, default=5, help="log every N-th control step (default 5)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="task config override")
    p.add_argument("--json", action="store_true", help="print the result as one JSON line, last")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from legged_thermal.device import default_device
    from legged_thermal.eval.scenario import load_policy_for_eval, open_telemetry, run
    from legged_thermal.interrupts import interrupt_on_sigterm
    from legged_thermal.provenance import run_info

    interrupt_on_sigterm()
    device = args.device or default_device()
    backend = args.backend or default_backend(device)
    scenario = Scenario(
        minutes=args.minutes,
        payload=args.payload,
        command=(args.vx, 0.0, 0.0),
        ambient=args.ambient,
        init_temp=args.init_temp,
        t_protect=args.t_protect,
        num_envs=args.num_envs,
        seed=args.seed,
        backend=backend,
        terrain=args.terrain,
    )
    source = policy_path(args.policy)
    env, policy, spec = load_policy_for_eval(source, scenario, device, extra=args.set)
    t_protect = scenario.t_protect if scenario.t_protect is not None else float(spec["t_max_C"])
    print(
        f"endurance: {source} on {device} ({backend}), {scenario.num_envs} envs, "
        f"{scenario.minutes:g} min, {scenario.payload:g} kg, v_x {args.vx:g} m/s, "
        f"protection at {t_protect:g} C" + (", rough ground" if scenario.terrain == "rough" else "")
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
        "terrain": scenario.terrain,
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
