"""Flies the study's case 1 (the seed scene, no external force) and writes the report, the
Meshcat recording and the plots.

  python diagrams/seed_case1.py [--out DIR] [--duration S] [--no-html] [--no-plots]
"""

import sys

from drake_quad.resources import bundled_path
from drake_quad_tools.cli import fly_scenario_script

SCENARIO = bundled_path("seed_case1.yaml")

if __name__ == "__main__":
    sys.exit(fly_scenario_script(SCENARIO, sys.argv[1:], description=__doc__))
