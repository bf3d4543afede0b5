"""Cost of a controller LeafSystem on this machine: per-call timings and a closed-loop hover.

Every controller fulfils the Controller contract (drake_quad.control.base) and flies in the one
closed loop of drake_quad.simulation.closed_loop, so one set of measurements serves them all.
Timings are wall-clock (time.perf_counter) and belong in benchmarks, never in tests.
"""

import math
import time

import numpy as np

from drake_quad.control.base import DESIRED_SIZE
from drake_quad.vehicle import STATE_SIZE


def random_controller_inputs(calls: int, seed: int) -> tuple:
    """Seeded inputs near hover for timing a control law.

    Returns:
        (states (calls, 12), desired (calls, 18)) in the flight_log layouts: positions and
        velocities ~N(0, 0.3) (m, m/s), Z-X-Y Euler angles uniform in +-0.3 rad, body rates
        ~N(0, 0.5) rad/s; reference position through snap ~N(0, 0.3), psi_d and its two
        derivatives uniform in +-0.5.
    """
    rng = np.random.default_rng(seed)
    states = np.zeros((calls, STATE_SIZE))
    states[:, 0:6] = rng.normal(scale=0.3, size=(calls, 6))
    states[:, 6:9] = rng.uniform(-0.3, 0.3, size=(calls, 3))
    states[:, 9:12] = rng.normal(scale=0.5, size=(calls, 3))
    desired = np.zeros((calls, DESIRED_SIZE))
    desired[:, 0:15] = rng.normal(scale=0.3, size=(calls, 15))
    desired[:, 15:18] = rng.uniform(-0.5, 0.5, size=(calls, 3))
    return states, desired


def time_controller_calls(controller, states, desired, law, set_state) -> dict:
    """Times a control law's kernel alone and the controller's Drake evaluations.

    Args:
        controller: a controller LeafSystem (with or without continuous state).
        states, desired: (calls, 12) and (calls, 18) inputs (random_controller_inputs).
        law: law(state (1, 12), desired (1, 18)), the controller's kernel at a batch of one and
            a fixed internal state.
        set_state: set_state(context) writes that internal state into the controller's context
            (a no-op for a stateless controller).

    Returns:
        dict with calls, law_us (the kernel alone), calc_us (one evaluation of
        rotor_thrusts after an input change, the input change's own cost subtracted),
        derivatives_after_thrusts_us (the controller-state derivatives right after) and
        attitude_error_us (the attitude_error output), all in microseconds per call.
    """
    calls = len(states)
    state_rows = [states[i:i + 1] for i in range(calls)]
    desired_rows = [desired[i:i + 1] for i in range(calls)]
    law(state_rows[0], desired_rows[0])  # numba: compile or load from the cache first
    start = time.perf_counter()
    for s, d in zip(state_rows, desired_rows):
        law(s, d)
    law_us = (time.perf_counter() - start) / calls * 1e6

    context = controller.CreateDefaultContext()
    set_state(context)
    state_port = controller.get_state_input_port()
    controller.get_desired_input_port().FixValue(context, desired[0])
    thrust_port = controller.get_rotor_thrusts_output_port()
    psi_port = controller.get_attitude_error_output_port()
    derivatives = controller.AllocateTimeDerivatives()

    start = time.perf_counter()
    for s in states:
        state_port.FixValue(context, s)
    fix_us = (time.perf_counter() - start) / calls * 1e6
    start = time.perf_counter()
    for s in states:
        state_port.FixValue(context, s)
        thrust_port.Eval(context)
    calc_us = (time.perf_counter() - start) / calls * 1e6 - fix_us
    start = time.perf_counter()
    for s in states:
        state_port.FixValue(context, s)
        thrust_port.Eval(context)
        controller.CalcTimeDerivatives(context, derivatives)
    derivatives_us = (time.perf_counter() - start) / calls * 1e6 - fix_us - calc_us
    start = time.perf_counter()
    for s in states:
        state_port.FixValue(context, s)
        psi_port.Eval(context)
    psi_us = (time.perf_counter() - start) / calls * 1e6 - fix_us
    return {
        "calls": calls,
        "law_us": law_us,
        "calc_us": calc_us,
        "derivatives_after_thrusts_us": derivatives_us,
        "attitude_error_us": psi_us,
    }


def time_closed_loop_hover(controller, vehicle, *, sim_duration_s: float = 10.0,
                           accuracy: float = 1e-4) -> dict:
    """Simulates QuadrotorPlant + controller hovering at (0, 0, 2) m from the study's initial
    perturbation (scenario.InitialPerturbation's defaults) with the error-controlled RK3
    integrator at `accuracy`, no logging.

    Returns:
        dict with hover_sim_duration_s, hover_wall_time_s, hover_realtime_factor,
        hover_derivative_evaluations and hover_final_position_error_m.
    """
    from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
    from pydrake.systems.framework import DiagramBuilder

    from drake_quad.simulation.closed_loop import add_closed_loop, add_reference
    from drake_quad.simulation.scenario import InitialPerturbation

    builder = DiagramBuilder()
    hover_point = [0.0, 0.0, 2.0]
    plant = add_closed_loop(builder=builder, plant_vehicle=vehicle, controller=controller,
                            desired=add_reference(builder=builder, hover_point_W_m=hover_point)).plant
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    perturbation = InitialPerturbation()
    x0 = np.concatenate([np.add(hover_point, perturbation.position_m), perturbation.velocity_m_s,
                         perturbation.euler_zxy_rad, perturbation.body_rates_rad_s])
    plant.GetMyMutableContextFromRoot(root).SetContinuousState(x0)
    integrator = ResetIntegratorFromFlags(simulator, "runge_kutta3", 0.1)
    integrator.set_target_accuracy(accuracy)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(sim_duration_s)
    wall = time.perf_counter() - start
    final = plant.GetMyContextFromRoot(root).get_continuous_state_vector().CopyToVector()
    error = math.sqrt(sum((final[i] - hover_point[i]) ** 2 for i in range(3)))
    return {
        "hover_sim_duration_s": sim_duration_s,
        "hover_wall_time_s": wall,
        "hover_realtime_factor": sim_duration_s / wall if wall > 0 else math.inf,
        "hover_derivative_evaluations": integrator.get_num_derivative_evaluations(),
        "hover_final_position_error_m": error,
    }
