"""Run one scenario over several values of one key (seed Figs. 4 and 5)."""

import logging

import numpy as np
from tqdm import tqdm

from partial_servo.pipeline import run
from partial_servo.scenario import InsertionCell, ScenarioError, load_scenario

_logger = logging.getLogger(__name__)

# The rows of seed Fig. 5: runs at these gains, drawn when the swept key is FIG5_PARAM.
FIG5_PARAM = "controller.lam"
FIG5_LAMBDAS = (0.95, 0.5, 0.2, 0.05)


def parse_values(text):
    """"a,b,c" or "start:stop:step" (stop included when on the grid) -> list of floats."""
    text = text.strip()
    try:
        if ":" in text:
            parts = [float(part) for part in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            start, stop, step = parts
            if step <= 0.0 or stop < start:
                raise ScenarioError(f"--values {text!r}: need start <= stop and step > 0")
            count = int(np.floor((stop - start) / step + 1e-9)) + 1
            return [round(start + i * step, 12) for i in range(count)]
        return [float(part) for part in text.split(",") if part.strip()]
    except ScenarioError:
        raise
    except ValueError:
        raise ScenarioError(f"--values {text!r}: expected a comma list or start:stop:step of numbers")


def _refuse_cell(scenario):
    if isinstance(scenario.task, InsertionCell):
        raise ScenarioError("sweep runs the kinematic scenarios (PointTask, RodTask, StereoRods); "
                            "simulate the robot cell (InsertionCell) one scenario at a time")


def run_sweep(path, param, values, overrides=None, progress=True):
    """Run the scenario at ``path`` for each value of ``param``; return the run records.

    Args:
        path: scenario file; overrides: its ``KEY=VALUE`` overrides (dotted paths).
        param: the dotted path of the swept key (e.g. ``controller.lam``,
            ``calibration.r_error``); values: its values.

    Raises:
        ScenarioError: no values, a bad key or value, or the robot cell.
    """
    if not values:
        raise ScenarioError("--values: no values given")
    _refuse_cell(load_scenario(path, overrides))
    scenarios = [load_scenario(path, list(overrides or []) + [f"{param}={value!r}"]) for value in values]
    records = []
    for scenario in tqdm(scenarios, desc=f"sweep {param}", disable=not progress):
        records.append(run(scenario))
    return records


def run_fig5_rows(path, overrides=None, lambdas=FIG5_LAMBDAS):
    """The runs of seed Fig. 5: one per lambda (``controller.lam``)."""
    _refuse_cell(load_scenario(path, overrides))
    return [run(load_scenario(path, list(overrides or []) + [f"{FIG5_PARAM}={lam!r}"])) for lam in lambdas]
