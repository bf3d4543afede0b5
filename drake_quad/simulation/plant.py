"""The quadrotor plant: the seed's 12-state rigid-body model as a Drake LeafSystem.

State (12), as in drake_quad.simulation.log:
    [x, y, z, xdot, ydot, zdot, phi, theta, psi, p, q, r]
    p_WB (m) and v_WB (m/s) of the centre of mass in world W (z up), Z-X-Y Euler angles (rad)
    with R_WB = Rz(psi) Rx(phi) Ry(theta) (drake_quad.rotations), and body rates
    w_WB_B = [p, q, r] (rad/s) expressed in the body frame B.

Equations of motion (Mellinger and Kumar 2011, eqs. 2-4; Lee, Leok, McClamroch 2010, eq. 2):
    m vdot_WB = -m g z_W + u1 z_B + f_ext_W
    I wdot_WB_B = -w_WB_B x (I w_WB_B) + M_B
    [phidot, thetadot, psidot] = W(phi, theta)^-1 [p, q, r],
    W = [[c(theta), 0, -c(phi) s(theta)], [0, 1, s(phi)], [s(theta), 0, c(phi) c(theta)]],
in closed form (det W = cos(phi)):
    phidot = c(theta) p + s(theta) r
    psidot = (c(theta) r - s(theta) p) / c(phi)
    thetadot = q - s(phi) psidot.
The map is singular at cos(phi) = 0; below |cos(phi)| < EULER_SINGULARITY_COS_PHI (1e-6, i.e.
|phi| within 1e-6 rad of pi/2) the plant raises EulerSingularityError instead of returning
inf or NaN. A flight that gets there has lost control anyway (90 degrees of roll).

Rotor layout and mixer (drake_quad.vehicle.mixer_matrix: "+" or "x"; shown here for the "+"
configuration of Mellinger and Kumar 2011, Fig. 1 and eq. 1):
    rotor 1 on +x_B, rotor 2 on +y_B, rotor 3 on -x_B, rotor 4 on -y_B, each at distance d
    (arm_length_m) from the centre of mass, all thrusting along +z_B. Rotors 1 and 3 spin about
    -z_B (clockwise seen from above), rotors 2 and 4 about +z_B (counter-clockwise); each
    rotor's drag torque on the body is c_tf f_i, opposite to its spin, so
        u1  = f1 + f2 + f3 + f4                  (N)
        M_x = d (f2 - f4)                        (N m)
        M_y = d (f3 - f1)                        (N m)
        M_z = c_tf (f1 - f2 + f3 - f4)           (N m)
This is the convention of pydrake.examples.QuadrotorPlant (drake/examples/quadrotor/
quadrotor_plant.cc: Mx = L (u1 - u3), My = L (u2 - u0), Mz = kM/kF (u0 - u1 + u2 - u3) with
0-based rotor indices and thrust kF u_i): with kF = 1 and kM = c_tf its inputs are our rotor
thrusts in the same order, which tests/test_plant.py checks derivative by derivative.
"""

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from drake_quad.errors import EulerSingularityError
from drake_quad.vehicle import STATE_SIZE, VehicleParams, mixer_matrix

# |cos(phi)| below which the Z-X-Y Euler-rate map counts as singular (see the module docstring).
EULER_SINGULARITY_COS_PHI = 1e-6


