"""The evaluation scenario, shared by the evaluations (:mod:`legged_thermal.eval`) and the deployment's
emulated robot (:mod:`legged_thermal.deploy`): what the robots are asked to do, and what is counted of it.

- :mod:`.config`: :class:`~.config.Scenario` (payload, command, ambient and initial temperature, robots,
  seed, duration, backend) and the task config overrides that set a task up for it and set the controller
  from a ``policy.json``;
- :mod:`.tally`: :class:`~.tally.Tally`, which robots stopped and why and the sums over the time each
  walked, and :func:`~.tally.summarise`, its result;
- :mod:`.timeline`: forward speed and the hottest motor over the run, within a tally.

Light to import: torch loads inside the functions.
"""
