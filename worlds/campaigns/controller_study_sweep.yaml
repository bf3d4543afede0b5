# The controller study's robustness sweep: every configuration on 50 random variations of seed
# case 1 (the draws of drake_quad_tools.study.random_case: flight i draws from
# numpy.random.default_rng([seed, i]) in the order of the keys below).
name: controller_study_sweep
scenario: seed_case1
controllers:
  - se3
  - feedback_linearization
  - name: feedback_linearization
    label: feedback_linearization_integral
    set: {feedback_linearization_gains.position_integral_pole_per_s: -1.5}
  - backstepping
  - {name: se3, estimate_forces: true}
flights: 50
seed: 0
vary:
  initial_perturbation.position_m: {uniform_ball: 0.5}
  initial_perturbation.euler_zxy_rad: {uniform: [-0.5235987755982988, 0.5235987755982988]}
  initial_perturbation.body_rates_rad_s: {uniform: [-1.0, 1.0]}
  plant.mass_kg: {scale_uniform: [0.8, 1.2]}
  plant.inertia_kg_m2: {scale_uniform: [0.8, 1.2]}
success:
  no_collision: true
  max_final_position_error_m: 0.1
