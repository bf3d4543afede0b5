# The study's force pulses on the c_tau = 50 optimum of the seed scene, with no fixed total
# duration: the vehicle reaches the goal well before 17.7 s, so the pulses hit while it hovers
# 0.5 m above the floor. The first pulse (6 N down for 2.3 s) pushes the SE(3) controller with
# the study's gains (k_p = 11.9) into the floor; the collision monitor ends the run and the
# report says when and where.
name: seed_case2_fast
world: seed_scene.yaml
planner:
  resolution: 0.1
  margin_xy: 0.25
  margin_z: 0.15
  planner: astar
  c_tau: 50.0
controller: se3
gains: {k_p: 11.9, k_v: 4.443, k_R: 10.0, k_w: 6.0}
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
