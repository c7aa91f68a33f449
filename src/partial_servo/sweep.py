"""Run one scenario over several values of one key (seed Figs. 4 and 5)."""

import logging

import numpy as np
from tqdm import tqdm

from partial_servo.scenario import ScenarioError, load_scenario
from partial_servo.simulation import run_scenario

_logger = logging.getLogger(__name__)

# The rows of seed Fig. 5.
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
    except ValueError:
        raise ScenarioError(f"--values {text!r}: expected a comma list or start:stop:step of numbers")


def run_sweep(path, param, values, overrides=None, progress=True):
    """Run the scenario at ``path`` for each value of ``param``; return the run records."""
    if not values:
        raise ScenarioError("--values: no values given")
    scenarios = [load_scenario(path, list(overrides or []) + [f"{param}={value!r}"]) for value in values]
    if scenarios[0].task == "rod_insertion":
        raise ScenarioError("sweep runs the kinematic scenarios (point_2d, rod_3d, stereo_rod_3d); "
                            "simulate the robot cell one scenario at a time")
    records = []
    for scenario in tqdm(scenarios, desc=f"sweep {param}", disable=not progress):
        records.append(run_scenario(scenario))
    return records


def run_fig5_rows(path, overrides=None, lambdas=FIG5_LAMBDAS):
    """The runs of seed Fig. 5: one per lambda."""
    return [run_scenario(load_scenario(path, list(overrides or []) + [f"lam={lam!r}"])) for lam in lambdas]
