"""Benchmarks of the plant, the controllers and the force estimator (wall clock, for `drake-quad bench`)."""

import math
import time

from pydrake.systems.framework import DiagramBuilder

import numpy as np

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
