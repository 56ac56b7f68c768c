"""legged_thermal: thermal-aware locomotion policies for electrically actuated quadrupeds.

Importing the package is light: the simulator (Warp, Newton) and torch load only where they are used.
"""

__version__ = "0.1.0"
