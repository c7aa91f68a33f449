"""Benchmark: the information floor (analysis/floor.py) over random starts, and its cost.

    .venv/bin/python bench/bench_floor.py [--out out/bench] [--trials 200] [--seed 2026]

The 3-D rod task of diagrams/rod_3d_fewest_looks.yaml from seeded random starts drawn as
bench/bench_looks.py's default set (start (X, Y, Z) uniform in [-0.08, 0.08] m, slope errors in
[-0.4, 0.4], camera.theta0 in [-1, 1] rad, r_error and f_error in [-0.15, 0.15]; a start the
scenario refuses is drawn again), at each image noise of --noises: the floor's median, p10, p90,
min and max over the starts, and the wall time of one floor (median and max; the first call of a
process, which computes the goal's interpolation table, is timed apart). Writes OUT/floor.json.
"""

import argparse
import os
import time

import numpy as np
from benchkit import uniform_starts, write_result

from partial_servo.analysis import floor
from partial_servo.scenario import ScenarioError, load_scenario, variant

HERE = os.path.dirname(os.path.abspath(__file__))
ROD = os.path.join(HERE, "..", "diagrams", "rod_3d_fewest_looks.yaml")


def draw_starts(scenario, rng, trials):
    """``trials`` random starts {dotted path: value} that the scenario accepts."""
    starts = []
    while len(starts) < trials:
        (start,) = uniform_starts(rng, 1)
        try:
            variant(scenario, start, warn=False)
        except ScenarioError:
            continue
        starts.append(start)
    return starts


def row_line(noise, row):
    """One noise level's line of the printed table."""
    return (
        f"{noise:g} px: floor median {row['median']:g} (p10 {row['p10']:g}, p90 {row['p90']:g}, "
        f"min {row['min']:g}, max {row['max']:g}; {row['unreached']} not reached); "
        f"{row['ms_median']:.1f} ms a floor (max {row['ms_max']:.1f})"
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="out/bench", help="output folder for floor.json")
    parser.add_argument("--trials", type=int, default=200, help="random starts")
    parser.add_argument("--seed", type=int, default=2026, help="the starts' seed")
    parser.add_argument("--noises", default="0.5,1,2,5", help="image noises [px], comma-separated")
    args = parser.parse_args()
    scenario = load_scenario(ROD)
    starts = draw_starts(scenario, np.random.default_rng(args.seed), args.trials)
    first = time.perf_counter()
    floor.information_floor(variant(scenario, starts[0], warn=False))
    first = time.perf_counter() - first
    result = {"scenario": os.path.relpath(ROD), "trials": args.trials, "seed": args.seed, "first_call_s": first}
    print(f"first call (the goal's interpolation table): {1e3 * first:.0f} ms")
    for noise in [float(v) for v in args.noises.split(",")]:
        looks, times = [], []
        for start in starts:
            trial = variant(scenario, {**start, "camera.pixel_noise": noise}, warn=False)
            begin = time.perf_counter()
            looks.append(floor.information_floor(trial).looks)
            times.append(time.perf_counter() - begin)
        reached = np.array([v for v in looks if v is not None], dtype=float)
        row = {
            "noise_px": noise,
            "unreached": sum(v is None for v in looks),
            "median": float(np.median(reached)) if reached.size else None,
            "p10": float(np.percentile(reached, 10)) if reached.size else None,
            "p90": float(np.percentile(reached, 90)) if reached.size else None,
            "min": float(reached.min()) if reached.size else None,
            "max": float(reached.max()) if reached.size else None,
            "ms_median": 1e3 * float(np.median(times)),
            "ms_max": 1e3 * float(np.max(times)),
        }
        result[f"{noise:g}px"] = row
        print(row_line(noise, row))
    return write_result(args.out, "floor.json", result)


if __name__ == "__main__":
    main()
