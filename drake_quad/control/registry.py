"""The controllers a scenario can choose by name.

Every controller derives from drake_quad.control.base.Controller (input ports `state` (12) and
`desired` (18), output ports `rotor_thrusts` (4, N) and `attitude_error` (1)), so
drake_quad.simulation.closed_loop wires any of them the same way. To add one, derive from
Controller and register a factory here.
"""


def _make_se3(*, vehicle, scenario):
    from drake_quad.control.se3 import Se3Controller
    return Se3Controller(vehicle=vehicle, gains=scenario.gains)


def _make_feedback_linearization(*, vehicle, scenario):
    from drake_quad.control.feedback_linearization import FeedbackLinearizationController
    return FeedbackLinearizationController(vehicle=vehicle,
                                           gains=scenario.feedback_linearization_gains)


def _make_backstepping(*, vehicle, scenario):
    from drake_quad.control.backstepping import BacksteppingController
    return BacksteppingController(vehicle=vehicle, gains=scenario.backstepping_gains)


# name -> factory(*, vehicle: VehicleParams, scenario: Scenario) -> Controller
CONTROLLERS = {
    "se3": _make_se3,
    "feedback_linearization": _make_feedback_linearization,
    "backstepping": _make_backstepping,
}


def make_controller(name, *, vehicle, scenario):
    """Builds the controller `name` for a vehicle model (the controller's belief of the plant)."""
    try:
        factory = CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; choose one of "
                         f"{', '.join(CONTROLLERS)}") from None
    return factory(vehicle=vehicle, scenario=scenario)
