"""Evaluation: rollouts of a policy, their statistics and figures. :mod:`.scenario` is the layer the tools
share: the scenario, the policy with the env it expects, the rollout loop."""
