"""Scenario files: the seed cases load with the study's numbers; bad files give clear errors."""

import math
import pathlib

import pytest

from drake_quad.errors import ScenarioError
from drake_quad.simulation.scenario import SEED_FORCE_PULSES, load_scenario

WORLDS = pathlib.Path(__file__).resolve().parent.parent / "worlds"


def test_seed_cases_carry_the_study_numbers():
    case1 = load_scenario(WORLDS / "seed_case1.yaml")
    case2 = load_scenario(WORLDS / "seed_case2.yaml")
    fast = load_scenario(WORLDS / "seed_case2_fast.yaml")
    for scenario in (case1, case2, fast):
        assert pathlib.Path(scenario.world) == (WORLDS / "seed_scene.yaml").resolve()
        assert (scenario.gains.k_p, scenario.gains.k_v, scenario.gains.k_R,
                scenario.gains.k_w) == (11.9, 4.443, 10.0, 6.0)
        assert scenario.vehicle.mass_kg == 1.477
        assert scenario.initial_perturbation.position_m == [0.1, 0.05, 0.15]
        assert scenario.initial_perturbation.euler_zxy_rad == pytest.approx([math.pi / 18] * 3)
        assert scenario.planner.c_tau == 50.0
    assert case1.forces == []
    assert case1.planner.total_duration_s == case2.planner.total_duration_s == 36.0
    assert fast.planner.total_duration_s is None
    for scenario in (case2, fast):
        assert [(p.t_start_s, p.t_end_s, p.force_W_N) for p in scenario.forces] == \
            [(p.t_start_s, p.t_end_s, p.force_W_N) for p in SEED_FORCE_PULSES]


def _write(tmp_path, text, name="bad.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, expected", [
    ("world: {seed}\nsimulation: {{integratr: runge_kutta3}}\n", "simulation.integratr"),
    ("world: {seed}\ngains: {{k_p: fast}}\n", "gains.k_p"),
    ("world: {seed}\ngains: {{k_p: -1.0}}\n", "'gains': Se3Gains.k_p"),
    ("world: {seed}\nfeedback_linearization_gains: {{yaw_poles_per_s: [-1.0, 0.5]}}\n",
     "'feedback_linearization_gains': FeedbackLinearizationGains.yaw_poles_per_s[1]"),
    ("world: {seed}\nbackstepping_gains: {{attitude_c1_per_s: 0.0}}\n",
     "'backstepping_gains': BacksteppingGains.attitude_c1_per_s"),
    ("world: {seed}\nforces:\n  - {{t_start_s: 3, t_end_s: 1, force_W_N: [0, 0, 1]}}\n",
     "forces[0]"),
    ("world: {seed}\ncontroller: pid\n", "controller"),
    ("world: {seed}\nsimulation: {{integrator: euler_forward}}\n", "simulation.integrator"),
    ("world: {seed}\nstart: [1, 2]\n", "start"),
    ("world: no_such_world.yaml\n", "no_such_world.yaml"),
    ("gains: {{k_p: 1.0}}\n", "'world'"),
    ("world: [unclosed\n", "line"),
    ("", "empty"),
])
def test_bad_scenarios_name_the_problem(tmp_path, text, expected):
    path = _write(tmp_path, text.format(seed=WORLDS / "seed_scene.yaml"))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(path) in str(info.value)
    assert expected in str(info.value)


@pytest.mark.parametrize("content, expected", [
    (b"world: seed_scene.yaml\nname: caf\xe9\n", ["not UTF-8", "line 2"]),
    (b"world: seed_scene.yaml\nsimulation: " + b"[" * 5000 + b"]" * 5000 + b"\n", ["nested too deeply"]),
    (b"world: seed_scene.yaml\ngains:\n  k_p: 1.0\n  k_p: 2.0\n", ["line 4", "duplicate key 'k_p'",
                                                                  "first at line 3"]),
])
def test_hostile_scenario_bytes_name_the_file(tmp_path, content, expected):
    (tmp_path / "seed_scene.yaml").write_bytes((WORLDS / "seed_scene.yaml").read_bytes())
    path = tmp_path / "hostile.yaml"
    path.write_bytes(content)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    for part in [str(path), *expected]:
        assert part in str(info.value)
