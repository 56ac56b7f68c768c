"""Environments: the A1 thermal-aware locomotion task, its randomisation terms and the task registry.

Import :mod:`legged_thermal.envs.a1_thermal` for the environment itself (it loads the simulator).
"""
