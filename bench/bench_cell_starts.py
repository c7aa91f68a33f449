"""Benchmark: the robot cell from seeded random starts (alignment robustness and looks).

    .venv/bin/python bench/bench_cell_starts.py [--scenario diagrams/rod_insertion.yaml]
        [--starts 60] [--seed 2026] [--set KEY=VALUE ...] [--out out/bench]

Each start draws, around the scenario file's own values: the start pose task.p0 (X, Y, Z within
+-4 cm, slopes within +-0.3), camera.theta0 uniform in [-3, 3] rad, calibration.r_error and
calibration.f_error uniform in [-0.10, 0.10], calibration.base_to_table_error uniform in
[-0.02, 0.02] m (``--set`` overrides, e.g. ``task.plant.time_step=0.002``, apply to the file first,
and the output's name then carries them). A start the scenario refuses (ScenarioError: not in view, unreachable) is
counted and drawn again. Each start runs with :func:`partial_servo.pipeline.run` (contact
physics on). Prints, and writes to OUT/cell_starts_<scenario name>.json: how many inserted,
jammed, touched (any contact), the largest axis offset inside the pipe against the clearance,
the looks (images) to full depth over the inserted runs (median, p95, max), the settling at the
images over all runs (the largest arm and table joint errors, the rod's end's distance from
where its commanded joints put it, the unsettled images), the
simulation's wall time per look, and every failure with its --set reproducer.
"""

import argparse
import os
import time

import numpy as np
from benchkit import add_set_option, uniform_starts, write_result
from tqdm import tqdm

from partial_servo.pipeline import run
from partial_servo.scenario import ScenarioError, load_scenario, variant

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT = os.path.join(HERE, "..", "diagrams", "rod_insertion.yaml")


def draws(scenario, rng):
    """An endless stream of override dicts around ``scenario``'s own start."""
    p0 = np.asarray(scenario.task.p0, float)
    while True:
        (start,) = uniform_starts(rng, 1, position=0.04, slope=0.3, theta=3.0, calibration=0.1)
        start["task.p0"] = [float(v) for v in p0 + np.asarray(start["task.p0"])]
        yield {**start, "calibration.base_to_table_error": float(rng.uniform(-0.02, 0.02))}


def reproducer(path, overrides, base_sets=()):
    items = list(base_sets) + [f"{key}={value}" for key, value in overrides.items()]
    sets = " ".join(f"--set '{item}'" for item in items)
    return f"partial-servo simulate {os.path.relpath(path)} {sets}"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--scenario", default=DEFAULT, help="the cell's scenario file (default diagrams/rod_insertion.yaml)"
    )
    parser.add_argument("--starts", type=int, default=60, help="how many accepted starts to run (default 60)")
    parser.add_argument("--seed", type=int, default=2026, help="seed of the draws (default 2026)")
    add_set_option(parser, "task.plant.time_step=0.002")
    parser.add_argument("--out", default="out/bench", help="folder for cell_starts_<name>.json (default out/bench)")
    args = parser.parse_args()
    base = load_scenario(args.scenario, args.set)
    rng = np.random.default_rng(args.seed)
    stream = draws(base, rng)
    runs, refused = [], 0
    start_time = time.perf_counter()
    with tqdm(total=args.starts, desc="cell starts", unit="run") as bar:
        while len(runs) < args.starts:
            overrides = next(stream)
            try:
                scenario = variant(base, overrides)
                record = run(scenario)
            except ScenarioError:
                refused += 1
                continue
            s = record.summary
            runs.append(
                {
                    "overrides": overrides,
                    "inserted": s["inserted"],
                    "jammed": s["jammed"],
                    "converged": record.converged,
                    "looks": int(s["renders"]),
                    "first_contact_step": s["first_contact_step"],
                    "max_contact_force_n": s["max_contact_force_n"],
                    "max_axis_offset_mm": s["max_axis_offset_mm"],
                    "clearance_mm": s["clearance_mm"],
                    "insertion_step": s["insertion_step"],
                    "max_settling_error_rad": s["max_settling_error_rad"],
                    "max_settling_error_mm": s["max_settling_error_mm"],
                    "max_table_settling_error_rad": s["max_table_settling_error_rad"],
                    "unsettled_images": s["unsettled_images"],
                    "wall_s": record.timing["simulation_s"],
                    "ms_per_look": 1000.0 * record.timing["simulation_s"] / max(int(record.step.size), 1),
                }
            )
            bar.update(1)
            bar.set_postfix(failed=sum(not r["inserted"] for r in runs))
    looks = np.array([r["looks"] for r in runs if r["inserted"]])
    result = {
        "scenario": os.path.relpath(args.scenario),
        "overrides": args.set,
        "time_step_s": base.task.plant.time_step,
        "camera_period_s": base.camera.period,
        "starts": len(runs),
        "seed": args.seed,
        "refused_starts": refused,
        "inserted": sum(r["inserted"] for r in runs),
        "jammed": sum(r["jammed"] for r in runs),
        "touched": sum(r["first_contact_step"] is not None for r in runs),
        "beyond_clearance": sum(r["max_axis_offset_mm"] > r["clearance_mm"] for r in runs),
        "max_axis_offset_mm": max(r["max_axis_offset_mm"] for r in runs),
        "looks": (
            {"median": float(np.median(looks)), "p95": float(np.percentile(looks, 95)), "max": int(looks.max())}
            if looks.size
            else None
        ),
        "max_settling_error_rad": max(r["max_settling_error_rad"] for r in runs),
        "max_settling_error_mm": max(r["max_settling_error_mm"] for r in runs),
        "max_table_settling_error_rad": max(r["max_table_settling_error_rad"] for r in runs),
        "unsettled_images": sum(r["unsettled_images"] for r in runs),
        "ms_per_look_median": float(np.median([r["ms_per_look"] for r in runs])),
        "wall_s": time.perf_counter() - start_time,
        "failures": [
            dict(r, reproducer=reproducer(args.scenario, r["overrides"], args.set))
            for r in runs
            if not r["inserted"] or r["max_axis_offset_mm"] > r["clearance_mm"]
        ],
        "runs": runs,
    }
    print(
        f"{result['scenario']}: {result['inserted']}/{result['starts']} inserted, {result['jammed']} jammed, "
        f"{result['touched']} touched, {result['beyond_clearance']} beyond the clearance "
        f"(largest axis offset {result['max_axis_offset_mm']:.2f} mm); {refused} starts refused"
    )
    if result["looks"]:
        print(
            f"  looks to full depth: median {result['looks']['median']:.0f}, p95 {result['looks']['p95']:.1f}, "
            f"max {result['looks']['max']}"
        )
    print(
        f"  settling at the images (time step {base.task.plant.time_step:g} s, period {base.camera.period:g} s): "
        f"arm {result['max_settling_error_rad']:.2e} rad (the rod's end {result['max_settling_error_mm']:.3f} mm), "
        f"table {result['max_table_settling_error_rad']:.2e} rad, "
        f"{result['unsettled_images']} unsettled images; {result['ms_per_look_median']:.1f} ms per look (median)"
    )
    for failure in result["failures"]:
        print(
            f"  {'inserted' if failure['inserted'] else 'FAILED'} offset {failure['max_axis_offset_mm']:.2f} mm: "
            f"{failure['reproducer']}"
        )
    name = os.path.splitext(os.path.basename(args.scenario))[0]
    if args.set:
        name += "_" + "_".join(item.replace("=", "-").replace(".", "_").replace("/", "_") for item in args.set)
    write_result(args.out, f"cell_starts_{name}.json", result)


if __name__ == "__main__":
    main()
