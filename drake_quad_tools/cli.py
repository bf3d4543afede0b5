"""drake-quad: plan and fly a quadrotor among box obstacles.

  drake-quad plan WORLD_OR_SCENARIO   plan a path and a minimum-snap trajectory -> plan.json
  drake-quad fly SCENARIO             plan, then simulate the flight -> report.json, flight.html, plots
  drake-quad bench                    time each stage of the pipeline

Exit codes: 0 success (a collision during a flight is a result, reported in report.json);
1 planning failed (no path, or no collision-free trajectory); 2 bad input.
"""

import argparse
import pathlib
import sys

from drake_quad.errors import NoPathError, PlanningError, PointError, ScenarioError, WorldError

BAD_INPUT = (WorldError, ScenarioError, PointError, ValueError, FileNotFoundError)


def _point(values):
    return [float(v) for v in values]


def _is_scenario_file(path: pathlib.Path) -> bool:
    """A .yaml scenario names a `world`; a .yaml world has `bounds` instead."""
    if path.suffix.lower() not in (".yaml", ".yml"):
        return False
    import yaml
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError):
        return False  # Let the world loader report the problem with its line.
    return isinstance(data, dict) and "world" in data


def load_input(path, *, start=None, goal=None):
    """A Scenario from a scenario file, or from a bare world file with the study's defaults."""
    from drake_quad.simulation.scenario import load_scenario, scenario_for_world
    path = pathlib.Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    if _is_scenario_file(path):
        scenario = load_scenario(path)
        if start is not None:
            scenario.start = _point(start)
        if goal is not None:
            scenario.goal = _point(goal)
        return scenario
    return scenario_for_world(path, start=start, goal=goal)


def _add_common(parser):
    parser.add_argument("--start", nargs=3, type=float, metavar=("X", "Y", "Z"),
                        help="start position (m); default: the world's or scenario's")
    parser.add_argument("--goal", nargs=3, type=float, metavar=("X", "Y", "Z"),
                        help="goal position (m); default: the world's or scenario's")
    parser.add_argument("--out", default="out", help="output folder (default: out/)")
    parser.add_argument("--vehicle", metavar="NAME_OR_FILE",
                        help="vehicle preset (study, study_limited, hummingbird, crazyflie) or a "
                             "YAML file of vehicle parameters; its gains replace the scenario's")


def _apply_vehicle(scenario, args):
    if not args.vehicle:
        return scenario
    from drake_quad.simulation.scenario import with_vehicle
    return with_vehicle(scenario, args.vehicle)


def cmd_plan(args):
    from drake_quad.outputs.files import write_json_atomic
    from drake_quad.planning.planner import plan, plan_to_dict
    from drake_quad.planning.world import load_world

    scenario = _apply_vehicle(load_input(args.input, start=args.start, goal=args.goal), args)
    config = scenario.planner
    if args.planner:
        config.planner = args.planner
    if args.resolution:
        config.resolution = args.resolution
    config.validate()
    world = load_world(scenario.world)
    result = plan(world, start=scenario.start, goal=scenario.goal, config=config,
                  vehicle=scenario.vehicle, yaw_rad=scenario.yaw_rad)
    path = write_json_atomic(pathlib.Path(args.out) / "plan.json", plan_to_dict(result))
    t = result.timings_s
    print(f"{world.name}: {config.planner} expanded {result.search.nodes_expanded} nodes, "
          f"path {result.search.length_m:.2f} m, {len(result.pruned_path)} pruned waypoints, "
          f"{len(result.waypoints) - 1} segments, trajectory {result.trajectory.end_time():.2f} s "
          f"({result.inserted_waypoints} waypoints inserted), planned in {t['total']:.3f} s")
    print(f"wrote {path}")
    return 0


def cmd_fly(args):
    import dataclasses

    from drake_quad.outputs.files import write_json_atomic
    from drake_quad.outputs.report import report_dict
    from drake_quad.simulation.flight import fly
    from drake_quad.simulation.scenario import SEED_FORCE_PULSES

    scenario = _apply_vehicle(load_input(args.input, start=args.start, goal=args.goal), args)
    if args.controller:
        scenario.controller = args.controller
    if args.estimate_forces:
        scenario.estimate_forces = True
    if args.forces == "none":
        scenario.forces = []
    elif args.forces == "seed":
        scenario.forces = [dataclasses.replace(p) for p in SEED_FORCE_PULSES]
    scenario.validate(source=args.input)
    out = pathlib.Path(args.out)
    result = fly(scenario, duration_s=args.duration, progress=sys.stderr.isatty())
    report = report_dict(result)
    artifacts = {}
    meshcat = None
    if args.meshcat:
        from pydrake.geometry import Meshcat
        meshcat = Meshcat()
    if (scenario.outputs.html and not args.no_html) or meshcat is not None:
        from drake_quad.outputs.recording import record_flight, record_flight_html
        recording = dict(world=result.world, vehicle=scenario.vehicle,
                         planned_trajectory=result.plan.trajectory, log=result.log,
                         pulses=scenario.forces)
        if scenario.outputs.html and not args.no_html:
            artifacts["html"] = record_flight_html(**recording, path=out / "flight.html",
                                                   meshcat=meshcat)
        else:
            record_flight(meshcat=meshcat, **recording)
    if scenario.outputs.plots and not args.no_plots:
        from drake_quad.outputs.plots import write_plots
        artifacts.update(write_plots(scenario_name=scenario.name, world=result.world,
                                     plan=result.plan, log=result.log, pulses=scenario.forces,
                                     out_dir=out))
    report["artifacts"] = {name: str(path) for name, path in artifacts.items()}
    report_path = write_json_atomic(out / "report.json", report)
    print(_flight_summary(scenario, result))
    for path in [report_path, *artifacts.values()]:
        print(f"wrote {path}")
    if meshcat is not None:
        from drake_quad.outputs.recording import serve_recording_forever
        serve_recording_forever(meshcat)
    return 0


