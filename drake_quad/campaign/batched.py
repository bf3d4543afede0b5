"""Batched flights: B vehicles flying one plan in ONE Diagram, each system carrying a leading
batch axis.

  the reference of the shared plan (closed_loop.add_reference) -- desired (18) --+
  BatchedQuadrotorPlant.state (12 B) --------------------------------------------+--> BatchedSe3Controller
  BatchedSe3Controller.rotor_thrusts (4 B) --> BatchedQuadrotorPlant.rotor_thrusts
  BatchedForceInjector.external_force (3 B) --> BatchedQuadrotorPlant.external_force
  [estimate_forces] BatchedForceEstimator (state, rotor_thrusts) --> controller estimate (3 B)
                    and its rates (6 B)

Vehicle i's signals are rows [12 i, 12 i + 12) of the state, [4 i, 4 i + 4) of the thrusts and
so on. The calc methods are thin: each reshapes its inputs to (B, n) and calls the numba kernel
the single-vehicle LeafSystem also calls (quadrotor_derivatives, se3_control,
force_estimator_derivatives / force_estimator_outputs), so a batch of one evaluates exactly what
a single flight evaluates.

A vehicle whose chord from one integrator step to the next enters a box, the floor or the bounds
(BatchedCollisionMonitor, with the ChordChecker of drake_quad.simulation.flight) is frozen: its
derivatives are zero from then on and its log ends there. A vehicle at which a kernel fails
(Euler singularity, undefined desired attitude) is frozen and gets an error row with the
message a single flight would raise. The others fly on; the run
stops when every vehicle is frozen.

Same result as single flights: the batch shares one integrator. With a fixed-step scheme
(runge_kutta2) every vehicle sees the same steps as alone, and batched = single to rounding
(tests/test_campaign_batched.py, B = 1 and B = 16). An error-controlled scheme picks each step
for the worst vehicle of the batch (Drake's error norm is a max over the state), so the batch
takes smaller steps than most of its vehicles would alone and its results agree with single
flights to the integrator's accuracy, not to rounding.
"""

import dataclasses
import time

import numba
import numpy as np
from pydrake.systems.framework import BasicVector, DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

from drake_quad.control.base import DESIRED_SIZE, NUM_ROTORS
from drake_quad.control.force_estimator import (
    OBSERVER_STATE_SIZE,
    force_estimator_derivatives,
    force_estimator_outputs,
    force_estimator_parameters,
)
from drake_quad.control.se3 import (
    FORCE_ESTIMATE_SIZE,
    _singularity_error,
    se3_control,
    se3_parameters,
    se3_terms,
)
from drake_quad.errors import EulerSingularityError
from drake_quad.simulation.closed_loop import add_reference
from drake_quad.simulation.flight import (
    ChordChecker,
    FlightDiagram,
    _make_simulator,
    clip_to_limits,
    initial_state,
)
from drake_quad.simulation.flight import flight_duration_s as scenario_duration_s
from drake_quad.simulation.forces import EDGE_EVENT_PERIOD_S, total_force_W_N
from drake_quad.simulation.log import FlightLog
from drake_quad.simulation.metrics import Collision, SimulationStats, flight_metrics, integrator_stats
from drake_quad.simulation.plant import EULER_SINGULARITY_COS_PHI, plant_parameters, quadrotor_derivatives
from drake_quad.vehicle import STATE_SIZE


class _Freezer:
    """Which vehicles of a batch still fly, and why the others stopped (shared by the systems
    of one batched Diagram; a Diagram belongs to one simulation)."""

    def __init__(self, size: int):
        self.active = np.ones(size, dtype=bool)
        # index -> the exception a single flight would have raised.
        self.failures = {}

    def fail(self, index: int, error: Exception):
        if self.active[index]:
            self.active[index] = False
            self.failures[index] = error


def _run_kernel(kernel, rows, on_failure):
    """Calls kernel(start) for the batch rows start.. and again past every failing row.

    kernel(start) returns -1 or the index (relative to start) of the first row it could not
    evaluate; on_failure(row) records that row, and the rows after it are evaluated again.
    """
    start = 0
    while start < rows:
        status = kernel(start)
        if status < 0:
            return
        on_failure(start + status)
        start += status + 1


