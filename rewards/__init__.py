"""Reward terms (registered classes) and the manager that sums them."""

from legged_thermal.rewards import terms as _terms  # noqa: F401  (registers the terms)
from legged_thermal.rewards.base import REWARD_TERMS, RewardParams, RewardTerm, StepData
from legged_thermal.rewards.manager import RewardManager

__all__ = ["REWARD_TERMS", "RewardManager", "RewardParams", "RewardTerm", "StepData"]
