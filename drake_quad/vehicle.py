"""The vehicle: its physical parameters, its 12-state layout, its rotor map and its presets.

Shared by the controllers (their model of the vehicle), the plant (the vehicle itself), the
planner's feasibility check and the outputs, so it depends on nothing else in drake_quad but its
errors, YAML loader and bundled data.

State (12): [x, y, z (m), xdot, ydot, zdot (m/s), phi, theta, psi (rad, Z-X-Y Euler angles,
R_WB = Rz(psi) Rx(phi) Ry(theta), drake_quad.rotations), p, q, r (rad/s, w_WB expressed in B)].

Rotor layouts and mixer. Rotor i (1..4) sits at distance d from the centre of mass at the angle
alpha_i = alpha_0 + (i - 1) 90 degrees from +x_B towards +y_B, p_i = d [cos alpha_i, sin alpha_i, 0],
all thrusting along +z_B:
  "+" (Mellinger and Kumar 2011, Fig. 1 and eq. 1): alpha_0 = 0, rotor 1 on +x_B, 2 on +y_B,
      3 on -x_B, 4 on -y_B;
  "x": alpha_0 = 45 degrees, rotor 1 front-left (+x_B, +y_B), then counter-clockwise seen from
      above (rotor 2 rear-left, 3 rear-right, 4 front-right).
Rotors 1 and 3 spin about -z_B, 2 and 4 about +z_B, and each rotor's drag torque on the body is
c_tf f_i, opposite to its spin. The moment of thrust f_i z_B at p_i is p_i x f_i z_B =
f_i [p_i,y, -p_i,x, 0], so
    u1 = f1 + f2 + f3 + f4,  M_x = sum p_i,y f_i,  M_y = -sum p_i,x f_i,  M_z = c_tf (f1 - f2 + f3 - f4),
which for "+" is M_x = d (f2 - f4), M_y = d (f3 - f1).

Presets: YAML files of VehicleParams in the bundled data folder `worlds/vehicles/`
(`study`, `study_limited`, `hummingbird`, `crazyflie`), each value commented with its source;
`load_vehicle(name_or_path)` reads one, `vehicle_from_spec` takes a name, a file or a mapping
with `preset:` plus overrides.
"""

import dataclasses
import math
import pathlib

import numpy as np

from drake_quad.errors import InputError

# Length of the plant state vector (layout in the module docstring).
STATE_SIZE = 12
# Rotor layouts: name -> angle alpha_0 of rotor 1 from +x_B (rad), see the module docstring.
LAYOUTS = {"+": 0.0, "x": math.pi / 4.0}
# Spin sign of each rotor's drag torque on the body (module docstring): M_z = c_tf sum s_i f_i.
ROTOR_TORQUE_SIGNS = (1.0, -1.0, 1.0, -1.0)
# Bundled presets: the subfolder of the data package that holds them.
PRESET_FOLDER = "vehicles"