class BatchedQuadrotorPlant(LeafSystem):
    """B quadrotors (drake_quad.simulation.plant's model), one per batch row.

    .. pydrake_system::

        name: BatchedQuadrotorPlant
        input_ports:
        - rotor_thrusts
        - external_force
        output_ports:
        - state

    rotor_thrusts (4 B, N), external_force (3 B, N, world frame), state (12 B): vehicle i's rows
    as in QuadrotorPlant. Frozen vehicles have zero derivatives.
    """

    def __init__(self, *, vehicles, freezer: _Freezer | None = None):
        super().__init__()
        self._size = len(vehicles)
        self._params = np.stack([plant_parameters(v) for v in vehicles])
        # Shared with the other systems of the Diagram (a fresh one when built alone).
        self._freezer = freezer if freezer is not None else _Freezer(len(vehicles))
        self._derivatives = np.zeros((self._size, STATE_SIZE))
        self._rotor_thrusts_port = self.DeclareVectorInputPort("rotor_thrusts", NUM_ROTORS * self._size)
        self._external_force_port = self.DeclareVectorInputPort("external_force", 3 * self._size)
        index = self.DeclareContinuousState(STATE_SIZE * self._size)
        self._state_port = self.DeclareStateOutputPort("state", index)

    def get_rotor_thrusts_input_port(self):
        return self._rotor_thrusts_port

    def get_external_force_input_port(self):
        return self._external_force_port

    def get_state_output_port(self):
        return self._state_port

    def DoCalcTimeDerivatives(self, context, derivatives):
        n = self._size
        state = context.get_continuous_state_vector().get_value().reshape(n, STATE_SIZE)
        thrusts = self._rotor_thrusts_port.Eval(context).reshape(n, NUM_ROTORS)
        force = self._external_force_port.Eval(context).reshape(n, 3)
        out, params = self._derivatives, self._params

        def failure(row):
            out[row] = 0.0
            self._freezer.fail(row, EulerSingularityError(
                f"QuadrotorPlant: Z-X-Y Euler singularity at t = {context.get_time():.9g} s, "
                f"|cos(phi)| < {EULER_SINGULARITY_COS_PHI:g} (phi = {state[row, 6]!r} rad)"))

        _run_kernel(lambda s: quadrotor_derivatives(state[s:], thrusts[s:], force[s:], params[s:],
                                                    out[s:]), n, failure)
        out[~self._freezer.active] = 0.0
        derivatives.SetFromVector(out.reshape(-1))


