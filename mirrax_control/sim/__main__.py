"""python -m mirrax_control.sim SCENARIO.yaml [options]: the same as mirrax-sim."""
import sys

from mirrax_control.sim.cli import main

sys.exit(main())