@dataclasses.dataclass
class LoopTuning:
    """Closed-loop natural frequency and damping of the position and attitude loops.

    A controller whose gains are forces and moments (the SE(3) law's k_p, k_v, k_R, k_w) scales
    them by the vehicle's mass and inertia (drake_quad.control.tuning), so one tuning fits
    vehicles of any size.
    """

    # Natural frequency omega_p of the position error dynamics m e'' + k_v e' + k_p e = 0 (rad/s).
    position_natural_frequency_rad_s: float = 2.0
    # Damping ratio zeta_p of that loop (dimensionless).
    position_damping: float = 0.8
    # Natural frequency omega_R of the attitude error dynamics J e_R'' + k_w e_R' + k_R e_R = 0
    # (rad/s), J the mean roll/pitch inertia.
    attitude_natural_frequency_rad_s: float = 20.0
    # Damping ratio zeta_R of that loop (dimensionless).
    attitude_damping: float = 1.0

    def validate(self) -> "LoopTuning":
        for name in ("position_natural_frequency_rad_s", "position_damping",
                     "attitude_natural_frequency_rad_s", "attitude_damping"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and value > 0.0):
                raise ValueError(f"tuning.{name} must be finite and > 0, got {value!r}")
        return self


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
    # Rotor layout: "+" or "x" (module docstring).
    layout: str = "+"
    # Time constant of each rotor's first-order thrust response to its command (s); 0 means the
    # thrust follows the command instantly (drake_quad.simulation.rotors).
    motor_time_constant_s: float = 0.0
    # Loop tuning the controller gains follow when the scenario gives none; None: the default
    # rule of drake_quad.control.tuning (the study's loops, scaled by mass and inertia).
    tuning: LoopTuning | None = None
    # The preset this vehicle started from ("" for none). In a scenario's `vehicle` mapping it
    # names the preset the other keys override.
    preset: str = ""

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
        weight = self.mass_kg * self.gravity_m_s2
        if high is not None and not 4.0 * high > weight:
            raise ValueError(
                f"VehicleParams.rotor_thrust_max_N = {high!r} N: the vehicle cannot hover, "
                f"4 x max thrust = {4.0 * high:.6g} N <= m g = {weight:.6g} N")
        if low is not None and not 4.0 * low < weight:
            raise ValueError(
                f"VehicleParams.rotor_thrust_min_N = {low!r} N: the vehicle cannot hover, "
                f"4 x min thrust = {4.0 * low:.6g} N >= m g = {weight:.6g} N")
        if self.layout not in LAYOUTS:
            raise ValueError(f"VehicleParams.layout is {self.layout!r}; choose one of "
                             f"{', '.join(repr(name) for name in LAYOUTS)}")
        tau = self.motor_time_constant_s
        if isinstance(tau, bool) or not isinstance(tau, (int, float)) or not (
                math.isfinite(tau) and tau >= 0.0):
            raise ValueError(f"VehicleParams.motor_time_constant_s must be finite and >= 0 (s), "
                             f"got {tau!r}")
        if self.tuning is not None:
            try:
                self.tuning.validate()
            except ValueError as e:
                raise ValueError(f"VehicleParams.{e}") from None
        return self

    @property
    def has_thrust_limits(self) -> bool:
        return self.rotor_thrust_min_N is not None or self.rotor_thrust_max_N is not None

    @property
    def hover_thrust_per_rotor_N(self) -> float:
        """m g / 4 (N)."""
        return self.mass_kg * self.gravity_m_s2 / 4.0

    def clip_rotor_thrusts(self, rotor_thrusts_N) -> np.ndarray:
        """Returns the rotor thrusts (N, 4) clipped to the limits, as the plant applies them."""
        low = -np.inf if self.rotor_thrust_min_N is None else self.rotor_thrust_min_N
        high = np.inf if self.rotor_thrust_max_N is None else self.rotor_thrust_max_N
        return np.clip(np.asarray(rotor_thrusts_N, dtype=float), low, high)

    def copy(self) -> "VehicleParams":
        """A deep copy (the inertia list and the tuning are not shared)."""
        return dataclasses.replace(
            self, inertia_kg_m2=[float(v) for v in self.inertia_kg_m2],
            tuning=None if self.tuning is None else dataclasses.replace(self.tuning))


def rotor_positions_B_m(params: VehicleParams) -> np.ndarray:
    """Returns p_i (4, 3): each rotor's position in the body frame B (m), module docstring."""
    alpha = LAYOUTS[params.layout] + np.arange(4) * (math.pi / 2.0)
    d = params.arm_length_m
    positions = np.zeros((4, 3))
    positions[:, 0] = d * np.cos(alpha)
    positions[:, 1] = d * np.sin(alpha)
    # cos(pi/2) is 6e-17, not 0: round so that the "+" rows are exactly those of eq. 1.
    positions[np.abs(positions) < 1e-12 * d] = 0.0
    return positions


def mixer_matrix(params: VehicleParams) -> np.ndarray:
    """Returns the 4x4 map from rotor thrusts [f1..f4] (N) to [u1 (N), M_x, M_y, M_z (N m)].

    Rows u1 = sum f_i, M_x = sum p_i,y f_i, M_y = -sum p_i,x f_i, M_z = c_tf sum s_i f_i (module
    docstring); for "+" this is Mellinger and Kumar 2011, eq. 1.
    """
    positions = rotor_positions_B_m(params)
    return np.array([
        [1.0, 1.0, 1.0, 1.0],
        positions[:, 1],
        -positions[:, 0],
        params.drag_torque_coefficient_m * np.array(ROTOR_TORQUE_SIGNS),
    ])


def inverse_mixer_matrix(params: VehicleParams) -> np.ndarray:
    """Returns the 4x4 map from [u1 (N), M_x, M_y, M_z (N m)] to rotor thrusts [f1..f4] (N).

    The mixer's rows are orthogonal for both layouts (sum p_i,x p_i,y = 0, sum p_i,x^2 =
    sum p_i,y^2 = 2 d^2, sum s_i = 0), so column i of the inverse is row i scaled:
    f_i = u1/4 + p_i,y M_x / (2 d^2) - p_i,x M_y / (2 d^2) + s_i M_z / (4 c_tf);
    for "+": f1 = u1/4 - M_y/(2d) + M_z/(4 c_tf), and so on.
    """
    positions = rotor_positions_B_m(params)
    two_d2 = 2.0 * params.arm_length_m ** 2
    return np.column_stack([
        np.full(4, 0.25),
        positions[:, 1] / two_d2,
        -positions[:, 0] / two_d2,
        np.array(ROTOR_TORQUE_SIGNS) / (4.0 * params.drag_torque_coefficient_m),
    ])


