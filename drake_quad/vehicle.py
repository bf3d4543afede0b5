"""The vehicle: its physical parameters, its 12-state layout and its rotor map.

Shared by the controllers (their model of the vehicle), the plant (the vehicle itself) and the
outputs, so it depends on nothing else in drake_quad.

State (12): [x, y, z (m), xdot, ydot, zdot (m/s), phi, theta, psi (rad, Z-X-Y Euler angles,
R_WB = Rz(psi) Rx(phi) Ry(theta), drake_quad.rotations), p, q, r (rad/s, w_WB expressed in B)].

Rotor layout and mixer ("+" configuration of Mellinger and Kumar 2011, Fig. 1 and eq. 1): rotor
1 on +x_B, rotor 2 on +y_B, rotor 3 on -x_B, rotor 4 on -y_B, each at distance d from the centre
of mass, all thrusting along +z_B; rotors 1 and 3 spin about -z_B, 2 and 4 about +z_B, and each
rotor's drag torque on the body is c_tf f_i, opposite to its spin:
    u1 = f1 + f2 + f3 + f4,  M_x = d (f2 - f4),  M_y = d (f3 - f1),  M_z = c_tf (f1 - f2 + f3 - f4).
"""

import dataclasses
import math

import numpy as np

# Length of the plant state vector (layout in the module docstring).
STATE_SIZE = 12


@dataclasses.dataclass
class VehicleParams:
    """Physical parameters of the quadrotor; defaults are the seed's vehicle (Result section)."""

    # Total mass m (kg).
    mass_kg: float = 1.477
    # Distance d from the centre of mass to each rotor axis (m).
    arm_length_m: float = 0.263
    # Drag-torque coefficient c_tf: rotor reaction torque per newton of its thrust (m, i.e. N m / N).
    drag_torque_coefficient_m: float = 8.004e-4
    # Principal moments of inertia [I_xx, I_yy, I_zz] about the body axes (kg m^2); I is diagonal.
    inertia_kg_m2: list[float] = dataclasses.field(default_factory=lambda: [0.01152, 0.01152, 0.0218])
    # Gravitational acceleration g, along -z_W (m/s^2).
    gravity_m_s2: float = 9.81
    # Lower limit on each rotor's thrust (N); None means unlimited.
    rotor_thrust_min_N: float | None = None
    # Upper limit on each rotor's thrust (N); None means unlimited.
    rotor_thrust_max_N: float | None = None

    def validate(self) -> "VehicleParams":
        """Raises ValueError naming the offending field and value; returns self when valid."""

        def positive(name):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ValueError(f"VehicleParams.{name} must be a number, got {value!r}")
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"VehicleParams.{name} must be finite and > 0, got {value!r}")

        positive("mass_kg")
        positive("arm_length_m")
        positive("drag_torque_coefficient_m")
        g = self.gravity_m_s2
        if not isinstance(g, (int, float)) or not (math.isfinite(g) and g >= 0.0):
            raise ValueError(f"VehicleParams.gravity_m_s2 must be finite and >= 0, got {g!r}")
        inertia = self.inertia_kg_m2
        if len(inertia) != 3:
            raise ValueError(
                f"VehicleParams.inertia_kg_m2 must hold 3 principal moments [I_xx, I_yy, I_zz], "
                f"got {len(inertia)} values: {inertia!r}"
            )
        for index, value in enumerate(inertia):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(
                    f"VehicleParams.inertia_kg_m2[{index}] must be finite and > 0, got {value!r}"
                )
        for index in range(3):
            others = inertia[(index + 1) % 3] + inertia[(index + 2) % 3]
            if inertia[index] > others * (1.0 + 1e-12):
                raise ValueError(
                    f"VehicleParams.inertia_kg_m2[{index}] = {inertia[index]!r} exceeds the sum of "
                    f"the other two ({others!r}): not the inertia of a physical body"
                )
        for name in ("rotor_thrust_min_N", "rotor_thrust_max_N"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise ValueError(f"VehicleParams.{name} must be finite or None, got {value!r}")
        low, high = self.rotor_thrust_min_N, self.rotor_thrust_max_N
        if low is not None and high is not None and not low < high:
            raise ValueError(
                f"VehicleParams.rotor_thrust_min_N ({low!r}) must be < rotor_thrust_max_N ({high!r})"
            )
        return self

    @property
    def has_thrust_limits(self) -> bool:
        return self.rotor_thrust_min_N is not None or self.rotor_thrust_max_N is not None

    def clip_rotor_thrusts(self, rotor_thrusts_N) -> np.ndarray:
        """Returns the rotor thrusts (N, 4) clipped to the limits, as the plant applies them."""
        low = -np.inf if self.rotor_thrust_min_N is None else self.rotor_thrust_min_N
        high = np.inf if self.rotor_thrust_max_N is None else self.rotor_thrust_max_N
        return np.clip(np.asarray(rotor_thrusts_N, dtype=float), low, high)


def mixer_matrix(params: VehicleParams) -> np.ndarray:
    """Returns the 4x4 map from rotor thrusts [f1..f4] (N) to [u1 (N), M_x, M_y, M_z (N m)].

    Mellinger and Kumar 2011, eq. 1, "+" layout (see the module docstring).
    """
    d = params.arm_length_m
    c = params.drag_torque_coefficient_m
    return np.array(
        [
            [1.0, 1.0, 1.0, 1.0],
            [0.0, d, 0.0, -d],
            [-d, 0.0, d, 0.0],
            [c, -c, c, -c],
        ]
    )


def inverse_mixer_matrix(params: VehicleParams) -> np.ndarray:
    """Returns the 4x4 map from [u1 (N), M_x, M_y, M_z (N m)] to rotor thrusts [f1..f4] (N).

    Closed-form inverse of mixer_matrix: f1 = u1/4 - M_y/(2d) + M_z/(4 c_tf), and so on.
    """
    a = 1.0 / (2.0 * params.arm_length_m)
    b = 1.0 / (4.0 * params.drag_torque_coefficient_m)
    return np.array(
        [
            [0.25, 0.0, -a, b],
            [0.25, a, 0.0, -b],
            [0.25, 0.0, a, b],
            [0.25, -a, 0.0, -b],
        ]
    )