class QuadrotorPlant(LeafSystem):
    """The seed's 12-state quadrotor (see the module docstring for state, equations and layout).

    .. pydrake_system::

        name: QuadrotorPlant
        input_ports:
        - rotor_thrusts
        - external_force
        output_ports:
        - state

    rotor_thrusts: [f1, f2, f3, f4] (N), clipped to the VehicleParams limits when they are set.
    external_force: f_ext_W (N) applied at the centre of mass, world frame. Optional: when the
    port is neither connected nor fixed, the force is zero.
    state: the 12-vector continuous state (DeclareStateOutputPort: no direct feedthrough, so a
    feedthrough controller closes the loop without an algebraic loop).
    """

    def __init__(self, *, params: VehicleParams | None = None):
        super().__init__()
        params = VehicleParams() if params is None else params
        params.validate()
        # A private copy: later edits to the caller's object do not change this plant.
        self._params = dataclasses.replace(
            params, inertia_kg_m2=[float(v) for v in params.inertia_kg_m2]
        )
        p = self._params
        # Constants hoisted out of the calc method.
        self._m = float(p.mass_kg)
        self._inv_m = 1.0 / self._m
        self._g = float(p.gravity_m_s2)
        # Rows M_x, M_y of the mixer (drake_quad.vehicle: "+" or "x" layout) and c_tf.
        mixer = mixer_matrix(p).tolist()
        self._mx_row, self._my_row = tuple(mixer[1]), tuple(mixer[2])
        self._c = float(p.drag_torque_coefficient_m)
        self._Ix, self._Iy, self._Iz = p.inertia_kg_m2
        self._f_min = -math.inf if p.rotor_thrust_min_N is None else float(p.rotor_thrust_min_N)
        self._f_max = math.inf if p.rotor_thrust_max_N is None else float(p.rotor_thrust_max_N)
        self._saturate = p.has_thrust_limits

        self._rotor_thrusts_port = self.DeclareVectorInputPort("rotor_thrusts", 4)
        self._external_force_port = self.DeclareVectorInputPort("external_force", 3)
        state_index = self.DeclareContinuousState(STATE_SIZE)
        self._state_port = self.DeclareStateOutputPort("state", state_index)

    @property
    def params(self) -> VehicleParams:
        """A copy of the vehicle parameters this plant was built with."""
        return dataclasses.replace(self._params, inertia_kg_m2=list(self._params.inertia_kg_m2))

    def get_rotor_thrusts_input_port(self):
        return self._rotor_thrusts_port

    def get_external_force_input_port(self):
        return self._external_force_port

    def get_state_output_port(self):
        return self._state_port

    @staticmethod
    def AddToBuilder(*, builder: DiagramBuilder, params: VehicleParams | None = None,
                     name: str = "quadrotor") -> "QuadrotorPlant":
        """Adds a named QuadrotorPlant to builder and returns it (ports left to connect)."""
        plant = builder.AddSystem(QuadrotorPlant(params=params))
        plant.set_name(name)
        return plant

    def DoCalcTimeDerivatives(self, context, derivatives):
        (x, y, z, vx, vy, vz, phi, theta, psi, wx, wy, wz) = (
            context.get_continuous_state_vector().CopyToVector().tolist()
        )
        f1, f2, f3, f4 = self._rotor_thrusts_port.Eval(context).tolist()
        if self._saturate:
            lo, hi = self._f_min, self._f_max
            f1 = min(max(f1, lo), hi)
            f2 = min(max(f2, lo), hi)
            f3 = min(max(f3, lo), hi)
            f4 = min(max(f4, lo), hi)
        force_port = self._external_force_port
        if force_port.HasValue(context):
            fx, fy, fz = force_port.Eval(context).tolist()
        else:
            fx = fy = fz = 0.0

        cphi, sphi = math.cos(phi), math.sin(phi)
        if abs(cphi) < EULER_SINGULARITY_COS_PHI:
            raise EulerSingularityError(
                f"QuadrotorPlant: Z-X-Y Euler singularity at t = {context.get_time():.9g} s, "
                f"|cos(phi)| = {abs(cphi):.3g} < {EULER_SINGULARITY_COS_PHI:g} (phi = {phi!r} rad); "
                f"state [x,y,z, xdot,ydot,zdot, phi,theta,psi, p,q,r] = "
                f"{[x, y, z, vx, vy, vz, phi, theta, psi, wx, wy, wz]!r}"
            )
        cth, sth = math.cos(theta), math.sin(theta)
        cpsi, spsi = math.cos(psi), math.sin(psi)

        # Mixer (module docstring): collective thrust and body moments.
        a, b = self._mx_row, self._my_row
        u1 = f1 + f2 + f3 + f4
        Mx = a[0] * f1 + a[1] * f2 + a[2] * f3 + a[3] * f4
        My = b[0] * f1 + b[1] * f2 + b[2] * f3 + b[3] * f4
        Mz = self._c * (f1 - f2 + f3 - f4)

        # Newton: vdot = (u1 z_B + f_ext_W) / m - g z_W, z_B the third column of R_WB.
        inv_m = self._inv_m
        ax = (u1 * (cpsi * sth + spsi * sphi * cth) + fx) * inv_m
        ay = (u1 * (spsi * sth - cpsi * sphi * cth) + fy) * inv_m
        az = (u1 * (cphi * cth) + fz) * inv_m - self._g

        # Z-X-Y Euler rates from body rates, closed-form inverse of the seed's W matrix.
        phidot = cth * wx + sth * wz
        psidot = (cth * wz - sth * wx) / cphi
        thetadot = wy - sphi * psidot

        # Euler: I wdot = M - w x (I w), I diagonal.
        Ix, Iy, Iz = self._Ix, self._Iy, self._Iz
        wxdot = (Mx - (Iz - Iy) * wy * wz) / Ix
        wydot = (My - (Ix - Iz) * wz * wx) / Iy
        wzdot = (Mz - (Iy - Ix) * wx * wy) / Iz

        derivatives.SetFromVector(
            np.array([vx, vy, vz, ax, ay, az, phidot, thetadot, psidot, wxdot, wydot, wzdot])
        )
