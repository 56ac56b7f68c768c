"""Sim-to-sim: an exported policy on an A1 model authored outside this project (the paper's Gazebo check).

The endurance scenario (:mod:`legged_thermal.eval.endurance`: 3 kg payload, 1 m/s, overheat protection,
the project's thermal network) in plain MuJoCo on MuJoCo Menagerie's ``unitree_a1``
(``resources/robots/a1_menagerie/``): its collision shapes, soft condim-6 feet, self-collision, joint
friction loss (0.2 N m) and armature, and solver options (elliptic cone, impratio 100, Euler), loaded as
its README says (:func:`legged_thermal.sim.mujoco_model.build_model`: its position servos and their
derivative term, the joint damping, replaced by the controller of ``policy.json``).

The robot is driven by ``policy.json`` alone, as a user with only the export would drive it:

- the controller, from its entries (:func:`~legged_thermal.scenario.config.controller_overrides`): the
  PD gains, torque limit, physics step and control period, and
  ``joint_pos = default_joint_pos + action_scale * action``;
- the observations are the env's, and must be what ``policy.json`` describes: joint names and order,
  default pose, layout, offsets, scales and history (checked on loading; a difference is an error);
- the model's joints are matched to ``policy.json``'s ``joint_names`` by name (``FR_hip_joint`` is
  ``FR_hip``), contacts to feet, trunk and thighs by body.

    python -m legged_thermal.eval.sim2sim --policy a1_thermal --minutes 30 --json
    python -m legged_thermal.eval.sim2sim --policy a1_thermal --condition joule_scale=1.5 --governor --json

The last line of ``--json`` output is one JSON object: the endurance result
(:func:`legged_thermal.eval.endurance.evaluate`) and ``model``, the robot model it ran on.
"""

from __future__ import annotations

import argparse

from legged_thermal.cli import POLICY_HELP
from legged_thermal.scenario.config import controller_overrides

ROBOT = "a1_menagerie"
"""The independent model (``SimConfig.robot``)."""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    from legged_thermal.cli import ArgumentParser, add_governor_arguments, positive_float, positive_int
    from legged_thermal.eval.thermal_mismatch import parse_condition
    from legged_thermal.progress import add_quiet_argument

    p = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", help=POLICY_HELP)
    p.add_argument("--minutes", type=positive_float, default=30.0, help="simulated minutes (default 30)")
    p.add_argument("--num-envs", type=positive_int, default=16, help="robots (default 16)")
    p.add_argument(
        "--condition",
        type=parse_condition,
        default={},
        help="motors unlike the model, as thermal_mismatch's --condition (e.g. joule_scale=1.5 or "
        "ambient=35; default nominal)",
    )
    add_governor_arguments(p)
    p.add_argument("--json", action="store_true", help="print the result as one JSON line, last")
    add_quiet_argument(p)
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from legged_thermal.cli import policy_path
    from legged_thermal.eval.endurance import evaluate, print_result
    from legged_thermal.interrupts import interrupt_on_sigterm
    from legged_thermal.learning.export import read_policy_spec
    from legged_thermal.resources import resource_path
    from legged_thermal.scenario.config import Scenario
    from legged_thermal.sim.robot import robot_mjcf_path
    from legged_thermal.thermal.governor import governor_config

    governor = governor_config(args)
    source, spec = read_policy_spec(policy_path(args.policy))
    interrupt_on_sigterm()
    scenario = Scenario(
        minutes=args.minutes,
        num_envs=args.num_envs,
        backend="mujoco",
        robot=ROBOT,
        governor=governor,
        **args.condition,
    )
    progress = False if args.quiet else None
    result = evaluate(source, scenario, "cpu", extra=controller_overrides(spec), progress=progress)
    mjcf = robot_mjcf_path(ROBOT)
    result["model"] = {"robot": ROBOT, "mjcf": str(mjcf.relative_to(resource_path()))}
    print_result(result, as_json=args.json)
    return 0


if __name__ == "__main__":
    from legged_thermal.cli import run_main

    raise SystemExit(run_main(main))
