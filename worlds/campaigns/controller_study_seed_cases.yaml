# The controller study's seed cases: every configuration on seed cases 1 and 2 as written.
# diagrams/controller_study.py flies this and controller_study_sweep.yaml.
name: controller_study_seed_cases
scenario: [seed_case1, seed_case2]
controllers:
  - se3
  - feedback_linearization
  # The same law with its optional fifth pole on the position error's integral, at the value
  # drake_quad.control.feedback_linearization recommends (its eq. 5').
  - name: feedback_linearization
    label: feedback_linearization_integral
    set: {feedback_linearization_gains.position_integral_pole_per_s: -1.5}
  - backstepping
  - {name: se3, estimate_forces: true}
flights: 1
seed: 0