class BatchedSe3Controller(LeafSystem):
    """The SE(3) law (drake_quad.control.se3) for B vehicles sharing one reference.

    .. pydrake_system::

        name: BatchedSe3Controller
        input_ports:
        - state
        - desired
        - external_force_estimate
        - external_force_estimate_rates
        output_ports:
        - rotor_thrusts
        - attitude_error

    state (12 B); desired (18, shared by every vehicle); external_force_estimate (3 B, N, W) and
    its rates (6 B), read when constructed with estimate_forces (else zero); rotor_thrusts (4 B, N); attitude_error
    (B, Psi). A frozen vehicle's outputs are zero.
    """

    def __init__(self, *, vehicles, gains, freezer: _Freezer | None = None,
                 estimate_forces: bool = False):
        super().__init__()
        n = self._size = len(vehicles)
        # Read the estimate ports (connect both): HasValue on a connected port evaluates it, so
        # asking on every evaluation would compute the estimate twice.
        self._estimate_forces = estimate_forces
        self._params = np.stack([se3_parameters(v, g) for v, g in zip(vehicles, gains)])
        # Shared with the other systems of the Diagram (a fresh one when built alone).
        self._freezer = freezer if freezer is not None else _Freezer(len(vehicles))
        self._desired = np.zeros((n, DESIRED_SIZE))
        self._force_estimate = np.zeros((n, FORCE_ESTIMATE_SIZE))
        self._rotor_thrusts = np.zeros((n, NUM_ROTORS))
        self._attitude_error = np.zeros(n)
        self._state_port = self.DeclareVectorInputPort("state", STATE_SIZE * n)
        self._desired_port = self.DeclareVectorInputPort("desired", DESIRED_SIZE)
        self._estimate_port = self.DeclareVectorInputPort("external_force_estimate", 3 * n)
        self._rates_port = self.DeclareVectorInputPort("external_force_estimate_rates", 6 * n)
        depends_on = {self.all_input_ports_ticket()}
        self._rotor_thrusts_port = self.DeclareVectorOutputPort(
            "rotor_thrusts", NUM_ROTORS * n, self.CalcRotorThrusts, prerequisites_of_calc=depends_on)
        self._attitude_error_port = self.DeclareVectorOutputPort(
            "attitude_error", n, self.CalcAttitudeError, prerequisites_of_calc=depends_on)

    def get_state_input_port(self):
        return self._state_port

    def get_desired_input_port(self):
        return self._desired_port

    def get_external_force_estimate_input_port(self):
        return self._estimate_port

    def get_external_force_estimate_rates_input_port(self):
        return self._rates_port

    def get_rotor_thrusts_output_port(self):
        return self._rotor_thrusts_port

    def get_attitude_error_output_port(self):
        return self._attitude_error_port

    def _law(self, context):
        n = self._size
        state = self._state_port.Eval(context).reshape(n, STATE_SIZE)
        self._desired[:] = self._desired_port.Eval(context)
        estimate = self._force_estimate
        if self._estimate_forces:
            estimate[:, 0:3] = self._estimate_port.Eval(context).reshape(n, 3)
            estimate[:, 3:9] = self._rates_port.Eval(context).reshape(n, 6)
        desired, params = self._desired, self._params
        thrusts, psi = self._rotor_thrusts, self._attitude_error

        def failure(row):
            status = se3_terms(state[row], desired[row], estimate[row], params[row])[0]
            self._freezer.fail(row, _singularity_error(status, state[row], desired[row],
                                                       estimate[row], params[row]))

        _run_kernel(lambda s: se3_control(state[s:], desired[s:], estimate[s:], params[s:],
                                          thrusts[s:], psi[s:]), n, failure)
        frozen = ~self._freezer.active
        thrusts[frozen] = 0.0
        psi[frozen] = 0.0

    def CalcRotorThrusts(self, context, output: BasicVector):
        self._law(context)
        output.SetFromVector(self._rotor_thrusts.reshape(-1))

    def CalcAttitudeError(self, context, output: BasicVector):
        self._law(context)
        output.SetFromVector(self._attitude_error)


class BatchedForceEstimator(LeafSystem):
    """The momentum-based external-force observer (drake_quad.control.force_estimator) for B
    vehicles.

    .. pydrake_system::

        name: BatchedForceEstimator
        input_ports:
        - state
        - rotor_thrusts
        output_ports:
        - external_force_estimate
        - external_force_estimate_rates

    state (12 B), rotor_thrusts (4 B, N); external_force_estimate (3 B, N, W), a function of the
    observer state only; external_force_estimate_rates (6 B), of the observer and plant states.
    Continuous state (6 B): [q_W (N s), f_ext_hat_W (N)] per vehicle, q_W = m v_WB(0) at start.
    """

    def __init__(self, *, vehicles, configs, freezer: _Freezer | None = None):
        super().__init__()
        n = self._size = len(vehicles)
        self._params = np.stack([force_estimator_parameters(v, c) for v, c in zip(vehicles, configs)])
        self._mass_kg = self._params[:, 0].copy()
        # Shared with the other systems of the Diagram (a fresh one when built alone).
        self._freezer = freezer if freezer is not None else _Freezer(len(vehicles))
        self._derivatives = np.zeros((n, OBSERVER_STATE_SIZE))
        self._rates = np.zeros((n, 6))
        self._residual = np.zeros((n, 3))
        self._state_port = self.DeclareVectorInputPort("state", STATE_SIZE * n)
        self._rotor_thrusts_port = self.DeclareVectorInputPort("rotor_thrusts", NUM_ROTORS * n)
        self.DeclareContinuousState(OBSERVER_STATE_SIZE * n)
        self._estimate_port = self.DeclareVectorOutputPort(
            "external_force_estimate", 3 * n, self.CalcExternalForceEstimate,
            prerequisites_of_calc={self.xc_ticket()})
        self._rates_port = self.DeclareVectorOutputPort(
            "external_force_estimate_rates", 6 * n, self.CalcExternalForceEstimateRates,
            prerequisites_of_calc={self.xc_ticket(), self._state_port.ticket()})
        self.DeclareInitializationUnrestrictedUpdateEvent(self._Initialize)

    def get_state_input_port(self):
        return self._state_port

    def get_rotor_thrusts_input_port(self):
        return self._rotor_thrusts_port

    def get_external_force_estimate_output_port(self):
        return self._estimate_port

    def get_external_force_estimate_rates_output_port(self):
        return self._rates_port

    def _Initialize(self, context, state):
        n = self._size
        v_WB = self._state_port.Eval(context).reshape(n, STATE_SIZE)[:, 3:6]
        observer = np.zeros((n, OBSERVER_STATE_SIZE))
        observer[:, 0:3] = self._mass_kg[:, np.newaxis] * v_WB
        state.get_mutable_continuous_state().get_mutable_vector().SetFromVector(observer.reshape(-1))

    def _observer_state(self, context):
        return context.get_continuous_state_vector().get_value().reshape(self._size, OBSERVER_STATE_SIZE)

    def DoCalcTimeDerivatives(self, context, derivatives):
        n = self._size
        state = self._state_port.Eval(context).reshape(n, STATE_SIZE)
        thrusts = self._rotor_thrusts_port.Eval(context).reshape(n, NUM_ROTORS)
        force_estimator_derivatives(state, thrusts, self._observer_state(context), self._params,
                                    self._derivatives)
        self._derivatives[~self._freezer.active] = 0.0
        derivatives.SetFromVector(self._derivatives.reshape(-1))

    def CalcExternalForceEstimate(self, context, output: BasicVector):
        output.SetFromVector(self._observer_state(context)[:, 3:6].reshape(-1))

    def CalcExternalForceEstimateRates(self, context, output: BasicVector):
        n = self._size
        state = self._state_port.Eval(context).reshape(n, STATE_SIZE)
        force_estimator_outputs(state, self._observer_state(context), self._params, self._rates,
                                self._residual)
        output.SetFromVector(self._rates.reshape(-1))


