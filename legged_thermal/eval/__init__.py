"""Evaluation: plots and analyses of logged rollouts."""
