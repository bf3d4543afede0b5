# The study's case 1: the seed scene flown with no external force.
#
# The study's force pulses (case 2) act between 17.7 s and 34 s while its vehicle is still
# flying. With c_tau = 50 our reconstruction of the scene is flown much faster, so both seed
# cases fix the total trajectory duration at 36 s: the time allocation optimizes the ratios
# of the segment times (they do not depend on c_tau, since the snap cost scales as T^-7) and
# scales them to that total. seed_case2_fast keeps the c_tau = 50 optimum instead.
name: seed_case1
world: seed_scene.yaml
planner:
  resolution: 0.1
  margin_xy: 0.25
  margin_z: 0.15
  planner: astar
  c_tau: 50.0
  total_duration_s: 36.0
controller: se3
gains: {k_p: 11.9, k_v: 4.443, k_R: 10.0, k_w: 6.0}
initial_perturbation:
  position_m: [0.1, 0.05, 0.15]
  velocity_m_s: [0.01, 0.01, 0.02]
  euler_zxy_rad: [0.17453292519943295, 0.17453292519943295, 0.17453292519943295]  # pi/18
  body_rates_rad_s: [0.0, 0.0, 0.0]
forces: []
simulation:
  hover_s: 5.0
# Drake's SimulatorConfig: error-controlled RK3, relative accuracy 1e-4, steps <= 0.05 s.
simulator_config:
  integration_scheme: runge_kutta3
  accuracy: 1.0e-4
  max_step_size: 0.05
