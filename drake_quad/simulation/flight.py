"""Build the flight Diagram and simulate it; drake_quad.simulation.metrics measures the run.

The Diagram (see diagrams/diagram_graph.py for a picture):

  TrajectorySource "desired" (planned p_WD through snap, then psi_d, 0, 0) --> controller.desired
  QuadrotorPlant.state ---------------------------------------------> controller.state
  controller.rotor_thrusts -----------------------------------------> QuadrotorPlant.rotor_thrusts
    (through PrioritizedAllocation and RotorDynamics for a vehicle with rotor limits or lag,
    drake_quad.simulation.closed_loop)
  ExternalForceInjector.external_force -----------------------------> QuadrotorPlant.external_force

With `estimate_forces` (SE(3) controller only) a ForceEstimator ("force_estimator") reads
QuadrotorPlant.state and the rotor thrusts acting on it (controller.rotor_thrusts, or the rotor
dynamics' output for a vehicle with limits or lag) and feeds controller.external_force_estimate
(a function of the estimator's own state) and controller.external_force_estimate_rates (which
read the plant state, never the rotor thrusts), so the loop has no algebraic loop.

One VectorLogSink records the state, the reference, the attitude error, the rotor thrusts and
the external force (joined by a Multiplexer) at a fixed period. A Simulator monitor stops the
run when the vehicle's centre of mass enters a true (uninflated) box, reaches the floor or
leaves the bounds: the collision is reported, not raised.
"""

import dataclasses
import math
import sys
import time
from dataclasses import dataclass

import numba
import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, EventStatus
from pydrake.systems.primitives import LogVectorOutput, Multiplexer, VectorLogSink

from drake_quad.control.base import Controller
from drake_quad.control.force_estimator import ForceEstimator
from drake_quad.control.registry import make_controller
from drake_quad.errors import ScenarioError
from drake_quad.planning.box_index import BoxIndex
from drake_quad.planning.planner import Plan
from drake_quad.planning.planner import plan as make_plan
from drake_quad.planning.world import World, load_world
from drake_quad.simulation.closed_loop import add_closed_loop, add_reference
from drake_quad.simulation.forces import ExternalForceInjector
from drake_quad.simulation.log import FlightLog
from drake_quad.simulation.metrics import (
    Collision,
    FlightMetrics,
    SimulationStats,
    flight_metrics,
    integrator_stats,
)
from drake_quad.simulation.plant import QuadrotorPlant
from drake_quad.simulation.scenario import LEGACY_SIMULATOR_KEYS, Scenario


@dataclass
class FlightDiagram:
    """The built Diagram and handles to its parts."""

    diagram: Diagram
    plant: QuadrotorPlant
    controller: Controller
    force_injector: ExternalForceInjector
    # The one VectorLogSink of every logged signal, and each signal's columns in its data.
    logger: VectorLogSink
    log_columns: dict[str, slice]
    force_estimator: ForceEstimator | None = None


@dataclass
class FlightResult:
    """One flight: what was flown, what was logged and what it measured."""

    scenario: Scenario
    plan: Plan
    world: World
    log: FlightLog
    metrics: FlightMetrics
    collision: Collision | None


def initial_state(scenario, start_W_m) -> np.ndarray:
    """The study's perturbed initial state (12,): start + offsets, see InitialPerturbation."""
    p = scenario.initial_perturbation
    x0 = np.zeros(12)
    x0[0:3] = np.asarray(start_W_m, dtype=float) + p.position_m
    x0[3:6] = p.velocity_m_s
    x0[6:9] = p.euler_zxy_rad
    x0[9:12] = p.body_rates_rad_s
    return x0


def flight_duration_s(scenario, trajectory_duration_s: float) -> float:
    """Trajectory + hover, and at least `settle_after_last_pulse_s` after the last pulse."""
    sim = scenario.simulation
    if sim.duration_s is not None:
        return sim.duration_s
    duration = trajectory_duration_s + sim.hover_s
    if scenario.forces:
        last_end = max(pulse.t_end_s for pulse in scenario.forces)
        duration = max(duration, last_end + sim.settle_after_last_pulse_s)
    return duration