class BatchedForceInjector(LeafSystem):
    """Timed external-force pulses (drake_quad.simulation.forces) per vehicle of a batch.

    .. pydrake_system::

        name: BatchedForceInjector
        output_ports:
        - external_force

    external_force (3 B, N, W): vehicle i's rows are the sum of its active pulses, held in a
    discrete state updated at every edge of every vehicle's pulses (the mechanism of
    ExternalForceInjector).
    """

    def __init__(self, *, pulse_lists):
        super().__init__()
        self._pulse_lists = [tuple(pulses) for pulses in pulse_lists]
        edges = sorted({t for pulses in self._pulse_lists for p in pulses
                        for t in (p.t_start_s, p.t_end_s)})
        index = self.DeclareDiscreteState(BasicVector(self._forces_at(0.0)))
        self._force_port = self.DeclareStateOutputPort("external_force", index)
        self.DeclareInitializationDiscreteUpdateEvent(self._UpdateForce)
        for t_edge in edges:
            self.DeclarePeriodicDiscreteUpdateEvent(period_sec=EDGE_EVENT_PERIOD_S,
                                                    offset_sec=t_edge, update=self._UpdateForce)

    def _forces_at(self, t):
        return np.concatenate([total_force_W_N(pulses, t) for pulses in self._pulse_lists])

    def _UpdateForce(self, context, discrete_state):
        discrete_state.get_mutable_vector().SetFromVector(self._forces_at(context.get_time()))

    def get_external_force_output_port(self):
        return self._force_port


class BatchedCollisionMonitor:
    """Simulator monitor: freezes each vehicle whose last step's chord hit something.

    drake_quad.simulation.flight.ChordChecker decides every hit, as for a single flight; a
    numpy pre-test over the whole batch picks the few vehicles worth asking: those at or below
    the floor, outside the bounds, or whose chord's bounding box overlaps a box's open interior
    (no chord can enter a box otherwise). The reported time is the end of the step.
    """

    def __init__(self, *, world, plant, root_context, freezer: _Freezer, size: int):
        self._plant = plant
        self._state = plant.GetMyContextFromRoot(root_context).get_continuous_state_vector()
        self._freezer = freezer
        self._size = size
        self._checker = ChordChecker(world)
        lo, hi = world.box_arrays()
        self._lo = np.asarray(lo, dtype=float).reshape(-1, 3)
        self._hi = np.asarray(hi, dtype=float).reshape(-1, 3)
        self._candidate = np.zeros(size, dtype=np.bool_)
        self._bounds_min = np.asarray(world.bounds_min, dtype=float)
        self._bounds_max = np.asarray(world.bounds_max, dtype=float)
        self._previous = None
        self.collisions = {}

    def __call__(self, root_context):
        p1 = self._state.get_value().reshape(self._size, STATE_SIZE)[:, 0:3].copy()
        p0 = self._previous if self._previous is not None else p1
        self._previous = p1
        active = self._freezer.active
        t = root_context.get_time()
        for i in np.nonzero(active & self._candidates(p0, p1))[0]:
            found = self._checker.hit(tuple(p0[i]), tuple(p1[i]))
            if found is not None:
                obstacle, point = found
                self.collisions[i] = Collision(time_s=t, position_W_m=[float(v) for v in point],
                                               obstacle=obstacle)
                active[i] = False
        if not active.any():
            return EventStatus.ReachedTermination(self._plant, "every vehicle of the batch stopped")
        return EventStatus.Succeeded()

    def _candidates(self, p0, p1):
        _chord_candidates(p0, p1, self._lo, self._hi, self._bounds_min, self._bounds_max,
                          self._candidate)
        return self._candidate


