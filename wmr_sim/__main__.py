"""`python -m wmr_sim` runs the `wmr` command."""

import sys

from wmr_sim.cli.main import main

sys.exit(main())