def build_flight_diagram(scenario, plan, *, controller_vehicle=None) -> FlightDiagram:
    """Assembles plant, controller, reference and disturbance into one Diagram.

    Args:
      scenario: a Scenario (vehicle, controller, gains, yaw, forces, log period).
      plan: a Plan; its PiecewisePolynomial is the reference.
      controller_vehicle: the vehicle model the controller believes in (default: the plant's),
        for studies of model mismatch.
    """
    builder = DiagramBuilder()
    forces = builder.AddNamedSystem("external_forces",
                                    ExternalForceInjector(pulses=list(scenario.forces)))
    desired = add_reference(builder=builder, position_trajectory=plan.trajectory, yaw_rad=scenario.yaw_rad)
    loop = add_closed_loop(
        builder=builder, plant_vehicle=scenario.vehicle,
        controller=make_controller(scenario.controller, vehicle=controller_vehicle or scenario.vehicle,
                                   scenario=scenario),
        desired=desired, external_force=forces.get_external_force_output_port())
    plant, controller = loop.plant, loop.controller
    logged = [("state", plant.get_state_output_port()),
              ("desired", desired),
              ("attitude_error", controller.get_attitude_error_output_port()),
              ("rotor_thrusts", loop.rotor_thrusts),
              ("rotor_thrust_commands", controller.get_rotor_thrusts_output_port()),
              ("external_force", forces.get_external_force_output_port())]
    if loop.allocation is not None:
        logged.append(("allocation_status", loop.allocation.get_allocation_status_output_port()))

    estimator = None
    if scenario.estimate_forces:
        if scenario.controller != "se3":
            raise ScenarioError(
                f"{scenario.name or 'scenario'}: 'estimate_forces' is true, but the force "
                f"estimate feeds only the se3 controller, and 'controller' is "
                f"{scenario.controller!r}")
        # The estimator uses the controller's model of the vehicle: a mismatch shows up in
        # the estimate (as a force), which the controller then cancels.
        estimator = ForceEstimator.AddToBuilder(
            builder=builder, vehicle=controller_vehicle or scenario.vehicle,
            config=scenario.force_estimator, plant=plant, controller=controller,
            rotor_thrusts=loop.rotor_thrusts, name="force_estimator")
        logged.append(("external_force_estimate",
                       estimator.get_external_force_estimate_output_port()))

    # One logger of all the signals side by side: each VectorLogSink adds its own periodic
    # event, which the Simulator handles on every step (measured 0.4 us per derivative
    # evaluation per logger on seed case 2).
    signals = builder.AddNamedSystem("logged_signals", Multiplexer([port.size() for _, port in logged]))
    columns, start = {}, 0
    for index, (name, port) in enumerate(logged):
        builder.Connect(port, signals.get_input_port(index))
        columns[name] = slice(start, start + port.size())
        start += port.size()
    logger = LogVectorOutput(signals.get_output_port(), builder, scenario.simulation.log_period_s)
    logger.set_name("log")
    diagram = builder.Build()
    diagram.set_name("drake_quad_flight")
    return FlightDiagram(diagram=diagram, plant=plant, controller=controller,
                         force_injector=forces, logger=logger, log_columns=columns,
                         force_estimator=estimator)


