"""Deployment of an exported policy on a Unitree A1 (``python -m legged_thermal.deploy``): the observation
from ``policy.json`` alone (:mod:`~.observation`), the controller (:mod:`~.controller`), its safety layer
(:mod:`~.safety`), the link through the SDK's ``robot_interface`` (:mod:`~.transport`), and an emulated A1
behind the same interface (:mod:`~.emulator`, :mod:`~.emulated_robot`) for end-to-end tests and the
measurements of :mod:`~.evaluate`. See docs/DEPLOY.md."""
