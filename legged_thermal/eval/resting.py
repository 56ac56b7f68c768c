"""Lying down and standing up again in an evaluation: the governor's last resort, as the controller does it.

When the governor lies a robot down (mode ``lie``), :class:`RestPostures` takes its joints from the
policy: their targets move from where the joints are to the lying pose over ``rest.lie_s``, then follow the
joints (damping: the PD law's torque is -kd qd, the robot rests on its belly and its motors cool). When the
governor lets it walk again, the targets move to the default pose over ``rest.stand_s`` and are held for
``rest.hold_s``; then the policy has the joints again. The targets reach the env as actions,
``(target - default) / action_scale``, so the env's PD law and torque limit apply as to the policy's, with
the controller's stand-up gains while the joints move (the A1's,
:data:`~legged_thermal.sim.robot.STAND_UP_KP` and ``STAND_UP_KD``: at the policy's kp 20 the robot with 3 kg
stands up short of the pose, its thighs on the ground) and the nominal gains otherwise (an evaluation's env
draws no PD gain factors). Meanwhile the env's ``resting`` mask is set, so that the trunk on the ground does
not end the episode; a tilt still does (a fall).
"""

from __future__ import annotations

from typing import Any

import torch

from legged_thermal.sim.robot import STAND_UP_KD, STAND_UP_KP
from legged_thermal.thermal.governor import RestConfig

POLICY, LIE_DOWN, REST, STAND_UP = 0, 1, 2, 3
"""Phases of a robot's joints (:attr:`RestPostures.phase`)."""


class RestPostures:
    """The joints of the robots that lie down, rest or stand up again, batched over the env's robots.

    Args:
        env: The :class:`~legged_thermal.envs.a1_thermal.A1ThermalEnv`.
        config: How to lie down and stand up.
        stand_kp: PD stiffness while the joints move to a pose [N m/rad]; 0 = the env's kp.
        stand_kd: PD damping while the joints move to a pose [N m s/rad]; 0 = the env's kd.
    """

    def __init__(
        self, env: Any, config: RestConfig, *, stand_kp: float = STAND_UP_KP, stand_kd: float = STAND_UP_KD
    ) -> None:
        self.env, n, dev = env, env.num_envs, env.device
        self.phase = torch.full((n,), POLICY, dtype=torch.long, device=dev)
        self.steps = torch.zeros(n, dtype=torch.long, device=dev)
        """Control steps in the current phase."""
        self.start = env.default_joint_pos.repeat(n, 1)
        """Joint angles where the current phase's motion started (N, J) [rad]."""
        legs = env.num_joints // len(config.lying_pose)
        self.lying_pose = torch.tensor(config.lying_pose, device=dev, dtype=torch.float32).repeat(legs)
        self.lie_steps = max(1, round(config.lie_s / env.dt))
        self.stand_steps = max(1, round(config.stand_s / env.dt))
        self.hold_steps = round(config.hold_s / env.dt)
        self.rests = torch.zeros(n, dtype=torch.long, device=dev)
        """How often each robot lay down."""
        sim = env.cfg.sim
        self.gain_scales = (stand_kp / sim.kp if stand_kp else 1.0, stand_kd / sim.kd if stand_kd else 1.0)
        """Factors on the env's kp and kd while the joints move to a pose [-]."""

    def update(self, lie: torch.Tensor, restarted: torch.Tensor) -> None:
        """After a control step: ``lie`` (N,) bool, the robots the governor wants lying; ``restarted`` those
        the env restarted (back to the policy)."""
        phase, q = self.phase, self.env.sim.joint_pos
        self.steps += 1
        down = lie & ((phase == POLICY) | (phase == STAND_UP))
        up = ~lie & ((phase == LIE_DOWN) | (phase == REST))
        lain = (phase == LIE_DOWN) & (self.steps >= self.lie_steps)
        stood = (phase == STAND_UP) & (self.steps >= self.stand_steps + self.hold_steps)
        new = torch.where(lain, REST, phase)
        new = torch.where(stood, POLICY, new)
        new = torch.where(down, LIE_DOWN, new)
        new = torch.where(up, STAND_UP, new)
        new = torch.where(restarted, POLICY, new)
        moved = (down | up) & ~restarted
        self.start = torch.where(moved.unsqueeze(1), q, self.start)
        self.steps = torch.where(new != phase, 0, self.steps)
        self.rests += (down & (phase == POLICY) & ~restarted).long()
        moving = (new == LIE_DOWN) | (new == STAND_UP)
        if bool((moving != ((phase == LIE_DOWN) | (phase == STAND_UP))).any()):
            joints = q.shape[1]
            scales = [torch.where(moving, f, 1.0).unsqueeze(1).expand(-1, joints) for f in self.gain_scales]
            self.env.sim.set_pd_gain_scale(self.env.all_envs, *scales)
        self.phase = new
        self.env.resting.copy_(new != POLICY)

    def actions(self, policy_actions: torch.Tensor) -> torch.Tensor:
        """The actions of the next control step: the policy's (N, J), the postures' where they hold the
        joints."""
        env, phase = self.env, self.phase
        default, q = env.default_joint_pos, env.sim.joint_pos
        lie_alpha = ((self.steps + 1).float() / self.lie_steps).clamp(max=1.0).unsqueeze(1)
        stand_alpha = ((self.steps + 1).float() / self.stand_steps).clamp(max=1.0).unsqueeze(1)
        lying = self.start + lie_alpha * (self.lying_pose - self.start)
        standing = self.start + stand_alpha * (default - self.start)
        target = torch.where((phase == LIE_DOWN).unsqueeze(1), lying, q)
        target = torch.where((phase == STAND_UP).unsqueeze(1), standing, target)
        held = ((target - default) / env.cfg.env.action_scale).to(policy_actions)
        return torch.where((phase == POLICY).unsqueeze(1), policy_actions, held)


__all__ = ["LIE_DOWN", "POLICY", "REST", "STAND_UP", "RestPostures"]
