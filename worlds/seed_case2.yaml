# The study's case 2: the seed scene flown through three timed force pulses (world frame).
# Same plan as seed_case1 (total duration 36 s, so every pulse hits during the flight as in
# the study); see seed_case1.yaml for why.
name: seed_case2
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
forces:
  - {t_start_s: 17.7, t_end_s: 20.0, force_W_N: [0.0, 0.0, -6.0]}
  - {t_start_s: 24.8, t_end_s: 26.5, force_W_N: [3.0, 0.0, 3.0]}
  - {t_start_s: 32.0, t_end_s: 34.0, force_W_N: [-3.0, -1.5, 0.0]}
simulation:
  hover_s: 5.0
# Drake's SimulatorConfig: error-controlled RK3, relative accuracy 1e-4, steps <= 0.05 s.
simulator_config:
  integration_scheme: runge_kutta3
  accuracy: 1.0e-4
  max_step_size: 0.05
