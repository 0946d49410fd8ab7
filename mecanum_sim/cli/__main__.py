"""``python -m mecanum_sim.cli``: the ``mecanum-sim`` command."""

from mecanum_sim.cli import run

run()