@numba.njit(cache=True)
def _chord_candidates(p0, p1, lo, hi, bounds_min, bounds_max, out):
    """out[i]: vehicle i's chord p0[i] -> p1[i] may hit something: p1 is at or below the floor
    or outside the bounds, or the chord's bounding box overlaps a box's open interior. A numba
    loop: the same test in numpy cost ~30% more per step than the whole monitor needs."""
    for i in range(p0.shape[0]):
        out[i] = p1[i, 2] <= bounds_min[2]
        for axis in range(3):
            if p1[i, axis] < bounds_min[axis] or p1[i, axis] > bounds_max[axis]:
                out[i] = True
        k = 0
        while not out[i] and k < lo.shape[0]:
            overlap = True
            for axis in range(3):
                low, high = min(p0[i, axis], p1[i, axis]), max(p0[i, axis], p1[i, axis])
                if not (low < hi[k, axis] and high > lo[k, axis]):
                    overlap = False
                    break
            out[i] = overlap
            k += 1


@dataclasses.dataclass
class BatchFlight:
    """One vehicle's outcome in a batched Diagram."""

    log: FlightLog | None
    collision: Collision | None
    # The exception a single flight would have raised, or None.
    error: Exception | None
    stats: SimulationStats | None


def simulate_batch(scenarios, controller_vehicles, plan, world) -> list:
    """Flies B scenarios that share `plan` (and its world and log period) in one Diagram.

    Every scenario must use the se3 controller (with or without estimate_forces, the same for
    all) and the same simulation settings; they may differ in vehicle, gains, initial state,
    estimator gains and force pulses.

    Returns:
      [BatchFlight] in the order of `scenarios`; each log is cut at its vehicle's collision.
    """
    first = scenarios[0]
    size = len(scenarios)
    freezer = _Freezer(size)
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("quadrotors", BatchedQuadrotorPlant(
        vehicles=[s.vehicle for s in scenarios], freezer=freezer))
    controller = builder.AddNamedSystem("controllers", BatchedSe3Controller(
        vehicles=controller_vehicles, gains=[s.gains for s in scenarios], freezer=freezer,
        estimate_forces=first.estimate_forces))
    desired = add_reference(builder=builder, position_trajectory=plan.trajectory,
                            yaw_rad=first.yaw_rad)
    forces = builder.AddNamedSystem("external_forces", BatchedForceInjector(
        pulse_lists=[s.forces for s in scenarios]))
    builder.Connect(desired, controller.get_desired_input_port())
    builder.Connect(plant.get_state_output_port(), controller.get_state_input_port())
    builder.Connect(controller.get_rotor_thrusts_output_port(), plant.get_rotor_thrusts_input_port())
    builder.Connect(forces.get_external_force_output_port(), plant.get_external_force_input_port())
    logged = {"state": plant.get_state_output_port(), "desired": desired,
              "attitude_error": controller.get_attitude_error_output_port(),
              "rotor_thrusts": controller.get_rotor_thrusts_output_port(),
              "external_force": forces.get_external_force_output_port()}
    estimator = None
    if first.estimate_forces:
        estimator = builder.AddNamedSystem("force_estimators", BatchedForceEstimator(
            vehicles=controller_vehicles, configs=[s.force_estimator for s in scenarios],
            freezer=freezer))
        builder.Connect(plant.get_state_output_port(), estimator.get_state_input_port())
        builder.Connect(controller.get_rotor_thrusts_output_port(),
                        estimator.get_rotor_thrusts_input_port())
        builder.Connect(estimator.get_external_force_estimate_output_port(),
                        controller.get_external_force_estimate_input_port())
        builder.Connect(estimator.get_external_force_estimate_rates_output_port(),
                        controller.get_external_force_estimate_rates_input_port())
        logged["external_force_estimate"] = estimator.get_external_force_estimate_output_port()
    # One logger of every signal side by side, as drake_quad.simulation.flight logs.
    signals = builder.AddNamedSystem("logged_signals", Multiplexer([p.size() for p in logged.values()]))
    columns, start = {}, 0
    for index, (name, port) in enumerate(logged.items()):
        builder.Connect(port, signals.get_input_port(index))
        columns[name] = slice(start, start + port.size())
        start += port.size()
    logger = LogVectorOutput(signals.get_output_port(), builder, first.simulation.log_period_s)
    diagram = builder.Build()
    flight = FlightDiagram(diagram=diagram, plant=plant, controller=controller,
                           force_injector=forces, logger=logger, log_columns=columns,
                           force_estimator=estimator)
    x0 = np.concatenate([initial_state(s, plan.start) for s in scenarios])
    simulator = _make_simulator(flight, first, x0)
    root_context = simulator.get_mutable_context()
    monitor = BatchedCollisionMonitor(world=world, plant=plant, root_context=root_context,
                                      freezer=freezer, size=size)
    simulator.set_monitor(monitor)
    t_final = scenario_duration_s(first, plan.trajectory.end_time())

    wall_start = time.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(t_final)
    wall_time_s = time.perf_counter() - wall_start

    log = logger.FindLog(root_context)
    t_s, data = log.sample_times().copy(), log.data().T
    signals = {name: data[:, columns[name]] for name in columns}
    samples = len(t_s)
    integrator = simulator.get_integrator()
    t_end = root_context.get_time()
    results = []
    for i, scenario in enumerate(scenarios):
        error = freezer.failures.get(i)
        if error is not None:
            results.append(BatchFlight(log=None, collision=None, error=error, stats=None))
            continue
        collision = monitor.collisions.get(i)
        stop_s = collision.time_s if collision is not None else t_end
        # A single flight's log keeps a sample taken at its collision time (a step that ends on
        # a sample time is logged before the monitor stops the run): keep t <= t_collision.
        n = samples if collision is None else int(np.searchsorted(t_s[:samples], stop_s, side="right"))
        estimate = signals.get("external_force_estimate")
        thrusts = signals["rotor_thrusts"][:n, 4 * i:4 * i + 4].copy()
        log = FlightLog(
            t_s=t_s[:n], state=signals["state"][:n, 12 * i:12 * i + 12].copy(),
            desired=signals["desired"][:n].copy(), attitude_error=signals["attitude_error"][:n, i].copy(),
            rotor_thrusts_N=thrusts, rotor_thrust_commands_N=thrusts.copy(),
            external_force_W_N=signals["external_force"][:n, 3 * i:3 * i + 3].copy(),
            external_force_estimate_W_N=None if estimate is None else estimate[:n, 3 * i:3 * i + 3].copy())
        stats = SimulationStats(
            sim_duration_s=stop_s, planned_duration_s=t_final, wall_time_s=wall_time_s / size,
            realtime_factor=stop_s * size / wall_time_s if wall_time_s > 0 else float("inf"),
            integrator=integrator_stats(scenario.simulator_config, integrator))
        results.append(BatchFlight(log=clip_to_limits(log, scenario.vehicle), collision=collision,
                                   error=None, stats=stats))
    return results


def fly_batch_results(scenarios, controller_vehicles, plan, world) -> list:
    """simulate_batch, then each vehicle's FlightMetrics: [(BatchFlight, FlightMetrics | None)]."""
    flights = simulate_batch(scenarios, controller_vehicles, plan, world)
    out = []
    for scenario, flight in zip(scenarios, flights):
        metrics = None
        if flight.error is None:
            metrics = flight_metrics(flight.log, scenario=scenario, plan=plan, world=world,
                                     collision=flight.collision, stats=flight.stats)
        out.append((flight, metrics))
    return out
