"""``python -m mecanum_sim``: the same as the ``mecanum-sim`` command."""

from mecanum_sim.cli import run

run()