def _flight_summary(scenario, result):
    m = result.metrics
    controller = scenario.controller + (" + force estimator" if scenario.estimate_forces else "")
    lines = [f"{scenario.name}: {controller} controller flew {m.sim_duration_s:.1f} s "
             f"in {m.wall_time_s:.2f} s wall ({m.realtime_factor:.0f}x real time)"]
    after = m.max_position_error_after_transient_m
    lines.append(f"  max position error {m.max_position_error_m:.3f} m"
                 + (f", after {m.transient_s:.0f} s transient {after:.3g} m" if after is not None
                    else "")
                 + f"; final error {m.final_position_error_m:.3g} m; max Psi "
                 f"{m.max_attitude_error:.4f}")
    for i, pulse in enumerate(m.pulses):
        recovery, peak = pulse.recovery_s, pulse.peak_position_error_m
        head = (f"  pulse {i + 1} ({pulse.t_start_s}-{pulse.t_end_s} s, "
                f"{pulse.force_W_N} N): ")
        if peak is None:
            lines.append(head + "not reached (the run ended before it)")
            continue
        lines.append(head + f"peak error {peak:.3f} m, "
                     + ("no recovery under 2 cm" if recovery is None
                        else f"back under 2 cm {recovery:.2f} s after")
                     + ("" if pulse.force_estimate_error_N is None
                        else f"; force estimate within {pulse.force_estimate_error_N:.3f} N"))
    if result.collision is not None:
        c = result.collision
        lines.append(f"  COLLISION with {c.obstacle} at t = {c.time_s:.3f} s, position "
                     f"({c.position_W_m[0]:.3f}, {c.position_W_m[1]:.3f}, {c.position_W_m[2]:.3f}) m")
    else:
        lines.append(f"  no collision (min clearance {m.min_clearance_m:.3f} m); "
                     f"goal {'reached' if m.reached_goal else 'NOT reached'}")
    return "\n".join(lines)


def cmd_bench(args):
    from drake_quad_tools.bench import run_bench
    return run_bench(quick=args.quick)


def make_parser():
    parser = argparse.ArgumentParser(prog="drake-quad", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("plan", help="plan a trajectory through a world")
    p.add_argument("input", metavar="WORLD_OR_SCENARIO")
    _add_common(p)
    p.add_argument("--planner", choices=("astar", "dijkstra"))
    p.add_argument("--resolution", type=float, help="grid cell size (m)")
    p.set_defaults(func=cmd_plan)

    f = sub.add_parser("fly", help="plan and fly a scenario")
    f.add_argument("input", metavar="SCENARIO", help="a scenario file, or a bare world file")
    _add_common(f)
    f.add_argument("--duration", type=float, help="simulated time (s)")
    f.add_argument("--controller", help="override the scenario's controller")
    f.add_argument("--forces", choices=("none", "seed"),
                   help="no external forces, or the study's three pulses")
    f.add_argument("--estimate-forces", action="store_true",
                   help="estimate the external force and cancel it in the se3 controller")
    f.add_argument("--no-html", action="store_true", help="do not write flight.html")
    f.add_argument("--no-plots", action="store_true", help="do not write the PNG plots")
    f.add_argument("--meshcat", action="store_true",
                   help="serve the recording live in Meshcat until Ctrl-C")
    f.set_defaults(func=cmd_fly)

    b = sub.add_parser("bench", help="time the pipeline's stages")
    b.add_argument("--quick", action="store_true", help="fewer repeats")
    b.set_defaults(func=cmd_bench)
    return parser


def fly_scenario_script(scenario_path, argv, *, description):
    """Entry point of the diagrams/ scripts: `drake-quad fly` on one scenario file."""
    parser = argparse.ArgumentParser(description=description,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="out", help="output folder (default: out/)")
    parser.add_argument("--duration", type=float, help="simulated time (s)")
    parser.add_argument("--no-html", action="store_true", help="do not write flight.html")
    parser.add_argument("--no-plots", action="store_true", help="do not write the PNG plots")
    args = parser.parse_args(argv)
    forwarded = ["fly", str(scenario_path), "--out", args.out]
    if args.duration is not None:
        forwarded += ["--duration", str(args.duration)]
    forwarded += ["--no-html"] * args.no_html + ["--no-plots"] * args.no_plots
    return main(forwarded)


def main(argv=None):
    args = make_parser().parse_args(argv)
    try:
        return args.func(args)
    except BAD_INPUT as e:
        print(f"drake-quad: error: {e}", file=sys.stderr)
        return 2
    except (NoPathError, PlanningError) as e:
        print(f"drake-quad: planning failed: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("drake-quad: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