class CollisionMonitor:
    """A Simulator monitor: terminates the run when the centre of mass hits something.

    After every integrator step it tests the straight chord from the previous step's position
    to the new one, so a box thinner than one step's travel is not skipped: a box is hit when
    the chord enters its open interior (exact slab test, Kay and Kajiya 1986), the floor when
    z <= the bounds' lowest z, the bounds when the position leaves them (the bounds are convex,
    so the end points decide). The reported time is the end of that step (its length is at most
    `simulator_config.max_step_size`), the position the chord's entry point. The test is a numba
    function over the BoxIndex buckets the chord touches: it runs after every step, thousands
    of times per flight.
    """

    def __init__(self, *, world, plant, root_context):
        self._plant = plant
        self._state = plant.GetMyContextFromRoot(root_context).get_continuous_state_vector()
        self._checker = ChordChecker(world)
        self._previous = None
        self.collision = None

    def __call__(self, root_context):
        p1 = self._state.get_value()[0:3]
        if self._previous is None:
            self._previous = p1.copy()
        found = self._checker.hit_and_advance(self._previous, p1)
        if found is None:
            return EventStatus.Succeeded()
        obstacle, point = found
        self.collision = Collision(time_s=root_context.get_time(), position_W_m=list(point),
                                   obstacle=obstacle)
        return EventStatus.ReachedTermination(
            self._plant, f"collision with {obstacle} at t = {root_context.get_time():.3f} s")


# What _first_chord_hit found, when it is not the index of a box.
_NO_HIT = -1
_FLOOR = -2
_BOUNDS = -3


class ChordChecker:
    """What a straight chord of the flown path hits: true boxes, the floor, the bounds."""

    def __init__(self, world):
        lo, hi = world.box_arrays()
        self._names = [box.name for box in world.blocks]
        # Only the boxes in the buckets the chord touches are tested (drake_quad.planning.box_index).
        index = BoxIndex(lo, hi)
        self._arrays = (index.lo, index.hi, np.asarray(index.origin, dtype=float),
                        np.asarray(index.dims, dtype=np.int64), float(index.bucket_size_m),
                        np.asarray(index.bucket_starts, dtype=np.int64),
                        np.asarray(index.bucket_items, dtype=np.int64),
                        np.asarray(index.large, dtype=np.int64),
                        np.asarray(world.bounds_min, dtype=float), np.asarray(world.bounds_max, dtype=float))
        self._t = np.zeros(1)

    def hit(self, p0, p1):
        """Returns (name, entry point) of what the chord p0 -> p1 (m, W) hits first, or None.

        Resting on the floor (z at the floor and not descending) is a take-off, not a hit.
        """
        return self.hit_and_advance(np.array(p0, dtype=float), np.asarray(p1, dtype=float))

    def hit_and_advance(self, p0, p1):
        """hit(p0, p1), then p0[0:3] = p1[0:3] (p0: a float array (3,) the caller keeps)."""
        start = (float(p0[0]), float(p0[1]), float(p0[2]))
        what = _first_chord_hit(p0, p1, *self._arrays, self._t)
        if what == _NO_HIT:
            return None
        end = (float(p1[0]), float(p1[1]), float(p1[2]))
        if what == _FLOOR:
            return "floor", end
        if what == _BOUNDS:
            return "bounds", end
        t = float(self._t[0])
        return self._names[what], tuple(a + t * (b - a) for a, b in zip(start, end))


@numba.njit(cache=True)
def _chord_entry_fraction(p0, p1, lo, hi, box):
    """_chord_entry for box `box` of (lo, hi); -1.0 when the chord misses it."""
    t_enter, t_exit = 0.0, 1.0
    for axis in range(3):
        a, b, low, high = p0[axis], p1[axis], lo[box, axis], hi[box, axis]
        if (a <= low and b <= low) or (a >= high and b >= high):
            return -1.0  # both ends beyond one face: the common case, rejected at once
        d = b - a
        if d == 0.0:
            continue  # parallel to this slab and strictly inside it
        t_low, t_high = (low - a) / d, (high - a) / d
        if t_low > t_high:
            t_low, t_high = t_high, t_low
        t_enter = max(t_enter, t_low)
        t_exit = min(t_exit, t_high)
        if t_enter >= t_exit:
            return -1.0
    return t_enter


