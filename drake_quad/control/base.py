"""The controller contract: one base LeafSystem that owns the ports every controller has.

A controller reads the plant state and the reference and writes rotor thrusts and the attitude
error; the flight Diagram, the timings and the tests wire every controller through these ports
alone (drake_quad.simulation.closed_loop). To add a controller, derive from Controller, call
`super().__init__(vehicle=...)`, declare any extra inputs or state, and implement
`CalcRotorThrusts` and `CalcAttitudeError`; then register it in drake_quad.control.registry.

Port layouts:
  state (12): the plant state, drake_quad.vehicle (p_WB, v_WB in W; Z-X-Y Euler angles; w_WB_B).
  desired (18): [0:3] p_WD (m), [3:6] velocity (m/s), [6:9] acceleration (m/s^2), [9:12] jerk
    (m/s^3), [12:15] snap (m/s^4), all in world frame W; [15] yaw psi_d (rad), [16] its rate
    (rad/s), [17] its second derivative (rad/s^2).
  rotor_thrusts (4, N): the commanded thrust of each rotor, before any saturation.
  attitude_error (1): Psi = 1/2 tr(I - R_des^T R), dimensionless, in [0, 2] (each controller
    documents its R_des).
"""

import dataclasses

import numba
import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_quad.vehicle import STATE_SIZE, VehicleParams, inverse_mixer_matrix

# Length of the reference vector (layout in the module docstring).
DESIRED_SIZE = 18
# Number of rotors, and so of the rotor_thrusts output.
NUM_ROTORS = 4


# The inverse mixer (row-major 4x4) at the end of every control kernel's params row.
INVERSE_MIXER_NAMES = tuple(f"inverse_mixer_{row}{column}" for row in range(4) for column in range(4))
INVERSE_MIXER_SIZE = len(INVERSE_MIXER_NAMES)


def inverse_mixer_parameters(vehicle: VehicleParams) -> np.ndarray:
    """The inverse mixer of a vehicle as the (INVERSE_MIXER_SIZE,) tail of a kernel's params row."""
    return np.asarray(inverse_mixer_matrix(vehicle), dtype=float).reshape(-1)


@numba.njit(cache=True)
def write_rotor_thrusts(params, offset, u1, M_x, M_y, M_z, rotor_thrusts_N):
    """rotor_thrusts_N[0:4] = inverse mixer [u1 (N), M_B (N m)], the mixer read from
    params[offset:offset + 16] (row-major, inverse_mixer_parameters)."""
    for rotor in range(NUM_ROTORS):
        row = offset + 4 * rotor
        rotor_thrusts_N[rotor] = params[row] * u1 + params[row + 1] * M_x + params[row + 2] * M_y + params[row + 3] * M_z


class Controller(LeafSystem):
    """Base of every drake_quad controller (see the module docstring for the port layouts).

    .. pydrake_system::

        name: Controller
        input_ports:
        - state
        - desired
        output_ports:
        - rotor_thrusts
        - attitude_error

    Subclasses may add inputs (declared after `super().__init__`) and state; both outputs
    depend on every input port and on the controller's own state.
    """

    def __init__(self, *, vehicle: VehicleParams):
        super().__init__()
        vehicle.validate()
        # A private copy: later edits to the caller's object do not change this controller.
        self._vehicle = dataclasses.replace(vehicle, inertia_kg_m2=[float(v) for v in vehicle.inertia_kg_m2])
        self._state_port = self.DeclareVectorInputPort("state", STATE_SIZE)
        self._desired_port = self.DeclareVectorInputPort("desired", DESIRED_SIZE)
        # Subclasses declare their extra inputs after this constructor returns; the collective
        # tickets cover those too. Time is no prerequisite: no law reads the clock.
        depends_on = {self.all_input_ports_ticket(), self.all_state_ticket()}
        self._rotor_thrusts_port = self.DeclareVectorOutputPort(
            "rotor_thrusts", NUM_ROTORS, self.CalcRotorThrusts, prerequisites_of_calc=depends_on)
        self._attitude_error_port = self.DeclareVectorOutputPort(
            "attitude_error", 1, self.CalcAttitudeError, prerequisites_of_calc=depends_on)

    @property
    def vehicle(self) -> VehicleParams:
        """A copy of the vehicle model the law uses."""
        return dataclasses.replace(self._vehicle, inertia_kg_m2=list(self._vehicle.inertia_kg_m2))

    def get_state_input_port(self):
        return self._state_port

    def get_desired_input_port(self):
        return self._desired_port

    def get_rotor_thrusts_output_port(self):
        return self._rotor_thrusts_port

    def get_attitude_error_output_port(self):
        return self._attitude_error_port

    def CalcRotorThrusts(self, context, output: BasicVector):
        raise NotImplementedError(f"{type(self).__name__} must implement CalcRotorThrusts")

    def CalcAttitudeError(self, context, output: BasicVector):
        raise NotImplementedError(f"{type(self).__name__} must implement CalcAttitudeError")
