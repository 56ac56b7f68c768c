"""The one base class of errors in what a user gave: a value out of range, a corrupt or unfitting file.

The config layer's :class:`~legged_thermal.config.ConfigError`, the checkpoint, policy and MCAP errors
derive from :class:`InputError`; every entry point answers one with a single line and exit status 2
(:func:`legged_thermal.cli.run_main`), never with a traceback. Light to import: no dependencies.
"""

from __future__ import annotations


class InputError(ValueError):
    """A value or file given by the user that the code cannot use; the message names it and says what was
    expected."""