@numba.njit(cache=True)
def _first_chord_hit(p0, p1, lo, hi, origin, dims, bucket_size_m, starts, items, large, bounds_min,
                     bounds_max, t_out):
    """What the chord p0 -> p1 hits first (ChordChecker.hit): _FLOOR, _BOUNDS, the index of the
    box whose open interior it enters first (the lower index on a tie; t_out[0] = the entry
    fraction in [0, 1]) or _NO_HIT. The candidates are the large boxes and those listed in the
    buckets the chord's bounding box overlaps (BoxIndex). Then p0[0:3] = p1[0:3]."""
    start = (p0[0], p0[1], p0[2])
    end = (p1[0], p1[1], p1[2])
    p0[0], p0[1], p0[2] = end
    x, y, z = end
    if z < bounds_min[2] or (z == bounds_min[2] and z < start[2]):
        return _FLOOR
    if not (bounds_min[0] <= x <= bounds_max[0] and bounds_min[1] <= y <= bounds_max[1] and z <= bounds_max[2]):
        return _BOUNDS
    first, first_t = _NO_HIT, 2.0
    for box in large:
        t = _chord_entry_fraction(start, end, lo, hi, box)
        if t >= 0.0 and (t < first_t or (t == first_t and box < first)):
            first, first_t = box, t
    if lo.shape[0] > 0:
        first_bucket = np.empty(3, dtype=np.int64)
        last_bucket = np.empty(3, dtype=np.int64)
        for axis in range(3):
            a, b = min(start[axis], end[axis]), max(start[axis], end[axis])
            n = dims[axis]
            first_bucket[axis] = min(max(math.floor((a - origin[axis]) / bucket_size_m), 0), n - 1)
            last_bucket[axis] = min(max(math.floor((b - origin[axis]) / bucket_size_m), 0), n - 1)
        for i in range(first_bucket[0], last_bucket[0] + 1):
            for j in range(first_bucket[1], last_bucket[1] + 1):
                for k in range(first_bucket[2], last_bucket[2] + 1):
                    bucket = (i * dims[1] + j) * dims[2] + k
                    for entry in range(starts[bucket], starts[bucket + 1]):
                        box = items[entry]
                        t = _chord_entry_fraction(start, end, lo, hi, box)
                        if t >= 0.0 and (t < first_t or (t == first_t and box < first)):
                            first, first_t = box, t
    t_out[0] = first_t
    return first


def _chord_entry(p0, p1, lo, hi):
    """Fraction t in [0, 1] where the segment p0 -> p1 enters the open box (lo, hi), or None."""
    t = _chord_entry_fraction(tuple(map(float, p0)), tuple(map(float, p1)),
                              np.array([lo], dtype=float), np.array([hi], dtype=float), 0)
    return None if t < 0.0 else t