# ---- presets ----------------------------------------------------------------------------


def preset_files() -> dict[str, pathlib.Path]:
    """Returns {preset name: YAML file} of the bundled vehicle presets, sorted by name."""
    from drake_quad.resources import bundled_folder
    folder = bundled_folder(PRESET_FOLDER)
    return {p.stem: p for p in sorted(folder.glob("*.yaml"))}


def _load_vehicle_file(path: pathlib.Path) -> VehicleParams:
    from drake_quad.yaml_io import load_typed_yaml
    vehicle = load_typed_yaml(path, VehicleParams, InputError)
    try:
        vehicle.validate()
    except ValueError as e:
        raise InputError(f"{path}: {e}") from None
    return vehicle


def load_vehicle(name_or_path) -> VehicleParams:
    """A vehicle from a bundled preset name (`crazyflie`) or a YAML file of VehicleParams.

    Raises:
        InputError: unknown preset (the known ones are listed), unreadable file, unknown key or
            bad value (the file and key are named).
    """
    text = str(name_or_path)
    presets = preset_files()
    path = pathlib.Path(text)
    if text in presets and not path.is_file():
        vehicle = _load_vehicle_file(presets[text])
        vehicle.preset = text
        return vehicle
    if path.suffix in (".yaml", ".yml") or path.is_file():
        return _load_vehicle_file(path)
    raise InputError(f"unknown vehicle preset {text!r}; choose one of {', '.join(presets)}, "
                     f"or give a YAML file of vehicle parameters")


def vehicle_from_spec(spec, *, where: str = "vehicle", relative_to=None) -> VehicleParams:
    """A vehicle from a scenario's `vehicle` value: a preset name or file, a mapping of
    VehicleParams keys, or a mapping with `preset:` plus keys that override the preset's values.

    Args:
        spec: str, dict (raw YAML) or VehicleParams.
        where: the key path named in errors.
        relative_to: folder against which a relative vehicle file is resolved.

    Raises:
        InputError: naming `where` and the key that is wrong.
    """
    if isinstance(spec, VehicleParams):
        return spec.copy().validate()
    if isinstance(spec, str):
        path = pathlib.Path(spec)
        if relative_to is not None and not path.is_absolute() and (pathlib.Path(relative_to) / path).is_file():
            spec = str(pathlib.Path(relative_to) / path)
        try:
            return load_vehicle(spec)
        except InputError as e:
            raise InputError(f"'{where}': {e}") from None
    if not isinstance(spec, dict):
        raise InputError(f"'{where}' must be a preset name, a file or a mapping of vehicle "
                         f"parameters, got {spec!r}")
    overrides = dict(spec)
    preset = overrides.pop("preset", "") or ""
    base = vehicle_from_spec(preset, where=f"{where}.preset", relative_to=relative_to) if preset \
        else VehicleParams()
    known = {f.name for f in dataclasses.fields(VehicleParams)} - {"preset"}
    for key, value in overrides.items():
        if key not in known:
            raise InputError(f"unknown key '{where}.{key}' (known keys here: "
                             f"{', '.join(sorted(known | {'preset'}))})")
        if key == "tuning" and isinstance(value, dict):
            tuning_keys = {f.name for f in dataclasses.fields(LoopTuning)}
            unknown = sorted(set(value) - tuning_keys)
            if unknown:
                raise InputError(f"unknown key '{where}.tuning.{unknown[0]}' (known keys here: "
                                 f"{', '.join(sorted(tuning_keys))})")
            value = dataclasses.replace(base.tuning or LoopTuning(), **value)
        elif key == "inertia_kg_m2" and isinstance(value, list):
            value = [float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v
                     for v in value]
        setattr(base, key, value)
    try:
        return base.validate()
    except (ValueError, TypeError) as e:
        raise InputError(f"'{where}': {e}") from None


def vehicle_to_dict(params: VehicleParams) -> dict:
    """Every parameter of the vehicle as plain JSON types (plan.json `vehicle`)."""
    data = dataclasses.asdict(params)
    data["inertia_kg_m2"] = [float(v) for v in params.inertia_kg_m2]
    data["hover_thrust_per_rotor_N"] = params.hover_thrust_per_rotor_N
    return data
