"""The record of one simulated flight, sampled at a fixed rate."""

from dataclasses import dataclass

import numpy as np

from drake_quad.control.base import DESIRED_SIZE  # noqa: F401  (layouts: control.base, vehicle)
from drake_quad.vehicle import STATE_SIZE  # noqa: F401


@dataclass
class FlightLog:
    """Signals of one flight, one row per sample time."""

    # Sample times (s), increasing.
    t_s: np.ndarray
    # Plant state (N x 12), layout as STATE_SIZE above.
    state: np.ndarray
    # Controller reference (N x 18), layout as DESIRED_SIZE above.
    desired: np.ndarray
    # Attitude error Psi = 1/2 tr(I - R_des^T R) (N,), dimensionless, in [0, 2].
    attitude_error: np.ndarray
    # Rotor thrusts acting on the vehicle (N x 4), newtons: after allocation, saturation and lag.
    rotor_thrusts_N: np.ndarray
    # External force acting on the vehicle (N x 3), newtons, world frame.
    external_force_W_N: np.ndarray
    # The controller's external-force estimate f_ext_hat_W (N x 3), newtons, world frame; None
    # when the flight ran without a force estimator.
    external_force_estimate_W_N: np.ndarray | None = None
    # The controller's rotor thrust commands before allocation and saturation (N x 4), newtons.
    rotor_thrust_commands_N: np.ndarray | None = None
    # Prioritized allocation status (N x 3): [roll/pitch scale, yaw scale, thrust clipped]
    # (drake_quad.control.allocation); None for a vehicle without rotor limits.
    allocation_status: np.ndarray | None = None

    @property
    def position_W_m(self) -> np.ndarray:
        return self.state[:, 0:3]

    @property
    def desired_position_W_m(self) -> np.ndarray:
        return self.desired[:, 0:3]

    @property
    def position_error_m(self) -> np.ndarray:
        """|e_p| = |p - p_des| (N,), metres."""
        return np.linalg.norm(self.state[:, 0:3] - self.desired[:, 0:3], axis=1)