def _make_simulator(flight: FlightDiagram, scenario, x0):
    legacy = [key for key in LEGACY_SIMULATOR_KEYS if getattr(scenario.simulation, key) is not None]
    if legacy:
        raise ScenarioError(
            f"{scenario.name or 'scenario'}: 'simulation.{legacy[0]}' is the legacy spelling of "
            f"'simulator_config.{LEGACY_SIMULATOR_KEYS[legacy[0]]}': set that instead, or call "
            "Scenario.validate(), which moves it there")
    simulator = Simulator(flight.diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    context = simulator.get_mutable_context()
    flight.plant.GetMyMutableContextFromRoot(context).SetContinuousState(x0)
    return simulator


def _read_log(flight: FlightDiagram, root_context) -> FlightLog:
    log = flight.logger.FindLog(root_context)
    data = log.data().T
    columns = flight.log_columns

    def signal(name):
        return data[:, columns[name]].copy() if name in columns else None

    return FlightLog(t_s=log.sample_times().copy(), state=signal("state"), desired=signal("desired"),
                     attitude_error=signal("attitude_error")[:, 0], rotor_thrusts_N=signal("rotor_thrusts"),
                     external_force_W_N=signal("external_force"),
                     external_force_estimate_W_N=signal("external_force_estimate"),
                     rotor_thrust_commands_N=signal("rotor_thrust_commands"),
                     allocation_status=signal("allocation_status"))


def _progress_printer(total_s):
    def show(t):
        sys.stderr.write(f"\r  simulating: t = {t:6.1f} / {total_s:.1f} s")
        sys.stderr.flush()
    return show


def simulate(scenario, plan, world, *, duration_s=None, controller_vehicle=None,
             progress=None):
    """Simulates one flight of `plan`; returns (FlightLog, Collision | None, SimulationStats).

    Args:
      duration_s: simulated time (s); default flight_duration_s(scenario, plan).
      progress: None, or a callable taking the simulated time, called about once per
        simulated second.
    """
    flight = build_flight_diagram(scenario, plan, controller_vehicle=controller_vehicle)
    x0 = initial_state(scenario, plan.start)
    simulator = _make_simulator(flight, scenario, x0)
    root_context = simulator.get_mutable_context()
    monitor = CollisionMonitor(world=world, plant=flight.plant, root_context=root_context)
    simulator.set_monitor(monitor)
    t_final = duration_s if duration_s is not None else flight_duration_s(
        scenario, plan.trajectory.end_time())

    wall_start = time.perf_counter()
    simulator.Initialize()
    if progress is None:
        simulator.AdvanceTo(t_final)
    else:
        t = 0.0
        while t < t_final and monitor.collision is None:
            t = min(t + 1.0, t_final)
            simulator.AdvanceTo(t)
            progress(root_context.get_time())
    wall_time_s = time.perf_counter() - wall_start

    log = _read_log(flight, root_context)
    integrator = simulator.get_integrator()
    sim_duration_s = root_context.get_time()
    stats = SimulationStats(
        sim_duration_s=sim_duration_s,
        planned_duration_s=t_final,
        wall_time_s=wall_time_s,
        realtime_factor=sim_duration_s / wall_time_s if wall_time_s > 0 else math.inf,
        integrator=integrator_stats(scenario.simulator_config, integrator))
    return log, monitor.collision, stats


def clip_to_limits(log: FlightLog, vehicle) -> FlightLog:
    """The log with rotor thrusts clipped as the plant applies them."""
    return dataclasses.replace(log, rotor_thrusts_N=vehicle.clip_rotor_thrusts(log.rotor_thrusts_N))


def fly(scenario, *, plan=None, world=None, duration_s=None, controller_vehicle=None,
        progress=False) -> FlightResult:
    """Plans (unless given a plan) and flies a scenario.

    Args:
      scenario: a Scenario.
      plan: a precomputed Plan of the scenario's world (planned if None).
      duration_s: overrides the simulated time (s).
      controller_vehicle: the controller's model of the vehicle (default: the plant's).
      progress: print the simulated time to stderr about once per simulated second.
    """
    world = world or load_world(scenario.world)
    if plan is None:
        plan = make_plan(world, start=scenario.start, goal=scenario.goal, config=scenario.planner,
                         vehicle=scenario.vehicle, yaw_rad=scenario.yaw_rad)
    t_final = duration_s if duration_s is not None else flight_duration_s(
        scenario, plan.trajectory.end_time())
    printer = _progress_printer(t_final) if progress else None
    log, collision, stats = simulate(scenario, plan, world, duration_s=t_final,
                                    controller_vehicle=controller_vehicle, progress=printer)
    if progress:
        sys.stderr.write("\n")
    log = clip_to_limits(log, scenario.vehicle)
    metrics = flight_metrics(log, scenario=scenario, plan=plan, world=world,
                             collision=collision, stats=stats)
    return FlightResult(scenario=scenario, plan=plan, world=world, log=log, metrics=metrics,
                        collision=collision)
