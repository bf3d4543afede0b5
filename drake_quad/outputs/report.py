"""report.json: the plan, the flight's metrics and its samples, as plain JSON types.

`schema_version` counts changes to the layout: a reader checks it before reading the keys.
Version 2 added `schema_version` itself; the keys are otherwise those of version 1.
"""

import math

import numpy as np

from drake_quad.planning.planner import plan_to_dict

# The layout version of report.json (int).
REPORT_SCHEMA_VERSION = 2
# The report's `samples` are written at this rate or finer (Hz).
REPORT_SAMPLE_RATE_HZ = 50.0


def _rounded(array, digits=6):
    return np.round(np.asarray(array, dtype=float), digits).tolist()


def report_dict(result) -> dict:
    """The report.json content of a drake_quad.simulation.flight.FlightResult: plan, flight
    metrics, and samples at >= 50 Hz (the caller adds `artifacts`)."""
    log = result.log
    period = float(np.median(np.diff(log.t_s))) if len(log.t_s) > 1 else 1.0
    stride = max(1, int(math.floor((1.0 / REPORT_SAMPLE_RATE_HZ) / period + 1e-9)))
    idx = slice(None, None, stride)
    return {
        "schema_version": REPORT_SCHEMA_VERSION,
        "scenario": result.scenario.name,
        "controller": result.scenario.controller,
        "plan": plan_to_dict(result.plan),
        "flight": result.metrics.to_dict(),
        "samples": {
            "t": _rounded(log.t_s[idx]),
            "position": _rounded(log.position_W_m[idx]),
            "desired_position": _rounded(log.desired_position_W_m[idx]),
            "attitude_error": _rounded(log.attitude_error[idx], 8),
            "rotor_thrusts": _rounded(log.rotor_thrusts_N[idx]),
        },
    }
