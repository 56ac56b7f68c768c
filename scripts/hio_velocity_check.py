"""Can the HIO encoder estimate the base velocity from real environment histories? (CPU, ~2 minutes)

Collects 3000 steps of 64 envs in plain MuJoCo under smooth random actions, with the external force
resampled every second so that the robots move, then trains an HIOEncoder offline with its own update on
4096-sample batches and prints the test RMSE of the velocity estimate next to that of predicting zero.

    python scripts/hio_velocity_check.py
"""

from __future__ import annotations

import torch

from legged_thermal.config import build
from legged_thermal.envs.a1_thermal import A1ThermalEnv
from legged_thermal.envs.config import TaskConfig
from legged_thermal.envs.tasks import TASKS
from legged_thermal.learning.hio import HIOEncoder

NUM_ENVS, STEPS, UPDATES, BATCH = 64, 3000, 3000, 4096


def main() -> None:
    torch.manual_seed(0)
    overrides = [
        f"env.num_envs={NUM_ENVS}",
        'randomisation.external_force.mode="interval"',
        "randomisation.external_force.interval_s=1.0",
    ]
    env = A1ThermalEnv(
        build(TaskConfig, TASKS.get("a1_thermal").files(), overrides), device="cpu", backend="mujoco"
    )
    histories, frames, velocities = [], [], []
    obs, actions = env.get_observations(), torch.zeros(NUM_ENVS, 12)
    with torch.inference_mode():
        for _ in range(STEPS):
            actions = 0.9 * actions + 0.3 * torch.randn(NUM_ENVS, 12)
            history = obs["policy"].clone()
            obs, _, _, extras = env.step(actions)
            target = extras["critic_pre_reset"]
            histories.append(history)
            frames.append(target[:, :57].clone())
            velocities.append(target[:, 57:60].clone())
    history, frame, velocity = torch.cat(histories), torch.cat(frames), torch.cat(velocities)
    scale = env.cfg.env.observations.lin_vel_scale
    order = torch.randperm(len(history))
    train, test = order[: int(0.8 * len(order))], order[int(0.8 * len(order)) :]

    def rmse(estimate: torch.Tensor) -> float:
        return float(((estimate - velocity[test]) / scale).pow(2).sum(dim=1).mean().sqrt())

    print(f"predicting zero: test RMSE {rmse(torch.zeros_like(velocity[test])):.3f} m/s")
    encoder = HIOEncoder(57, env.cfg.env.observations.history_length)
    for update in range(UPDATES):
        batch = train[torch.randint(len(train), (BATCH,))]
        encoder.update(history[batch].clone(), frame[batch].clone(), velocity[batch].clone())
        if update % 500 == 0 or update == UPDATES - 1:
            with torch.no_grad():
                print(f"update {update:5d}: test RMSE {rmse(encoder(history[test])[0]):.3f} m/s")


if __name__ == "__main__":
    main()
