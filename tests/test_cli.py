"""The command line: exit codes, the keys of plan.json and report.json."""

import json
import pathlib
import subprocess
import sys

import pytest

from drake_quad_tools.cli import main

WORLDS = pathlib.Path(__file__).resolve().parent.parent / "worlds"

PLAN_KEYS = {"world", "start", "goal", "planner", "grid", "search", "pruned_path", "timings_s",
             "trajectory"}
TRAJECTORY_KEYS = {"waypoints", "segment_durations", "duration_s", "snap_cost", "total_cost",
                   "polynomial_order", "coefficients", "collision_free", "inserted_waypoints"}
# report.json's keys as of schema version 1 (before FlightMetrics); version 2 adds only
# schema_version.
REPORT_KEYS_V1 = {"scenario", "controller", "plan", "flight", "samples", "artifacts"}
FLIGHT_KEYS_V1 = {"sim_duration_s", "planned_duration_s", "wall_time_s", "realtime_factor",
                  "integrator", "max_position_error_m", "transient_s",
                  "max_position_error_after_transient_m", "max_attitude_error",
                  "max_attitude_error_after_transient", "final_position_error_m", "reached_goal",
                  "collided", "collision", "min_clearance_m", "rotor_thrust_min_N",
                  "rotor_thrust_max_N", "saturated_samples", "saturated_samples_after_transient",
                  "allocation_yaw_reduced_samples", "allocation_roll_pitch_scaled_samples",
                  "allocation_thrust_clipped_samples", "estimate_forces",
                  "force_estimate_settling_s", "force_estimate_error_N", "pulses"}
INTEGRATOR_KEYS_V1 = {"name", "target_accuracy", "max_step_s", "steps", "derivative_evaluations"}
PULSE_KEYS_V1 = {"t_start_s", "t_end_s", "force_W_N", "peak_position_error_m", "recovery_s",
                 "force_estimate_error_N"}
SAMPLE_KEYS_V1 = {"t", "position", "desired_position", "attitude_error", "rotor_thrusts"}


def test_plan_writes_plan_json(tmp_path, capsys):
    assert main(["plan", str(WORLDS / "seed_scene.yaml"), "--out", str(tmp_path)]) == 0
    plan = json.loads((tmp_path / "plan.json").read_text())
    assert PLAN_KEYS <= set(plan)
    assert set(plan["grid"]) >= {"resolution", "shape", "margin_xy", "margin_z"}
    assert plan["grid"]["shape"] == [100, 250, 60]
    assert set(plan["search"]) >= {"nodes_expanded", "path_length_m", "path"}
    assert set(plan["timings_s"]) >= {"grid", "search", "prune", "total", "min_snap",
                                      "time_allocation", "collision"}
    assert TRAJECTORY_KEYS <= set(plan["trajectory"])
    assert plan["trajectory"]["polynomial_order"] == 9
    k = len(plan["trajectory"]["segment_durations"])
    assert len(plan["trajectory"]["coefficients"]) == k
    assert plan["start"] == [5.0, -1.0, 3.5] and plan["goal"] == [5.0, 19.0, 0.5]
    assert "wrote" in capsys.readouterr().out


@pytest.mark.parametrize("args, code, message", [
    (["plan", "no/such/world.yaml"], 2, "no such file"),
    (["plan", str(WORLDS / "seed_scene.yaml"), "--start", "5", "6.5", "3"], 2, "zigzag_1"),
    (["plan", str(WORLDS / "seed_scene.yaml"), "--goal", "50", "0", "1"], 2, "outside"),
    (["fly", str(WORLDS / "seed_case1.yaml"), "--start", "5", "2.2", "1"], 2, "start"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, args, code, message):
    assert main(args + ["--out", str(tmp_path)]) == code
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err
    assert not (tmp_path / "plan.json").exists()


def test_bad_world_file_exits_2_without_traceback(tmp_path):
    world = tmp_path / "broken.txt"
    world.write_text("boundary 0 0 0 10 10 10\nblock 1 1 1 2 2\n")
    run = subprocess.run([sys.executable, "-m", "drake_quad_tools.cli", "plan", str(world),
                          "--out", str(tmp_path)], capture_output=True, text=True)
    assert run.returncode == 2
    assert "Traceback" not in run.stderr and "line 2" in run.stderr


def test_fly_writes_report(tmp_path):
    assert main(["fly", str(WORLDS / "seed_case2.yaml"), "--out", str(tmp_path),
                 "--duration", "3", "--no-html", "--no-plots"]) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["schema_version"] == 2
    assert set(report) == REPORT_KEYS_V1 | {"schema_version"}
    assert set(report["flight"]) == FLIGHT_KEYS_V1
    assert set(report["flight"]["integrator"]) == INTEGRATOR_KEYS_V1
    assert [set(p) for p in report["flight"]["pulses"]] == [PULSE_KEYS_V1] * 3
    assert PLAN_KEYS <= set(report["plan"])
    samples = report["samples"]
    assert set(samples) == SAMPLE_KEYS_V1
    assert report["flight"]["sim_duration_s"] == pytest.approx(3.0)
    # 50 Hz or finer.
    assert max(b - a for a, b in zip(samples["t"], samples["t"][1:])) <= 0.02 + 1e-9
    assert report["artifacts"] == {}
