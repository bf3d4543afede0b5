"""Flies every controller on the seed's two cases and a seeded robustness sweep in worker
processes, writes docs/controller_study.md and docs/controller_study.png, prints the tables and
the sweep's wall time.

  python diagrams/controller_study.py [--cases 50] [--workers N] [--out docs] [--seed 0]
                                      [--duration S] [--configurations NAME ...]
"""

import argparse
import pathlib
import sys

from drake_quad_tools.study import CONFIGURATIONS, StudyConfig, run_study, study_markdown, write_outputs

REPO_ROOT = pathlib.Path(__file__).resolve().parent.parent


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", type=int, default=50, help="random cases in the sweep")
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes (default: os.cpu_count())")
    parser.add_argument("--out", type=pathlib.Path, default=REPO_ROOT / "docs",
                        help="folder for controller_study.md and .png")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random cases")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated seconds per flight (default: each scenario's)")
    parser.add_argument("--configurations", nargs="+", choices=list(CONFIGURATIONS),
                        default=None, help="default: every configuration this checkout has")
    args = parser.parse_args(argv)
    configurations = tuple(args.configurations or CONFIGURATIONS)
    config = StudyConfig(seed=args.seed, cases=args.cases, workers=args.workers,
                         duration_s=args.duration, configurations=configurations)
    try:
        config.validate()
    except ValueError as error:
        parser.error(str(error))
    study = run_study(config)
    paths = write_outputs(study, args.out)
    print(study_markdown(study))
    print(f"sweep: {len(study.sweep_results)} flights in {study.sweep_wall_time_s:.1f} s wall "
          f"time with {study.workers} workers; seed cases: {study.seed_wall_time_s:.1f} s")
    print(f"wrote {paths['markdown']} and {paths['plot']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
