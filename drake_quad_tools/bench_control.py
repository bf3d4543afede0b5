"""Benchmarks of the plant, the controllers and the force estimator (wall clock, for `drake-quad bench`)."""

import math
import time

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from drake_quad.control.backstepping import (
    BacksteppingController,
    BacksteppingGains,
    backstepping_control,
    backstepping_parameters,
)
from drake_quad.control.feedback_linearization import (
    FeedbackLinearizationController,
    FeedbackLinearizationGains,
    feedback_linearization_control,
    feedback_linearization_parameters,
)
from drake_quad.control.force_estimator import ForceEstimator
from drake_quad.control.se3 import FORCE_ESTIMATE_SIZE, Se3Controller, Se3Gains, se3_control, se3_parameters
from drake_quad.simulation.plant import QuadrotorPlant
from drake_quad.vehicle import STATE_SIZE, VehicleParams
from drake_quad_tools.controller_timing import (
    random_controller_inputs,
    time_closed_loop_hover,
    time_controller_calls,
)


def benchmark_plant(*, num_calls: int = 5000, sim_duration_s: float = 2.0) -> dict:
    """Measures the plant's cost on this machine.

    Returns a dict: derivative_us_per_call (one CalcTimeDerivatives, ports fixed, median of 5
    batches), and hover_realtime_factor (simulated / wall seconds for an open-loop hover of
    sim_duration_s with the default error-controlled RK3 integrator) with its derivative count.
    """
    from pydrake.systems.analysis import Simulator

    params = VehicleParams()
    plant = QuadrotorPlant(params=params)
    context = plant.CreateDefaultContext()
    hover_N = params.mass_kg * params.gravity_m_s2 / 4.0
    plant.get_rotor_thrusts_input_port().FixValue(context, [hover_N + 0.01, hover_N, hover_N - 0.01, hover_N])
    plant.get_external_force_input_port().FixValue(context, [0.1, -0.2, 0.3])
    context.SetContinuousState([0.1, 0.2, 0.3, 0.1, -0.1, 0.2, 0.1, -0.2, 0.3, 0.1, 0.2, -0.3])
    derivatives = plant.AllocateTimeDerivatives()
    batch = max(1, num_calls // 5)
    per_call = []
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(batch):
            plant.CalcTimeDerivatives(context, derivatives)
        per_call.append((time.perf_counter() - start) / batch)
    per_call.sort()

    builder = DiagramBuilder()
    hover_plant = QuadrotorPlant.AddToBuilder(builder=builder, params=params)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    plant_context = hover_plant.GetMyMutableContextFromRoot(root)
    hover_plant.get_rotor_thrusts_input_port().FixValue(plant_context, [hover_N] * 4)
    plant_context.SetContinuousState([0.0, 0.0, 1.0, 0.01, 0.01, 0.02, 0.1, 0.1, 0.1, 0.0, 0.0, 0.0])
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(sim_duration_s)
    wall = time.perf_counter() - start
    integrator = simulator.get_integrator()
    return {
        "derivative_us_per_call": per_call[len(per_call) // 2] * 1e6,
        "derivative_us_per_call_min": per_call[0] * 1e6,
        "hover_sim_duration_s": sim_duration_s,
        "hover_wall_time_s": wall,
        "hover_realtime_factor": sim_duration_s / wall if wall > 0 else math.inf,
        "hover_derivative_evaluations": integrator.get_num_derivative_evaluations(),
    }


def benchmark_controller(*, calls: int = 2000, seed: int = 0) -> dict:
    """Measures the controller's cost on this machine (wall clock; run on an idle machine).

    Returns the dicts of controller_timing.time_controller_calls (calls, law_us, calc_us,
    derivatives_after_thrusts_us (~0: this controller has no state), attitude_error_us) and
    time_closed_loop_hover (hover_*).
    """
    from drake_quad_tools.controller_timing import (
        random_controller_inputs,
        time_closed_loop_hover,
        time_controller_calls,
    )

    vehicle = VehicleParams()
    controller = Se3Controller(vehicle=vehicle)
    states, desired = random_controller_inputs(calls, seed)
    params = se3_parameters(vehicle, Se3Gains())[np.newaxis]
    no_estimate, thrusts, psi = np.zeros((1, FORCE_ESTIMATE_SIZE)), np.zeros((1, 4)), np.zeros(1)
    result = time_controller_calls(controller, states, desired,
                                   lambda s, d: se3_control(s, d, no_estimate, params, thrusts, psi),
                                   lambda context: None)
    result.update(time_closed_loop_hover(Se3Controller(vehicle=vehicle), vehicle))
    return result


def benchmark_feedback_linearization(*, calls: int = 2000, seed: int = 0) -> dict:
    """Measures the control law's cost (microseconds per call) at seeded random states.

    Returns:
        dict with calls, law_us (the kernel alone), calc_us (one Drake evaluation of the
        rotor_thrusts output after an input change, the input change's own cost subtracted),
        derivatives_after_thrusts_us (the thrust-state derivatives, served from the cache),
        attitude_error_us (the attitude_error output), and the hover_* numbers of
        controller_timing.time_closed_loop_hover.
    """
    vehicle = VehicleParams()
    controller = FeedbackLinearizationController(vehicle=vehicle)
    states, desired = random_controller_inputs(calls, seed)
    thrust_state = [vehicle.mass_kg * vehicle.gravity_m_s2, 0.3]
    params = feedback_linearization_parameters(vehicle, FeedbackLinearizationGains())[np.newaxis]
    controller_state, thrusts, derivative = np.array([thrust_state]), np.zeros((1, 4)), np.zeros((1, 2))
    result = time_controller_calls(
        controller, states, desired,
        lambda s, d: feedback_linearization_control(s, d, controller_state, params, thrusts, derivative),
        lambda ctx: controller.set_thrust_state(ctx, thrust_N=thrust_state[0],
                                                thrust_rate_N_per_s=thrust_state[1]))
    result.update(time_closed_loop_hover(FeedbackLinearizationController(vehicle=vehicle), vehicle))
    return result


def benchmark_backstepping(*, calls: int = 2000, seed: int = 0) -> dict:
    """Measures the control law's cost (microseconds per call) at seeded random states.

    Returns the dicts of controller_timing.time_controller_calls (calls, law_us, calc_us,
    derivatives_after_thrusts_us, attitude_error_us) and time_closed_loop_hover (hover_*).
    """
    vehicle = VehicleParams()
    controller = BacksteppingController(vehicle=vehicle)
    states, desired = random_controller_inputs(calls, seed)
    chi = [0.01, -0.02, 0.03, 0.001, -0.002, 0.003]
    params = backstepping_parameters(vehicle, BacksteppingGains())[np.newaxis]
    chi_row, thrusts, chi_dot, thrust_vector = np.array([chi]), np.zeros((1, 4)), np.zeros((1, 6)), np.zeros((1, 3))
    result = time_controller_calls(
        controller, states, desired,
        lambda s, d: backstepping_control(s, d, chi_row, params, thrusts, chi_dot, thrust_vector),
                                   lambda ctx: controller.set_integral_state(ctx, chi))
    result.update(time_closed_loop_hover(BacksteppingController(vehicle=vehicle), vehicle))
    return result


def benchmark_force_estimator(*, calls: int = 2000) -> dict:
    """CPU microseconds of one derivative evaluation and one estimate-output evaluation."""
    import time

    import numpy as np

    estimator = ForceEstimator(vehicle=VehicleParams())
    context = estimator.CreateDefaultContext()
    estimator.get_state_input_port().FixValue(context, np.linspace(0.1, 1.2, STATE_SIZE))
    estimator.get_rotor_thrusts_input_port().FixValue(context, [3.6, 3.7, 3.6, 3.5])
    context.SetContinuousState([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    derivatives = estimator.AllocateTimeDerivatives()
    start = time.process_time()
    for _ in range(calls):
        estimator.CalcTimeDerivatives(context, derivatives)
    derivative_us = (time.process_time() - start) / calls * 1e6
    states = [[0.1 + 1e-6 * i, 0.2, 0.3, 0.4, 0.5, 0.6] for i in range(calls)]
    start = time.process_time()
    for x in states:
        context.SetContinuousState(x)
    set_us = (time.process_time() - start) / calls * 1e6
    result = {"calls": calls, "derivative_us": derivative_us}
    for name, port in (("estimate_eval_us", estimator.get_external_force_estimate_output_port()),
                       ("rates_eval_us", estimator.get_external_force_estimate_rates_output_port())):
        start = time.process_time()
        for x in states:
            context.SetContinuousState(x)  # invalidates the cached output
            port.Eval(context)
        result[name] = (time.process_time() - start) / calls * 1e6 - set_us
    return result


class _FloorPlant(LeafSystem):
    """A 12-state plant doing no maths: reads its state and its input, writes zero derivatives."""

    def __init__(self):
        super().__init__()
        self._input = self.DeclareVectorInputPort("rotor_thrusts", 4)
        self.DeclareStateOutputPort("state", self.DeclareContinuousState(STATE_SIZE))
        self._zero = np.zeros(STATE_SIZE)

    def DoCalcTimeDerivatives(self, context, derivatives):
        context.get_continuous_state_vector().get_value()
        self._input.Eval(context)
        derivatives.SetFromVector(self._zero)


class _FloorController(LeafSystem):
    """A controller doing no maths: reads the state, writes constant rotor thrusts."""

    def __init__(self):
        super().__init__()
        self._input = self.DeclareVectorInputPort("state", STATE_SIZE)
        self.DeclareVectorOutputPort("rotor_thrusts", 4, self.CalcRotorThrusts)
        self._thrusts = np.full(4, 3.6)

    def CalcRotorThrusts(self, context, output):
        self._input.Eval(context)
        output.SetFromVector(self._thrusts)


def time_evaluation_floor(*, simulator_config, min_evaluations: int = 25000) -> dict:
    """Drake's own cost per derivative evaluation of a closed loop of two minimal Python
    LeafSystems (_FloorPlant, _FloorController), with the integrator of `simulator_config`
    (a pydrake SimulatorConfig, applied with ApplySimulatorConfig).

    Returns dict with evaluations, wall_time_s and us_per_evaluation.
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    builder = DiagramBuilder()
    plant = builder.AddSystem(_FloorPlant())
    controller = builder.AddSystem(_FloorController())
    builder.Connect(plant.get_output_port(), controller.get_input_port())
    builder.Connect(controller.get_output_port(), plant.get_input_port())
    simulator = Simulator(builder.Build())
    ApplySimulatorConfig(simulator_config, simulator)
    integrator = simulator.get_integrator()
    max_step_s = simulator_config.max_step_size
    simulator.Initialize()
    # The state never moves, so every step is max_step_s long; a few steps tell how many
    # evaluations one takes.
    simulator.AdvanceTo(10 * max_step_s)
    per_step = integrator.get_num_derivative_evaluations() / max(1, integrator.get_num_steps_taken())
    start_evaluations = integrator.get_num_derivative_evaluations()
    t_end = simulator.get_context().get_time() + min_evaluations / per_step * max_step_s
    start = time.perf_counter()
    simulator.AdvanceTo(t_end)
    wall = time.perf_counter() - start
    evaluations = integrator.get_num_derivative_evaluations() - start_evaluations
    return {"evaluations": evaluations, "wall_time_s": wall, "us_per_evaluation": wall / evaluations * 1e6}


def benchmark_evaluation_cost(scenario_path, *, repeats: int = 3) -> dict:
    """Our cost per derivative evaluation in a whole flight of a scenario (plan excluded) against
    Drake's floor (time_evaluation_floor) with the same integrator settings, measured in the
    same run, interleaved, medians of `repeats`.

    Returns dict with sim_duration_s, flight_wall_time_s, realtime_factor, derivative_evaluations,
    flight_us_per_evaluation, floor_us_per_evaluation, floor_evaluations and ratio (ours / floor).
    """
    from drake_quad.planning.planner import plan
    from drake_quad.planning.world import load_world
    from drake_quad.simulation.flight import flight_duration_s, simulate
    from drake_quad.simulation.scenario import load_scenario

    scenario = load_scenario(scenario_path)
    world = load_world(scenario.world)
    the_plan = plan(world, start=scenario.start, goal=scenario.goal, config=scenario.planner)
    duration = flight_duration_s(scenario, the_plan.trajectory.end_time())
    simulate(scenario, the_plan, world, duration_s=0.1)  # numba: compile or load the kernels first
    flights, floors = [], []
    for _ in range(repeats):
        flights.append(simulate(scenario, the_plan, world, duration_s=duration)[2])
        floors.append(time_evaluation_floor(simulator_config=scenario.simulator_config))
    wall = float(np.median([f.wall_time_s for f in flights]))
    evaluations = flights[0].integrator.derivative_evaluations
    ours_us = wall / evaluations * 1e6
    floor_us = float(np.median([f["us_per_evaluation"] for f in floors]))
    return {"sim_duration_s": duration, "flight_wall_time_s": wall, "realtime_factor": duration / wall,
            "derivative_evaluations": evaluations, "flight_us_per_evaluation": ours_us,
            "floor_us_per_evaluation": floor_us, "floor_evaluations": floors[0]["evaluations"],
            "ratio": ours_us / floor_us}


def benchmark_kernels(*, batch: int = 1000, calls: int = 2000, seed: int = 0) -> dict:
    """Microseconds of the SE(3) law and plant kernels per call at N = 1 and per vehicle at
    N = batch, on seeded inputs near hover (random_controller_inputs); medians of 5 repeats."""
    from drake_quad.simulation.plant import plant_parameters, quadrotor_derivatives

    vehicle = VehicleParams()
    states, desired = random_controller_inputs(batch, seed)
    se3_params = np.tile(se3_parameters(vehicle, Se3Gains()), (batch, 1))
    estimates = np.zeros((batch, FORCE_ESTIMATE_SIZE))
    thrusts, psi = np.zeros((batch, 4)), np.zeros(batch)
    hover_thrusts = np.full((batch, 4), vehicle.mass_kg * vehicle.gravity_m_s2 / 4.0)
    forces, derivatives = np.zeros((batch, 3)), np.zeros((batch, STATE_SIZE))
    plant_params = np.tile(plant_parameters(vehicle), (batch, 1))

    def se3(n):
        return lambda: se3_control(states[:n], desired[:n], estimates[:n], se3_params[:n], thrusts[:n], psi[:n])

    def plant(n):
        return lambda: quadrotor_derivatives(states[:n], hover_thrusts[:n], forces[:n], plant_params[:n],
                                             derivatives[:n])

    def per_call_us(function, repeats):
        function()  # numba: compile or load from the cache first
        times = []
        for _ in range(5):
            start = time.perf_counter()
            for _ in range(repeats):
                function()
            times.append((time.perf_counter() - start) / repeats * 1e6)
        return float(np.median(times))

    return {"batch": batch,
            "se3_us_at_1": per_call_us(se3(1), calls),
            "se3_us_per_vehicle_at_batch": per_call_us(se3(batch), max(1, calls // batch * 10)) / batch,
            "plant_us_at_1": per_call_us(plant(1), calls),
            "plant_us_per_vehicle_at_batch": per_call_us(plant(batch), max(1, calls // batch * 10)) / batch}
