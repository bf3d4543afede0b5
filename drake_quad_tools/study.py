"""The controller study: every controller on the seed's two cases and a
seeded robustness sweep, flown as campaigns on Dask, summarized in a markdown table and a plot.

Configurations: the SE(3) controller (Lee, Leok, McClamroch 2010), exact feedback
linearization, integral backstepping, and the SE(3) controller with its external-force
estimator (`Scenario.estimate_forces`). Each flies

  - seed case 1 (worlds/seed_case1.yaml, no external force) and seed case 2
    (worlds/seed_case2.yaml, three force pulses); both share one Plan;
  - `StudyConfig.cases` random cases on seed case 1 (the 36 s trajectory): the initial state is
    offset from the start (position uniform in a ball, Z-X-Y Euler angles and body rates
    uniform per axis) and the plant's mass and inertia tensor differ from the controller's
    nominal model by up to +-20% (the plant flies the perturbed VehicleParams, the controller
    keeps the nominal one). A case succeeds when the vehicle hits nothing and ends within the
    goal tolerance (0.1 m) of the goal.

The study is two campaigns (drake_quad.campaign; their specs ship as
worlds/campaigns/controller_study_seed_cases.yaml and controller_study_sweep.yaml, and
`seed_cases_spec_data` / `sweep_spec_data` build the same from a StudyConfig), flown on a Dask
LocalCluster, each flight in its own Diagram; this module turns their Parquet rows into the
tables, findings and plot. Sweep case i draws from `np.random.default_rng([seed, i])` in the
order of the spec's `vary` keys, which is the order `random_case` draws in, so the campaign
flies exactly the cases `random_case` describes (tests/test_study.py flies both and compares).
Results are sorted by case and configuration, so every number except the wall times is the
same on every run, whatever the number of workers or the order in which they finish.
"""

import dataclasses
import math
import os
import pathlib
import textwrap
import time
from dataclasses import dataclass, field

import numpy as np

from drake_quad.outputs.files import atomic_writer, write_text_atomic
from drake_quad.resources import bundled_path

SEED_CASE1_PATH = bundled_path("seed_case1.yaml")
SEED_CASE2_PATH = bundled_path("seed_case2.yaml")

# Result keys that hold wall-clock times; they vary between runs, everything else does not.
WALL_TIME_KEYS = ("wall_time_s", "task_wall_time_s")

SEED_CASE_NAMES = ("seed_case1", "seed_case2")
SWEEP_CASE_NAME = "sweep"


@dataclass(frozen=True)
class Configuration:
    """A controller as the study flies it."""

    # Short name used in tables and task dicts.
    name: str
    # Scenario.controller value (drake_quad.control.registry.CONTROLLERS).
    controller: str
    # Scenario.estimate_forces value (the SE(3) controller's external-force estimator).
    estimate_forces: bool
    # Human-readable label for the plot.
    label: str
    # FeedbackLinearizationGains.position_integral_pole_per_s (1/s): None keeps the
    # scenario's gains.
    integral_pole_per_s: float | None = None


CONFIGURATIONS = {
    "se3": Configuration("se3", "se3", False, "SE(3)"),
    "feedback_linearization": Configuration("feedback_linearization", "feedback_linearization",
                                            False, "feedback linearization"),
    # The same law with its optional fifth pole on the position error's integral, at the value
    # drake_quad.control.feedback_linearization recommends (its eq. 5').
    "feedback_linearization_integral": Configuration(
        "feedback_linearization_integral", "feedback_linearization", False,
        "feedback linearization + integral", integral_pole_per_s=-1.5),
    "backstepping": Configuration("backstepping", "backstepping", False,
                                  "integral backstepping"),
    "se3_estimator": Configuration("se3_estimator", "se3", True, "SE(3) + force estimator"),
}


