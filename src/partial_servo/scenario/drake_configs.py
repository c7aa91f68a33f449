"""Range checks of Drake's own configs in a scenario (``simulator``: SimulatorConfig; the cell's
``task.plant``: MultibodyPlantConfig), checked here because Drake's own failure is a traceback
from deep inside it; and the late binding of Drake's config types to a block's fields."""

from pydrake.systems.analysis import GetIntegrationSchemes

from partial_servo.scenario.checks import finite, require

# The strings Drake's configs accept (checked here: Drake's own failure is a traceback).
CONTACT_MODELS = ("point", "hydroelastic", "hydroelastic_with_fallback")
DISCRETE_CONTACT_APPROXIMATIONS = ("", "tamsi", "sap", "similar", "lagged")
CONTACT_SURFACES = ("triangle", "polygon")

# The documentation of the fields of Drake's configs that a scenario holds (the scenario
# reference, :mod:`partial_servo.scenario.reference`): what the checks below allow, and a
# description where Drake's own is missing or says nothing of this project's use. Every other
# field is described by Drake's docstring.
DRAKE_KEYS = {
    "SimulatorConfig": {
        "integration_scheme": {
            "doc": "The integrator. The look-and-move diagrams are discrete (a step per look), so it "
            "matters only to a task with continuous states.",
            "choices": lambda: tuple(GetIntegrationSchemes()),
        },
        "max_step_size": {"doc": "The integrator's largest step.", "unit": "s", "range": "(0, 3600]"},
        "accuracy": {"doc": "The integrator's target accuracy (with error control).", "range": "(0, 1]"},
        "use_error_control": {"doc": "Whether the integrator controls its error (a variable step)."},
        "start_time": {"doc": "Must be 0: step j is at time j camera.period.", "unit": "s", "choices": (0.0,)},
        "target_realtime_rate": {
            "doc": "Pace the simulation at this multiple of real time; 0: as fast as possible.",
            "range": "[0, 1e6]",
        },
        "publish_every_time_step": {
            "doc": "Drake 1.51 only; must be false: the pipeline samples its loggers once per look.",
            "choices": (False,),
        },
    },
    "MultibodyPlantConfig": {
        "time_step": {
            "doc": "The plant's discrete step; a look (camera.period) must hold at least 20 of them.",
            "unit": "s",
            "range": "(0, 1]",
        },
        "penetration_allowance": {"unit": "m", "range": "(0, 1]"},
        "stiction_tolerance": {"unit": "m/s", "range": "(0, 10]"},
        "sap_near_rigid_threshold": {"range": "[0, 100]"},
        "contact_model": {
            "doc": "The contact model: the cell's arm links and platter have point-contact shapes only, "
            "so `point` or `hydroelastic_with_fallback` (the rod and the pipe hydroelastic).",
            "choices": tuple(model for model in CONTACT_MODELS if model != "hydroelastic"),
        },
        "discrete_contact_approximation": {
            "doc": "The discrete solver's contact approximation (Drake's DiscreteContactApproximation; "
            "empty: the contact model's default).",
            "choices": DISCRETE_CONTACT_APPROXIMATIONS,
        },
        "contact_surface_representation": {
            "doc": "The hydroelastic contact surface's mesh (Drake's HydroelasticContactRepresentation).",
            "choices": CONTACT_SURFACES,
        },
    },
    "Rgba": {"rgba": {"doc": "The colour as (r, g, b) or (r, g, b, a), each in [0, 1].", "range": "[0, 1]"}},
    "VisualizationConfig": {
        "publish_period": {"unit": "s", "range": "(0, 3600]"},
        "initial_proximity_alpha": {"range": "[0, 1]"},
        "mouse_interaction_stiffness": {"unit": "1/s^2", "range": "(0, 1e6]"},
        "lcm_bus": {
            "doc": "Must stay `default`: the cell's visualization publishes to Meshcat only.",
            "choices": ("default",),
        },
    },
}


def validate_plant_config(config, where):
    """Ranges of Drake's MultibodyPlantConfig (the cell's ``task.plant``)."""
    for name in ("time_step", "penetration_allowance", "stiction_tolerance", "sap_near_rigid_threshold"):
        finite(f"{where}.{name}", getattr(config, name))
    require(config.time_step > 0.0, f"{where}.time_step must be positive (a discrete plant)")
    require(
        config.penetration_allowance > 0.0 and config.stiction_tolerance > 0.0,
        f"{where}.penetration_allowance and {where}.stiction_tolerance must be positive",
    )
    require(config.sap_near_rigid_threshold >= 0.0, f"{where}.sap_near_rigid_threshold must be >= 0")
    require(
        config.contact_model in CONTACT_MODELS,
        f"{where}.contact_model must be one of {', '.join(CONTACT_MODELS)}; got {config.contact_model!r}",
    )
    require(
        config.discrete_contact_approximation in DISCRETE_CONTACT_APPROXIMATIONS,
        f"{where}.discrete_contact_approximation must be one of "
        f"{', '.join(repr(v) for v in DISCRETE_CONTACT_APPROXIMATIONS)}; got {config.discrete_contact_approximation!r}",
    )
    require(
        config.contact_surface_representation in CONTACT_SURFACES,
        f"{where}.contact_surface_representation must be one of {', '.join(CONTACT_SURFACES)}",
    )


def validate_simulator_config(config):
    """Ranges of Drake's SimulatorConfig (``simulator``)."""
    require(
        config.integration_scheme in GetIntegrationSchemes(),
        f"simulator.integration_scheme must be one of {', '.join(GetIntegrationSchemes())}; "
        f"got {config.integration_scheme!r}",
    )
    for name in ("max_step_size", "accuracy", "target_realtime_rate", "start_time"):
        finite(f"simulator.{name}", getattr(config, name))
    require(
        config.max_step_size > 0.0 and config.accuracy > 0.0,
        "simulator.max_step_size and simulator.accuracy must be positive",
    )
    require(config.target_realtime_rate >= 0.0, "simulator.target_realtime_rate must be >= 0 (0: as fast as possible)")
    require(config.start_time == 0.0, "simulator.start_time must be 0 (step j is at time j camera.period)")
    # Drake 1.51 has this field, newer releases do not (detected by capability, not by version).
    require(
        not getattr(config, "publish_every_time_step", False),
        "simulator.publish_every_time_step must be false: the pipeline samples its loggers once per look",
    )
