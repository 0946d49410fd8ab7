"""``python -m mecanum_sim.cli``: the ``mecanum-sim`` command."""

import sys

from mecanum_sim.cli import main

sys.exit(main())