@dataclass(frozen=True)
class StudyConfig:
    """What the study flies and how the random cases are drawn."""

    # Seed of the random cases; case i draws from np.random.default_rng([seed, i]).
    seed: int = 0
    # Number of random cases in the robustness sweep.
    cases: int = 50
    # Configurations to fly (keys of CONFIGURATIONS), in table order.
    configurations: tuple = tuple(CONFIGURATIONS)
    # Initial position offset: uniform in a ball of this radius around the start (m).
    position_offset_radius_m: float = 0.5
    # Each Z-X-Y Euler angle offset is uniform in [-max, max] (rad); 30 degrees.
    euler_offset_max_rad: float = math.radians(30.0)
    # Each body rate p, q, r is uniform in [-max, max] (rad/s).
    body_rate_max_rad_s: float = 1.0
    # The plant's mass is the nominal one times a factor uniform in [1 - m, 1 + m].
    mass_mismatch: float = 0.2
    # The plant's inertia tensor: nominal times a factor uniform in [1 - m, 1 + m].
    inertia_mismatch: float = 0.2
    # A sweep case succeeds when it ends this close to the goal with no collision (m).
    goal_tolerance_m: float = 0.1
    # Simulated time of every flight (s); None: each scenario's own (trajectory + hover).
    duration_s: float | None = None
    # Worker processes; None: os.cpu_count().
    workers: int | None = None
    # The seed's two cases (scenario files); the sweep flies case 1.
    case1_path: str = str(SEED_CASE1_PATH)
    case2_path: str = str(SEED_CASE2_PATH)

    def validate(self) -> "StudyConfig":
        """Raises ValueError naming the field and value that is out of range."""
        def fail(message):
            raise ValueError(f"StudyConfig: {message}")

        if not isinstance(self.cases, int) or self.cases < 0:
            fail(f"'cases' must be an integer >= 0, got {self.cases!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            fail(f"'seed' must be an integer >= 0, got {self.seed!r}")
        if self.workers is not None and (not isinstance(self.workers, int) or self.workers < 1):
            fail(f"'workers' must be None or an integer >= 1, got {self.workers!r}")
        for key in ("position_offset_radius_m", "euler_offset_max_rad", "body_rate_max_rad_s",
                    "goal_tolerance_m"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value >= 0):
                fail(f"'{key}' must be finite and >= 0, got {value!r}")
        # |roll| must stay below pi/2, where the Z-X-Y Euler-rate map is singular.
        if not self.euler_offset_max_rad < math.pi / 2:
            fail(f"'euler_offset_max_rad' must be < pi/2, got {self.euler_offset_max_rad!r}")
        for key in ("mass_mismatch", "inertia_mismatch"):
            value = getattr(self, key)
            if not (0 <= value < 1):
                fail(f"'{key}' must lie in [0, 1), got {value!r}")
        if self.duration_s is not None and not self.duration_s > 0:
            fail(f"'duration_s' must be None or > 0, got {self.duration_s!r}")
        if not self.configurations:
            fail("'configurations' is empty")
        for index, name in enumerate(self.configurations):
            if name not in CONFIGURATIONS:
                fail(f"'configurations[{index}]' is {name!r}; choose from "
                     f"{', '.join(CONFIGURATIONS)}")
        if len(set(self.configurations)) != len(self.configurations):
            fail(f"'configurations' repeats a name: {self.configurations}")
        for key in ("case1_path", "case2_path"):
            if not pathlib.Path(getattr(self, key)).is_file():
                fail(f"'{key}' names {getattr(self, key)!r}, which is not a file")
        return self

    @property
    def worker_count(self) -> int:
        return self.workers if self.workers is not None else (os.cpu_count() or 1)


@dataclass(frozen=True)
class CasePerturbation:
    """One random case of the sweep: the initial-state offsets and the plant's mismatch."""

    # Case index (its random stream is default_rng([seed, index])).
    index: int
    # Offset of the initial position from the start (m, world frame).
    position_offset_W_m: tuple
    # Initial Z-X-Y Euler angles [phi, theta, psi] (rad).
    euler_zxy_rad: tuple
    # Initial body rates w_WB_B = [p, q, r] (rad/s).
    body_rates_rad_s: tuple
    # Plant mass / nominal mass.
    mass_scale: float
    # Plant inertia tensor / nominal (one factor for all three principal moments).
    inertia_scale: float


def random_case(config: StudyConfig, index: int) -> CasePerturbation:
    """Draws case `index` from default_rng([config.seed, index]).

    The position offset is uniform in the ball of radius R: a uniform direction (a normalized
    standard normal vector) and radius R u^(1/3), u uniform in [0, 1), since the volume inside
    radius r grows as r^3. Each Euler angle is uniform in [-30, 30] degrees independently: the
    "attitude up to 30 degrees" read per angle, so the sweep covers every angle's
    full range evenly, including the corners where roll and pitch both reach 30 degrees (a
    41-degree tilt), and roll stays far from the Z-X-Y singularity at 90 degrees. Body rates are
    uniform per axis. The mass and the inertia factors are drawn independently; the inertia
    factor scales all three principal moments together, because the nominal vehicle is nearly
    flat (I_zz = 0.95 (I_xx + I_yy)) and independent +-20% factors per axis would often break
    the triangle inequality I_zz <= I_xx + I_yy of a physical body.
    """
    rng = np.random.default_rng([config.seed, index])
    direction = rng.standard_normal(3)
    direction /= np.linalg.norm(direction)
    radius = config.position_offset_radius_m * rng.random() ** (1.0 / 3.0)
    euler = rng.uniform(-config.euler_offset_max_rad, config.euler_offset_max_rad, 3)
    rates = rng.uniform(-config.body_rate_max_rad_s, config.body_rate_max_rad_s, 3)
    mass_scale = rng.uniform(1.0 - config.mass_mismatch, 1.0 + config.mass_mismatch)
    inertia_scale = rng.uniform(1.0 - config.inertia_mismatch, 1.0 + config.inertia_mismatch)
    return CasePerturbation(index=index,
                            position_offset_W_m=tuple(float(v) for v in radius * direction),
                            euler_zxy_rad=tuple(float(v) for v in euler),
                            body_rates_rad_s=tuple(float(v) for v in rates),
                            mass_scale=float(mass_scale),
                            inertia_scale=float(inertia_scale))


def random_cases(config: StudyConfig) -> list:
    """The sweep's cases 0 .. config.cases - 1; case i does not depend on config.cases."""
    return [random_case(config, index) for index in range(config.cases)]


@dataclass(frozen=True)
class FlightTask:
    """Everything a worker needs for one flight; small and picklable."""

    # Scenario file (absolute path).
    scenario_path: str
    # Key of CONFIGURATIONS.
    configuration: str
    # "seed_case1", "seed_case2" or "sweep".
    case: str
    # Sweep case index (0 for the seed cases).
    case_index: int = 0
    # The sweep's perturbation; None flies the scenario as written.
    perturbation: CasePerturbation | None = None
    # Simulated time (s); None: the scenario's.
    duration_s: float | None = None
    # Success: final position within this distance of the goal (m), no collision.
    goal_tolerance_m: float = 0.1


# Per worker process: scenario path -> (Scenario, World), and plan inputs -> Plan. Planning is
# deterministic, so one Plan per scenario serves all of a worker's flights (seed cases 1 and 2
# share their plan settings and so share one Plan).
_SCENARIO_CACHE = {}
_PLAN_CACHE = {}


def _scenario_world_plan(scenario_path: str):
    from drake_quad.planning.planner import plan as make_plan
    from drake_quad.planning.world import load_world
    from drake_quad.simulation.scenario import load_scenario

    if scenario_path not in _SCENARIO_CACHE:
        scenario = load_scenario(scenario_path)
        _SCENARIO_CACHE[scenario_path] = (scenario, load_world(scenario.world))
    scenario, world = _SCENARIO_CACHE[scenario_path]
    key = (scenario.world, repr(scenario.start), repr(scenario.goal), repr(scenario.planner))
    if key not in _PLAN_CACHE:
        _PLAN_CACHE[key] = make_plan(world, start=scenario.start, goal=scenario.goal,
                                     config=scenario.planner)
    return scenario, world, _PLAN_CACHE[key]


def perturbed_scenario(scenario, perturbation: CasePerturbation):
    """The scenario with the case's initial state and the plant's mismatched vehicle.

    The initial velocity stays the scenario's; the controller's model stays `scenario.vehicle`
    (pass it to fly() as controller_vehicle).
    """
    from drake_quad.simulation.scenario import InitialPerturbation

    nominal = scenario.vehicle
    plant_vehicle = dataclasses.replace(
        nominal, mass_kg=nominal.mass_kg * perturbation.mass_scale,
        inertia_kg_m2=[i * perturbation.inertia_scale for i in nominal.inertia_kg_m2])
    initial = InitialPerturbation(
        position_m=list(perturbation.position_offset_W_m),
        velocity_m_s=list(scenario.initial_perturbation.velocity_m_s),
        euler_zxy_rad=list(perturbation.euler_zxy_rad),
        body_rates_rad_s=list(perturbation.body_rates_rad_s))
    return dataclasses.replace(scenario, vehicle=plant_vehicle, initial_perturbation=initial)


def configured_scenario(scenario, configuration: Configuration):
    """The scenario flown by `configuration`'s controller (and estimator switch)."""
    changes = {"controller": configuration.controller}
    if configuration.estimate_forces:
        changes["estimate_forces"] = True
    if configuration.integral_pole_per_s is not None:
        changes["feedback_linearization_gains"] = dataclasses.replace(
            scenario.feedback_linearization_gains,
            position_integral_pole_per_s=configuration.integral_pole_per_s)
    copy = dataclasses.replace(scenario, **changes)
    copy.validate(source=scenario.name)
    return copy


def run_task(task: FlightTask) -> dict:
    """Flies one task and returns its numbers as a small dict:

      case, case_index, configuration: the task's;
      collided, collision_obstacle, collision_time_s (s): the first hit, if any;
      final_position_error_m: distance from the goal at the end of the run (m);
      reached_goal, success: no collision and final error <= task.goal_tolerance_m;
      max_position_error_after_transient_m: max |p - p_d| after scenario.simulation.transient_s;
      peak_rotor_thrust_N, peak_rotor_thrust_after_transient_N: max over rotors and samples of
        |f_i| (N);
      pulse_peak_error_m, pulse_recovery_s: per force pulse, drake_quad.simulation.flight's peak error while
        it acts (m) and recovery time (s) to recovery_threshold_m, None when not measured;
      sim_duration_s: simulated time (s); failure: None or the error that stopped the run;
      wall_time_s: Simulator.AdvanceTo's wall time; task_wall_time_s: the whole task's (s).

    A flight whose simulation raises (the plant's Euler singularity, a controller singularity,
    an integrator failure: all RuntimeError) is recorded as failed with the error's message
    instead of ending the study; it counts as not reaching the goal.
    """
    from drake_quad.simulation.flight import fly

    task_start = time.perf_counter()
    scenario, world, plan = _scenario_world_plan(task.scenario_path)
    nominal_vehicle = scenario.vehicle
    if task.perturbation is not None:
        scenario = perturbed_scenario(scenario, task.perturbation)
    scenario = configured_scenario(scenario, CONFIGURATIONS[task.configuration])
    record = {"case": task.case, "case_index": task.case_index,
              "configuration": task.configuration, "failure": None,
              "recovery_threshold_m": scenario.simulation.recovery_threshold_m}
    try:
        result = fly(scenario, plan=plan, world=world, duration_s=task.duration_s,
                     controller_vehicle=nominal_vehicle)
    except RuntimeError as error:
        record.update(collided=False, collision_obstacle=None, collision_time_s=None,
                      final_position_error_m=None, reached_goal=False, success=False,
                      max_position_error_after_transient_m=None, peak_rotor_thrust_N=None,
                      peak_rotor_thrust_after_transient_N=None,
                      pulse_peak_error_m=[None] * len(scenario.forces),
                      pulse_recovery_s=[None] * len(scenario.forces), sim_duration_s=None,
                      failure=f"{type(error).__name__}: {error}",
                      wall_time_s=None, task_wall_time_s=time.perf_counter() - task_start)
        return record
    metrics, log = result.metrics, result.log
    after = log.t_s > scenario.simulation.transient_s
    thrust_magnitude_N = np.abs(log.rotor_thrusts_N)
    final_error = metrics.final_position_error_m
    collision = result.collision
    success = collision is None and final_error <= task.goal_tolerance_m
    record.update(
        collided=collision is not None,
        collision_obstacle=None if collision is None else collision.obstacle,
        collision_time_s=None if collision is None else float(collision.time_s),
        final_position_error_m=final_error,
        reached_goal=bool(success),
        success=bool(success),
        max_position_error_after_transient_m=metrics.max_position_error_after_transient_m,
        peak_rotor_thrust_N=float(thrust_magnitude_N.max()),
        peak_rotor_thrust_after_transient_N=(float(thrust_magnitude_N[after].max())
                                             if after.any() else None),
        pulse_peak_error_m=[p.peak_position_error_m for p in metrics.pulses],
        pulse_recovery_s=[p.recovery_s for p in metrics.pulses],
        sim_duration_s=metrics.sim_duration_s,
        wall_time_s=metrics.wall_time_s,
        task_wall_time_s=time.perf_counter() - task_start,
    )
    return record


def run_serial(tasks) -> list:
    """Flies the tasks one after another in this process (the reference for run_study)."""
    return [run_task(task) for task in tasks]


def seed_case_tasks(config: StudyConfig) -> list:
    return [FlightTask(scenario_path=str(pathlib.Path(path).resolve()), configuration=name,
                       case=case, duration_s=config.duration_s,
                       goal_tolerance_m=config.goal_tolerance_m)
            for case, path in zip(SEED_CASE_NAMES, (config.case1_path, config.case2_path))
            for name in config.configurations]


def sweep_tasks(config: StudyConfig, cases=None) -> list:
    """One task per (case, configuration), case-major; `cases` defaults to random_cases(config)."""
    cases = random_cases(config) if cases is None else cases
    path = str(pathlib.Path(config.case1_path).resolve())
    return [FlightTask(scenario_path=path, configuration=name, case=SWEEP_CASE_NAME,
                       case_index=case.index, perturbation=case, duration_s=config.duration_s,
                       goal_tolerance_m=config.goal_tolerance_m)
            for case in cases for name in config.configurations]


def sort_results(results, configurations) -> list:
    """Results ordered by case (seed case 1, seed case 2, sweep by index), then configuration."""
    case_order = {name: i for i, name in enumerate(SEED_CASE_NAMES + (SWEEP_CASE_NAME,))}
    config_order = {name: i for i, name in enumerate(configurations)}
    return sorted(results, key=lambda r: (case_order[r["case"]], r["case_index"],
                                          config_order[r["configuration"]]))


# ---------------------------------------------------------------------------------------------
# The study as two campaigns (drake_quad.campaign): the seed cases and the sweep.


def _controllers_data(config: StudyConfig) -> list:
    controllers = []
    for name in config.configurations:
        c = CONFIGURATIONS[name]
        entry = {"name": c.controller, "label": name}
        if c.estimate_forces:
            entry["estimate_forces"] = True
        if c.integral_pole_per_s is not None:
            entry["set"] = {"feedback_linearization_gains.position_integral_pole_per_s":
                            c.integral_pole_per_s}
        controllers.append(entry)
    return controllers


def _success_data(config: StudyConfig) -> dict:
    return {"no_collision": True, "max_final_position_error_m": config.goal_tolerance_m}


def seed_cases_spec_data(config: StudyConfig) -> dict:
    """The campaign of the seed cases: every configuration once on each case, as written."""
    data = {"name": "controller_study_seed_cases",
            "scenario": [str(pathlib.Path(config.case1_path).resolve()),
                         str(pathlib.Path(config.case2_path).resolve())],
            "controllers": _controllers_data(config), "flights": 1, "seed": config.seed,
            "success": _success_data(config)}
    if config.duration_s is not None:
        data["flight_duration_s"] = config.duration_s
    return data


def sweep_spec_data(config: StudyConfig) -> dict:
    """The campaign of the sweep: its `vary` draws, key by key, what random_case draws."""
    euler, rates = config.euler_offset_max_rad, config.body_rate_max_rad_s
    data = {"name": "controller_study_sweep",
            "scenario": str(pathlib.Path(config.case1_path).resolve()),
            "controllers": _controllers_data(config), "flights": max(config.cases, 1),
            "seed": config.seed,
            "vary": {
                "initial_perturbation.position_m": {"uniform_ball": config.position_offset_radius_m},
                "initial_perturbation.euler_zxy_rad": {"uniform": [-euler, euler]},
                "initial_perturbation.body_rates_rad_s": {"uniform": [-rates, rates]},
                "plant.mass_kg": {"scale_uniform": [1.0 - config.mass_mismatch,
                                                    1.0 + config.mass_mismatch]},
                "plant.inertia_kg_m2": {"scale_uniform": [1.0 - config.inertia_mismatch,
                                                          1.0 + config.inertia_mismatch]},
            },
            "success": _success_data(config)}
    if config.duration_s is not None:
        data["flight_duration_s"] = config.duration_s
    return data


def records_from_rows(rows, case_names) -> list:
    """The study's per-flight dicts (run_task's keys) from campaign result rows.

    Args:
      case_names: scenario name (the rows' `scenario`) -> the study's case name; a sweep row
        keeps its flight index as the case index, a seed case's is 0.
    """
    records = []
    for r in rows:
        case = case_names[r["scenario"]]
        records.append({
            "case": case, "case_index": r["index"] if case == SWEEP_CASE_NAME else 0,
            "configuration": r["controller"], "failure": r["error"],
            "recovery_threshold_m": r["recovery_threshold_m"], "collided": bool(r["collided"]),
            "collision_obstacle": r["collision_obstacle"],
            "collision_time_s": r["collision_time_s"],
            "final_position_error_m": r["final_position_error_m"],
            "reached_goal": bool(r["success"]), "success": bool(r["success"]),
            "max_position_error_after_transient_m": r["max_position_error_after_transient_m"],
            "peak_rotor_thrust_N": r["peak_rotor_thrust_N"],
            "peak_rotor_thrust_after_transient_N": r["peak_rotor_thrust_after_transient_N"],
            "pulse_peak_error_m": list(r["pulse_peak_error_m"] or []),
            "pulse_recovery_s": list(r["pulse_recovery_s"] or []),
            "sim_duration_s": r["sim_duration_s"], "wall_time_s": r["wall_time_s"],
            "task_wall_time_s": r["wall_time_s"]})
    return records


@dataclass
class StudyResult:
    """The study's flights and how long they took."""

    config: StudyConfig
    # The sweep's random cases, by index.
    cases: list
    # One dict per seed-case flight (run_task's keys), sorted by case then configuration.
    seed_results: list
    # One dict per sweep flight, sorted by case index then configuration.
    sweep_results: list
    # Wall-clock time (s) of the seed-case campaign and of the sweep campaign.
    seed_wall_time_s: float
    sweep_wall_time_s: float
    workers: int
    # os.getloadavg() before and after the sweep (1, 5, 15 min).
    load_before: tuple = ()
    load_after: tuple = ()
    cpu_count: int = field(default_factory=lambda: os.cpu_count() or 1)
    # The sweep's busy time in the workers (s): the sum of its tasks' own wall times.
    sweep_compute_s: float = 0.0


def run_study(config: StudyConfig, out_dir=None) -> StudyResult:
    """Flies the seed-case and sweep campaigns on one LocalCluster and collects their rows.

    Each flight flies in its own Diagram (the campaign's single-flight path), so every number
    is the one a lone `drake-quad fly` of that flight gives. The campaign folders are
    `out_dir`/seed_cases and `out_dir`/sweep (a temporary folder when None); a rerun into
    the same folder resumes.
    """
    import tempfile

    from distributed import Client

    from drake_quad.campaign.engine import run_campaign, start_local_cluster
    from drake_quad.campaign.results import read_results
    from drake_quad.campaign.spec import spec_from_dict

    config.validate()
    cases = random_cases(config)
    workers = config.worker_count
    seed_spec = spec_from_dict(seed_cases_spec_data(config), source="controller study seed cases")
    sweep_spec = spec_from_dict(sweep_spec_data(config), source="controller study sweep")
    with tempfile.TemporaryDirectory() as scratch:
        root = pathlib.Path(out_dir) if out_dir is not None else pathlib.Path(scratch)
        with start_local_cluster(workers) as cluster, Client(cluster) as client:
            seed_run = run_campaign(seed_spec, root / "seed_cases", client=client, batched=False)
            load_before = os.getloadavg()
            sweep_run = None
            if config.cases:
                sweep_run = run_campaign(sweep_spec, root / "sweep", client=client,
                                         batched=False)
            load_after = os.getloadavg()
        seed_rows = read_results(root / "seed_cases").to_pylist()
        sweep_rows = read_results(root / "sweep").to_pylist() if config.cases else []
    stems = [pathlib.Path(p).stem for p in (config.case1_path, config.case2_path)]
    seed_names = dict(zip(stems, SEED_CASE_NAMES))
    sweep_names = {stems[0]: SWEEP_CASE_NAME}
    return StudyResult(
        config=config, cases=cases,
        seed_results=sort_results(records_from_rows(seed_rows, seed_names),
                                  config.configurations),
        sweep_results=sort_results(records_from_rows(sweep_rows, sweep_names),
                                   config.configurations),
        seed_wall_time_s=seed_run.wall_time_s,
        sweep_wall_time_s=sweep_run.wall_time_s if sweep_run else 0.0, workers=workers,
        load_before=tuple(load_before), load_after=tuple(load_after),
        sweep_compute_s=sweep_run.compute_s if sweep_run else 0.0)


def without_wall_times(results) -> list:
    """The results with the wall-clock keys removed (what must repeat exactly)."""
    return [{k: v for k, v in r.items() if k not in WALL_TIME_KEYS} for r in results]


# ---------------------------------------------------------------------------------------------
# Summaries


def sweep_summary(sweep_results, configurations) -> dict:
    """Per configuration: flights, successes, collisions, failures and the error, thrust and
    wall-time statistics of the sweep (numbers in SI units; None when no flight has them)."""
    summary = {}
    for name in configurations:
        rows = [r for r in sweep_results if r["configuration"] == name]

        def values(key):
            return np.array([r[key] for r in rows if r[key] is not None], dtype=float)

        errors = values("max_position_error_after_transient_m")
        thrust = values("peak_rotor_thrust_N")
        thrust_after = values("peak_rotor_thrust_after_transient_N")
        wall = values("wall_time_s")
        summary[name] = {
            "flights": len(rows),
            "successes": sum(r["success"] for r in rows),
            "success_rate": (sum(r["success"] for r in rows) / len(rows)) if rows else None,
            "collisions": sum(r["collided"] for r in rows),
            "failures": sum(r["failure"] is not None for r in rows),
            "failed_cases": [r["case_index"] for r in rows if not r["success"]],
            # obstacle name -> number of flights that hit it
            "collisions_by_obstacle": {o: sum(r["collision_obstacle"] == o for r in rows)
                                       for o in sorted({r["collision_obstacle"] for r in rows
                                                        if r["collided"]})},
            "median_max_error_after_transient_m": float(np.median(errors)) if len(errors) else None,
            "worst_max_error_after_transient_m": float(errors.max()) if len(errors) else None,
            "worst_peak_rotor_thrust_N": float(thrust.max()) if len(thrust) else None,
            "worst_peak_rotor_thrust_after_transient_N": (float(thrust_after.max())
                                                          if len(thrust_after) else None),
            "worst_final_error_m": float(values("final_position_error_m").max())
            if len(values("final_position_error_m")) else None,
            "mean_wall_time_s": float(wall.mean()) if len(wall) else None,
        }
    return summary


def _mm(value_m):
    return "—" if value_m is None else f"{1000.0 * value_m:.2f}"


def _num(value, digits=2):
    return "—" if value is None else f"{value:.{digits}f}"


def _yes_no(flag):
    return "yes" if flag else "no"


def _collision_text(r):
    if r["failure"] is not None:
        return "failed"
    if not r["collided"]:
        return "no"
    return f"{r['collision_obstacle']} at {r['collision_time_s']:.2f} s"


def _table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def seed_case_table(seed_results, case, configurations) -> list:
    """Markdown lines of one seed case's table (rows in `configurations` order)."""
    rows = [r for r in seed_results if r["case"] == case]
    pulses = max((len(r["pulse_peak_error_m"]) for r in rows), default=0)
    header = ["configuration", "max error after transient (mm)"]
    header += [f"pulse {i + 1} peak error (mm)" for i in range(pulses)]
    threshold_cm = 100 * rows[0]["recovery_threshold_m"] if rows else 0.0
    header += [f"pulse {i + 1} recovery to {threshold_cm:g} cm (s)" for i in range(pulses)]
    header += ["peak rotor thrust (N)", "peak rotor thrust after transient (N)",
               "final error (mm)", "collision", "goal reached", "wall time (s)"]
    body = []
    for name in configurations:
        for r in rows:
            if r["configuration"] != name:
                continue
            cells = [name, _mm(r["max_position_error_after_transient_m"])]
            cells += [_mm(v) for v in r["pulse_peak_error_m"]]
            cells += [_num(v) for v in r["pulse_recovery_s"]]
            cells += [_num(r["peak_rotor_thrust_N"]),
                      _num(r["peak_rotor_thrust_after_transient_N"]),
                      _mm(r["final_position_error_m"]), _collision_text(r),
                      _yes_no(r["reached_goal"]), _num(r["wall_time_s"])]
            body.append(cells)
    return _table(header, body)


SWEEP_HEADER = ("configuration", "success", "success rate (%)", "collisions", "failed runs",
                "median max error after transient (mm)", "worst max error after transient (mm)",
                "worst final error (mm)", "worst peak rotor thrust (N)",
                "worst peak rotor thrust after transient (N)", "mean wall time per flight (s)")


def sweep_table(summary, configurations) -> list:
    body = []
    for name in configurations:
        s = summary[name]
        rate = None if s["success_rate"] is None else 100.0 * s["success_rate"]
        body.append([name, f"{s['successes']}/{s['flights']}", _num(rate, 1),
                     str(s["collisions"]), str(s["failures"]),
                     _mm(s["median_max_error_after_transient_m"]),
                     _mm(s["worst_max_error_after_transient_m"]),
                     _mm(s["worst_final_error_m"]),
                     _num(s["worst_peak_rotor_thrust_N"]),
                     _num(s["worst_peak_rotor_thrust_after_transient_N"]),
                     _num(s["mean_wall_time_s"])])
    return _table(list(SWEEP_HEADER), body)


def _worst_pulse_error(r):
    peaks = [v for v in r["pulse_peak_error_m"] if v is not None]
    return max(peaks) if peaks else None


def _case_list(failed, cases):
    """'cases 1, 4' or, when most failed, 'every case but 2, 7'."""
    if len(failed) <= cases / 2:
        return "cases " + ", ".join(str(i) for i in failed)
    passed = sorted(set(range(cases)) - set(failed))
    return ("every case but " + ", ".join(str(i) for i in passed)) if passed else "every case"


def _best_and_worst(pairs):
    """'a (x mm)' for the smallest and largest value; ties at the printed precision share."""
    best, worst = min(pairs), max(pairs)

    def named(value):
        return " and ".join(n for v, n in pairs if _mm(v) == _mm(value)) + f" ({_mm(value)} mm)"
    return named(best[0]), named(worst[0])


def _goal_sentence(case_label, rows, tolerance_m):
    """Which flights of a case reached the goal, and why the others did not."""
    if all(r["reached_goal"] for r in rows):
        return f"{case_label}: every configuration reaches the goal with no collision."
    reasons = []
    for r in rows:
        if r["reached_goal"]:
            continue
        if r["failure"] is not None:
            reasons.append(f"{r['configuration']} stops with {r['failure'].split(':')[0]}")
        elif r["collided"]:
            reasons.append(f"{r['configuration']} hits {r['collision_obstacle']} at "
                           f"{r['collision_time_s']:.2f} s")
        else:
            reasons.append(f"{r['configuration']} ends {_mm(r['final_position_error_m'])} mm "
                           f"from the goal (tolerance {1000 * tolerance_m:g} mm)")
    return f"{case_label}: " + "; ".join(reasons) + "."


def hover_offset_m(scenario, mass_scale: float) -> float:
    """The SE(3) controller's steady hover error (m) when the plant's mass is mass_scale times
    the mass the controller assumes.

    At rest with z_B = z_W, F_des = -k_p e_p + m_nominal g z_W (Lee, Leok, McClamroch 2010,
    eq. 11 with e_v = a_d = 0) must equal the plant's weight m_plant g z_W, so
    |e_p| = |m_nominal - m_plant| g / k_p = |1 - mass_scale| m_nominal g / k_p: the law has no
    integral action.
    """
    vehicle = scenario.vehicle
    return abs(1.0 - mass_scale) * vehicle.mass_kg * vehicle.gravity_m_s2 / scenario.gains.k_p


def feedback_linearization_hover_offset_m(scenario, mass_scale: float) -> float:
    """The plain feedback-linearizing law's steady hover error (m) when the plant's mass is
    mass_scale times the controller's.

    The law takes the acceleration from its thrust state and its own mass: at hover
    (u1 = m_plant g) it sees e_a = (m_plant/m_nominal - 1) g, and v = 0 in its eq. (5) balances
    that with |e_p| = k2 |e_a| / k0, k's the coefficients of prod_i (s - pole_i) (numpy.poly).
    """
    poles = scenario.feedback_linearization_gains.position_poles_per_s
    _, _, k2, _, k0 = np.real(np.poly(poles))
    return k2 * abs(mass_scale - 1.0) * scenario.vehicle.gravity_m_s2 / k0


# Configuration whose sweep final errors are compared with a predicted hover offset, and the
# sentence that names the prediction.
_OFFSET_PREDICTIONS = (
    ("se3", hover_offset_m,
     "the SE(3) law has no integral action, so the plant's mass mismatch leaves a hover offset "
     "|m_nominal - m_plant| g / k_p at the goal"),
    ("feedback_linearization", feedback_linearization_hover_offset_m,
     "the law takes its acceleration from its own mass model, so the mass mismatch leaves a "
     "hover offset k2 |m_plant/m_nominal - 1| g / k0 at the goal"),
)


def _mass_offset_findings(study: StudyResult) -> list:
    """Compares the sweep's final errors of the laws without integral action with their
    predicted hover offsets (flights without collision that ran their full duration)."""
    config = study.config
    if config.duration_s is not None:
        return []
    from drake_quad.simulation.scenario import load_scenario
    scenario = load_scenario(config.case1_path)
    mass_scale = {case.index: case.mass_scale for case in study.cases}
    lines = []
    for name, predict, why in _OFFSET_PREDICTIONS:
        if name not in config.configurations:
            continue
        pairs = [(r["final_position_error_m"], predict(scenario, mass_scale[r["case_index"]]))
                 for r in study.sweep_results if r["configuration"] == name
                 and not r["collided"] and r["failure"] is None]
        if not pairs:
            continue
        deviation = max(abs(final - predicted) for final, predicted in pairs)
        beyond = sum(predicted > config.goal_tolerance_m for _, predicted in pairs)
        lines.append(
            f"Sweep, {name}: {why}; the final errors of its {len(pairs)} flights without "
            f"collision differ from that prediction by at most {1000 * deviation:.3g} mm, and "
            f"for {beyond} of them the prediction exceeds the "
            f"{1000 * config.goal_tolerance_m:g} mm tolerance (largest prediction "
            f"{_mm(max(p for _, p in pairs))} mm).")
    return lines


def findings(study: StudyResult) -> list:
    """Sentences generated from the numbers (no claim that the numbers do not support)."""
    config = study.config
    names = config.configurations
    by_key = {(r["case"], r["configuration"]): r for r in study.seed_results}
    lines = []

    case1 = [(by_key[("seed_case1", n)]["max_position_error_after_transient_m"], n)
             for n in names if by_key[("seed_case1", n)]["max_position_error_after_transient_m"]
             is not None]
    if case1:
        best, worst = _best_and_worst(case1)
        lines.append(f"Seed case 1: the max error after the transient is smallest for {best} "
                     f"and largest for {worst}.")
    lines.append(_goal_sentence("Seed case 1", [by_key[("seed_case1", n)] for n in names],
                                config.goal_tolerance_m))

    case2 = [(_worst_pulse_error(by_key[("seed_case2", n)]), n) for n in names
             if _worst_pulse_error(by_key[("seed_case2", n)]) is not None]
    if case2:
        best, worst = _best_and_worst(case2)
        lines.append(f"Seed case 2: the largest error during any pulse is smallest for {best} "
                     f"and largest for {worst}.")
    if "se3" in names and "se3_estimator" in names:
        plain = by_key[("seed_case2", "se3")]["pulse_peak_error_m"]
        estimated = by_key[("seed_case2", "se3_estimator")]["pulse_peak_error_m"]
        ratios = [e / p for p, e in zip(plain, estimated)
                  if p is not None and e is not None and p > 0]
        if ratios:
            target = "meets" if max(ratios) <= 0.2 else "misses"
            lines.append(f"Seed case 2: the force estimator scales the SE(3) controller's peak "
                         f"error per pulse by {', '.join(f'{q:.3f}' for q in ratios)}; it "
                         f"{target} the target of at most one fifth in every pulse.")
        e1 = by_key[("seed_case1", "se3_estimator")]["max_position_error_after_transient_m"]
        p1 = by_key[("seed_case1", "se3")]["max_position_error_after_transient_m"]
        if e1 is not None and p1 is not None and p1 > 0:
            verdict = "within" if e1 <= 1.1 * p1 else "beyond"
            lines.append(f"Seed case 1: with the estimator the SE(3) controller's max error "
                         f"after the transient is {e1 / p1:.2f} times the plain controller's, "
                         f"{verdict} a 10% allowance.")
    lines.append(_goal_sentence("Seed case 2", [by_key[("seed_case2", n)] for n in names],
                                config.goal_tolerance_m))

    if study.sweep_results:
        summary = sweep_summary(study.sweep_results, names)
        rates = sorted(((s["success_rate"], n) for n, s in summary.items()), reverse=True)
        lines.append("Sweep (" + f"{config.cases} cases): success rate "
                     + ", ".join(f"{n} {100 * q:.0f}%" for q, n in rates) + ".")
        for n in names:
            s = summary[n]
            if s["failed_cases"]:
                reasons = []
                if s["collisions"]:
                    hits = ", ".join(f"{o} {k}" for o, k in s["collisions_by_obstacle"].items())
                    reasons.append(f"{s['collisions']} collided ({hits})")
                if s["failures"]:
                    reasons.append(f"{s['failures']} stopped with an error")
                missed = len(s["failed_cases"]) - s["collisions"] - s["failures"]
                if missed:
                    reasons.append(f"{missed} ended farther than "
                                   f"{1000 * config.goal_tolerance_m:.0f} mm from the goal "
                                   f"(worst {_mm(s['worst_final_error_m'])} mm)")
                lines.append(f"Sweep, {n}: {'; '.join(reasons)} "
                             f"({_case_list(s['failed_cases'], config.cases)}).")
        lines += _mass_offset_findings(study)
        thrusts = [(s["worst_peak_rotor_thrust_N"], n) for n, s in summary.items()
                   if s["worst_peak_rotor_thrust_N"] is not None]
        if thrusts:
            def named(value):
                return " and ".join(n for v, n in thrusts if f"{v:.1f}" == f"{value:.1f}")
            top, low = max(thrusts)[0], min(thrusts)[0]
            lines.append(f"Sweep: the largest rotor thrust commanded is {top:.1f} N "
                         f"({named(top)}); the smallest worst case is {low:.1f} N "
                         f"({named(low)}).")
    return lines


def _definitions_note(config: StudyConfig) -> str:
    from drake_quad.simulation.scenario import load_scenario
    scenario = load_scenario(config.case1_path)
    vehicle = scenario.vehicle
    sim = scenario.simulation
    note = (f"\"After transient\" excludes the first {sim.transient_s:g} s; a pulse's peak error "
            "is the largest position error while it acts; its recovery is the time after it "
            f"ends until the error stays under {100 * sim.recovery_threshold_m:g} cm up to the "
            "next pulse or the end of the run (— : never, or the run ended first). Thrusts are "
            "max over rotors and samples of |f_i|. Errors and thrusts are read from the flight "
            f"log, sampled every {sim.log_period_s:g} s. ")
    if vehicle.rotor_thrust_max_N is None and vehicle.rotor_thrust_min_N is None:
        return note + ("The vehicle model has no rotor-thrust limits, so the peak thrusts are "
                       "what each controller commands, not what a real rotor could give.")
    return note + (f"Rotor thrusts are limited to [{vehicle.rotor_thrust_min_N}, "
                   f"{vehicle.rotor_thrust_max_N}] N in the plant.")


def study_markdown(study: StudyResult) -> str:
    """docs/controller_study.md: the seed-case tables, the sweep table, findings, timing."""
    config = study.config
    names = config.configurations
    duration = ("as long as each scenario says (trajectory + hover)" if config.duration_s is None
                else f"{config.duration_s:g} s of simulated time (shortened)")
    lines = [
        "# Controller study",
        "",
        "Written by `python diagrams/controller_study.py "
        f"--cases {config.cases} --seed {config.seed}` (drake_quad/study.py). Every number "
        "except the wall times is the same on every run: the random cases come from "
        f"`np.random.default_rng([{config.seed}, case_index])` and each flight is deterministic. "
        "Wall times (simulation only, `Simulator.AdvanceTo`) vary with the machine and its "
        "load; they are in the last column of each table and in the Timing section.",
        "",
        f"Configurations: {', '.join(f'`{n}` ({CONFIGURATIONS[n].label})' for n in names)}. "
        f"Flights last {duration}. " + _definitions_note(config),
        "",
        "## Seed case 1 (no external force)",
        "",
        *seed_case_table(study.seed_results, "seed_case1", names),
        "",
        "## Seed case 2 (three force pulses)",
        "",
        *seed_case_table(study.seed_results, "seed_case2", names),
        "",
        f"## Robustness sweep ({config.cases} random cases on seed case 1)",
        "",
        f"Each case offsets the initial position uniformly in a ball of radius "
        f"{config.position_offset_radius_m:g} m, each Z-X-Y Euler angle uniformly in "
        f"[-{math.degrees(config.euler_offset_max_rad):g}, "
        f"{math.degrees(config.euler_offset_max_rad):g}] degrees and each body rate in "
        f"[-{config.body_rate_max_rad_s:g}, {config.body_rate_max_rad_s:g}] rad/s, and scales the "
        f"plant's mass by a factor in [{1 - config.mass_mismatch:g}, {1 + config.mass_mismatch:g}] "
        f"and its inertia tensor by an independent factor in [{1 - config.inertia_mismatch:g}, "
        f"{1 + config.inertia_mismatch:g}] while the controller keeps the nominal model. "
        f"Success: no collision and a final position within "
        f"{1000 * config.goal_tolerance_m:g} mm of the goal. Error statistics are over every "
        "flight that has samples after the transient (a collided flight's up to the collision).",
        "",
        *sweep_table(sweep_summary(study.sweep_results, names), names),
        "",
        "## What the numbers say",
        "",
        *[f"- {line}" for line in findings(study)],
        "",
        "## Timing (varies between runs)",
        "",
        f"Sweep: {len(study.sweep_results)} flights in {study.sweep_wall_time_s:.1f} s wall time "
        f"with {study.workers} worker processes on {study.cpu_count} CPUs "
        f"({study.sweep_wall_time_s / max(len(study.sweep_results), 1):.2f} s per flight); "
        f"seed cases: {len(study.seed_results)} flights in {study.seed_wall_time_s:.1f} s. "
        f"The sweep's tasks kept the workers busy for {study.sweep_compute_s:.1f} s in all, "
        f"{study.sweep_compute_s / max(study.sweep_wall_time_s, 1e-9):.2f} times its wall time "
        f"(at most {study.workers} with {study.workers} workers). "
        "Load average (1, 5, 15 min) before the sweep "
        + ", ".join(f"{v:.2f}" for v in study.load_before) + "; after "
        + ", ".join(f"{v:.2f}" for v in study.load_after) + ".",
        "",
    ]
    return "\n".join(lines)


def write_plot(study: StudyResult, path) -> pathlib.Path:
    """docs/controller_study.png: case 2's peak error per pulse per configuration (bars) and
    the sweep's max error after the transient per configuration (box plot)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = study.config.configurations
    fig, (bars, boxes) = plt.subplots(1, 2, figsize=(13, 4.8))
    case2 = {r["configuration"]: r for r in study.seed_results if r["case"] == "seed_case2"}
    pulses = max((len(r["pulse_peak_error_m"]) for r in case2.values()), default=0)
    width = 0.8 / max(len(names), 1)
    x = np.arange(pulses)
    for k, name in enumerate(names):
        peaks = [np.nan if v is None else 1000.0 * v for v in case2[name]["pulse_peak_error_m"]]
        offsets = x + (k - (len(names) - 1) / 2) * width
        bars.bar(offsets, peaks, width, label=CONFIGURATIONS[name].label)
        if case2[name]["collided"]:
            # Pulses after the collision were not flown: mark where their bars would be.
            for offset, peak in zip(offsets, peaks):
                if np.isnan(peak):
                    bars.text(offset, 0.0, "collided", rotation=90, ha="center", va="bottom",
                              fontsize=7)
    bars.set_xticks(x, [f"pulse {i + 1}" for i in range(pulses)])
    bars.set_ylabel("peak position error (mm)")
    bars.set_title("Seed case 2: peak error during each force pulse")
    bars.legend(fontsize=8, loc="upper right")
    bars.grid(axis="y", alpha=0.3)

    data = []
    for name in names:
        values = [1000.0 * r["max_position_error_after_transient_m"]
                  for r in study.sweep_results if r["configuration"] == name
                  and r["max_position_error_after_transient_m"] is not None]
        data.append(values if values else [np.nan])
    boxes.boxplot(data, tick_labels=[textwrap.fill(CONFIGURATIONS[n].label, 16) for n in names])
    boxes.set_yscale("log")
    boxes.set_ylabel("max position error after transient (mm)")
    boxes.set_title(f"Robustness sweep: {study.config.cases} random cases")
    boxes.tick_params(axis="x", labelsize=8)
    boxes.grid(axis="y", alpha=0.3, which="both")
    fig.tight_layout()
    with atomic_writer(path, binary=True) as f:
        fig.savefig(f, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    return pathlib.Path(path)


def write_outputs(study: StudyResult, out_dir) -> dict:
    """Writes controller_study.md and controller_study.png into `out_dir` (atomically)."""
    out_dir = pathlib.Path(out_dir)
    markdown = write_text_atomic(out_dir / "controller_study.md", study_markdown(study))
    plot = write_plot(study, out_dir / "controller_study.png")
    return {"markdown": markdown, "plot": plot}
