"""Benchmark: looks (look-and-move steps until the true pose converges) per controller/policy pair.

    .venv/bin/python bench/bench_looks.py [--out out/bench] [--trials 100] [--seed 2026] [--max-steps 300]
                                          [--set controller.gain=adaptive ...]

Runs the 3-D rod task of diagrams/rod_3d_fewest_looks.yaml (perspective camera) with
:func:`partial_servo.pipeline.run` from seeded random starts, the same draws for every pair (the
comparison is paired). The estimator keeps the file's settings (it guesses 0.5 px and learns the
noise: nothing is told) except in ``hard``. The sets (``--sets``, default all):

- px05, px1, px2, px5: image noise 0.5, 1, 2, 5 px (each draw its own camera.seed); r_error,
  f_error uniform in [-0.15, 0.15], start (X, Y, Z) uniform in [-0.08, 0.08] m, slope errors in
  [-0.4, 0.4], camera.theta0 in [-1, 1] rad; lam and camera.step as in the file (0.3, 0.2 rad);
- calib40: as px05 with r and f off by up to 40 %; far: as px05 from (X, Y, Z) in +-0.25 m,
  slopes in +-1.2 and theta0 anywhere (+-pi);
- move_error: as px05, each executed move off by a gain within +-5 % (robot.move_error, per
  component and run) plus 0.5 mm (0.5 mrad) of noise (robot.move_noise); outliers: 5 % of the
  images with one endpoint 40 px off; dropouts: 30 % of the images lost (they count as looks);
- hard: r/f off by up to 30 % and 2 px noise, the estimator told 2 px (the earlier set).

``--set KEY=VALUE`` sets a scenario key in every run of both files (the adaptive gain's study in
docs/MATHEMATICS.md, "An adaptive gain", runs the paper's pair with ``controller.gain=adaptive``).

The pairs (``--pairs``, default estimating/active and jacobian/time_sharing; ``all``: six) and
the point task of diagrams/point_2d_fewest_looks.yaml from its own start (7, 7), noise-free. A
start the scenario refuses (ScenarioError, e.g. not visible) is drawn again. For each set: the
information floor of every start (:func:`partial_servo.analysis.floor.information_floor`,
median / p95), and per pair the success rate (converged within --max-steps; a run that raises
counts as failed, its error printed), looks median / p95 / max over the converged runs, the
median of looks / floor, the largest |camera_step| seen, and for the estimating controller the
median (over all runs) of the steps moved by the paper's law (law == 0), and the camera's
reversals (turns back) per run, median and max; with the paper's pair too, the paired
comparison (runs where the estimating controller needs no more looks, the median saving).
Writes OUT/looks.json and OUT/looks_cdf.png (empirical CDF of the looks per pair, one panel per
set).
"""

import argparse
import os
import time

import numpy as np
from benchkit import add_set_option, source_fingerprint, uniform_starts, write_result
from tqdm import tqdm

from partial_servo.analysis.floor import information_floor
from partial_servo.pipeline import run
from partial_servo.scenario import ScenarioError, load_scenario, variant

HERE = os.path.dirname(os.path.abspath(__file__))
ROD = os.path.join(HERE, "..", "diagrams", "rod_3d_fewest_looks.yaml")
POINT = os.path.join(HERE, "..", "diagrams", "point_2d_fewest_looks.yaml")

ALL_PAIRS = [
    ("jacobian", "paper"),
    ("jacobian", "time_sharing"),
    ("jacobian", "fixed_rotation"),
    ("estimating", "fixed_rotation"),
    ("estimating", "active"),
    ("jacobian", "active"),
]
DEFAULT_PAIRS = [("estimating", "active"), ("jacobian", "time_sharing")]
POINT_PAIRS = [("estimating", "active"), ("jacobian", "paper"), ("estimating", "fixed_rotation")]

BASE = {"calibration": 0.15, "noise": 0.5, "estimator_noise": None, "position": 0.08, "slope": 0.4, "theta": 1.0}
# set name -> its draws (calibration half-range, camera pixel noise [px], the estimator's told
# noise or None, the start's half-ranges) and the truth's knobs.
SETS = {
    "px05": {**BASE},
    "px1": {**BASE, "noise": 1.0},
    "px2": {**BASE, "noise": 2.0},
    "px5": {**BASE, "noise": 5.0},
    "calib40": {**BASE, "calibration": 0.40},
    "far": {**BASE, "position": 0.25, "slope": 1.2, "theta": float(np.pi)},
    "move_error": {**BASE, "knobs": {"robot.move_error": 0.05, "robot.move_noise": 0.0005}},
    "outliers": {**BASE, "knobs": {"camera.outlier_probability": 0.05, "camera.outlier_px": 40.0}},
    "dropouts": {**BASE, "knobs": {"camera.dropout_probability": 0.3}},
    "hard": {**BASE, "calibration": 0.30, "noise": 2.0, "estimator_noise": 2.0},
}

# The targets (docs/PERFORMANCE.md): (set, median, p95) of estimating/active.
TARGETS = {"px05": (4, 6), "px1": (6, 9), "px2": (10, 20), "px5": (40, 100)}
ROBUST_TARGET = 7  # move_error, outliers, dropouts: 100 % converged, median <= 7


def pair_name(pair):
    return f"{pair[0]}/{pair[1]}"


def pair_changes(pair, estimator_noise, max_steps):
    controller, policy = pair
    changes = {"controller.name": controller, "policy.name": policy, "stop.max_steps": max_steps}
    if (controller == "estimating" or policy == "active") and estimator_noise is not None:
        changes["estimator.pixel_noise"] = estimator_noise
    return changes


def draw_starts(scenario, rng, trials, spec, pairs, max_steps):
    """``trials`` random starts {dotted path: value} of the set ``spec``, each accepted by every
    pair's variant."""
    starts, redrawn = [], 0
    while len(starts) < trials:
        (drawn,) = uniform_starts(rng, 1, spec["position"], spec["slope"], spec["theta"], spec["calibration"])
        start = {
            **drawn,
            "camera.pixel_noise": spec["noise"],
            "camera.seed": int(rng.integers(0, 2**31 - 1)),
            **spec.get("knobs", {}),
        }
        try:
            for pair in pairs:
                variant(scenario, {**start, **pair_changes(pair, spec["estimator_noise"], max_steps)})
        except ScenarioError:
            redrawn += 1
            continue
        starts.append(start)
    return starts, redrawn


def floors(scenario, starts, max_steps):
    """The information floor of each start (None where not reached within max_steps)."""
    return [information_floor(variant(scenario, {**start, "stop.max_steps": max_steps})).looks for start in starts]


def paired(estimating, paper):
    """The paired comparison of two pairs' runs on the same starts."""
    both = [
        (e, p)
        for e, p, ce, cp in zip(
            estimating["looks"], paper["looks"], estimating["converged_runs"], paper["converged_runs"]
        )
        if ce and cp
    ]
    never_worse = [ce or not cp for ce, cp in zip(estimating["converged_runs"], paper["converged_runs"])]
    return {
        "converges_whenever_paper_does": bool(all(never_worse)),
        "no_more_looks_fraction": float(np.mean([e <= p for e, p in both])) if both else None,
        "median_saving": float(np.median([p - e for e, p in both])) if both else None,
    }


def camera_reversals(camera_step):
    """How often the camera turned back: sign changes between consecutive non-zero steps."""
    signs = np.sign(camera_step[camera_step != 0.0])
    return int(np.sum(signs[1:] != signs[:-1]))


def one_run(scenario):
    """(converged, looks, max |camera_step|, steps by the paper's law or None, error or None,
    camera reversals before convergence) of one run; a run that raises counts as not converged
    (looks = max_steps), its error kept."""
    try:
        record = run(scenario)
    except Exception as error:  # noqa: BLE001 - a crash in src/ is a failed run, reported
        return False, int(scenario.stop.max_steps), 0.0, None, f"{type(error).__name__}: {error}", 0
    camera_step = float(np.max(np.abs(record.camera_step))) if record.camera_step.size else 0.0
    law = record.extra.get("law")
    seed_law = None if law is None else int(np.sum(law[: record.steps] == 0))
    reversals = camera_reversals(np.asarray(record.camera_step[: record.steps]))
    return bool(record.converged), int(record.steps), camera_step, seed_law, None, reversals


def summarise(runs, max_steps):
    """The printed numbers of one pair's runs (a list of one_run tuples)."""
    converged = np.array([r[0] for r in runs])
    looks = np.array([r[1] for r in runs])
    good = looks[converged]
    seed_law = [r[3] for r in runs if r[3] is not None]
    return {
        "runs": len(runs),
        "converged": int(converged.sum()),
        "success_rate": float(converged.mean()),
        "looks_median": float(np.median(good)) if good.size else None,
        "looks_p95": float(np.percentile(good, 95)) if good.size else None,
        "looks_max": int(good.max()) if good.size else None,
        "max_abs_camera_step": float(max(r[2] for r in runs)),
        "seed_law_steps_median": float(np.median(seed_law)) if seed_law else None,
        "camera_reversals_median": float(np.median([r[5] for r in runs])),
        "camera_reversals_max": int(max(r[5] for r in runs)),
        "errors": [{"run": i, "error": r[4]} for i, r in enumerate(runs) if r[4] is not None],
        "looks": [int(v) for v in looks],
        "converged_runs": [bool(v) for v in converged],
        "max_steps": max_steps,
    }


def fmt(value, digits=1):
    return "-" if value is None else f"{value:.{digits}f}"


def print_table(title, results, camera_step):
    print(f"\n{title}")
    print(
        f"  {'controller/policy':28s} {'success':>8s} {'median':>7s} {'p95':>7s} {'max':>5s} "
        f"{'max|dtheta|':>11s} {'paper-law steps':>14s} {'reversals med/max':>18s}"
    )
    for name, result in results.items():
        flag = "" if result["max_abs_camera_step"] <= camera_step + 1e-12 else "  (> camera.step!)"
        print(
            f"  {name:28s} {100 * result['success_rate']:7.1f}% {fmt(result['looks_median']):>7s} "
            f"{fmt(result['looks_p95']):>7s} {fmt(result['looks_max'], 0):>5s} "
            f"{result['max_abs_camera_step']:11.4f} {fmt(result['seed_law_steps_median']):>14s} "
            f"{fmt(result['camera_reversals_median']):>10s} / {result['camera_reversals_max']:<5d}{flag}"
        )
        for error in result["errors"]:
            print(f"    run {error['run']} raised {error['error']} (counted as not converged)")


def plot_cdf(sets, path, max_steps):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, len(sets), figsize=(6.5 * len(sets), 6.2), sharey=True)
    axes = np.atleast_1d(axes)
    colours = plt.get_cmap("tab10")
    styles = ["-", "--", "-.", ":", "-", "--"]
    for axis, (set_name, results) in zip(axes, sets.items()):
        for i, (name, result) in enumerate(results.items()):
            looks = np.sort([k for k, c in zip(result["looks"], result["converged_runs"]) if c])
            n = result["runs"]
            # a step function from 0 to the fraction converged (the unconverged never arrive)
            x = np.concatenate([[0.8], looks, [max_steps]]) if looks.size else np.array([0.8, max_steps])
            y = np.concatenate([[0.0], np.arange(1, looks.size + 1) / n, [looks.size / n]])
            axis.step(
                np.maximum(x, 0.8),
                y,
                where="post",
                color=colours(i),
                linestyle=styles[i],
                linewidth=2.0,
                label=f"{name} ({100 * result['success_rate']:.0f}%)",
            )
        axis.set_xscale("log")
        axis.set_xlim(0.8, max_steps)
        axis.set_ylim(0.0, 1.02)
        axis.set_xlabel("looks until converged (log scale)")
        axis.set_title(f"{set_name} set ({results[next(iter(results))]['runs']} starts)")
        axis.grid(True, which="both", alpha=0.3)
        axis.legend(
            loc="upper center",
            bbox_to_anchor=(0.5, -0.13),
            ncol=2,
            fontsize=9,
            title="controller/policy (converged within max steps)",
            title_fontsize=9,
        )
    axes[0].set_ylabel("fraction converged")
    figure.suptitle("Empirical CDF of looks, rod 3-D task (rod_3d_fewest_looks.yaml)")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", default="out/bench", help="folder for looks.json and looks_cdf.png (default out/bench)"
    )
    parser.add_argument("--trials", type=int, default=100, help="random starts per set (default 100)")
    parser.add_argument("--seed", type=int, default=2026, help="master seed of the draws (default 2026)")
    parser.add_argument(
        "--max-steps", type=int, default=500, help="steps a run may take to converge (stop.max_steps, default 500)"
    )
    parser.add_argument("--sets", default=",".join(SETS), help=f"comma-separated sets (default all: {','.join(SETS)})")
    parser.add_argument(
        "--pairs",
        default=",".join(pair_name(p) for p in DEFAULT_PAIRS),
        help="comma-separated controller/policy pairs, or 'all' (default estimating/active,jacobian/time_sharing)",
    )
    add_set_option(parser, "controller.gain=adaptive")
    args = parser.parse_args()
    pairs = ALL_PAIRS if args.pairs == "all" else [tuple(name.split("/")) for name in args.pairs.split(",")]
    chosen = args.sets.split(",")
    unknown = [name for name in chosen if name not in SETS]
    if unknown:
        parser.error(f"unknown sets {unknown}; the sets are {', '.join(SETS)}")
    began = time.perf_counter()
    source = source_fingerprint(os.path.join(HERE, ".."))
    try:
        rod = load_scenario(ROD, args.set)
        point = load_scenario(POINT, args.set)
    except ScenarioError as error:
        parser.error(str(error))
    # One stream per set in SETS' order, whichever sets run: a set's draws never depend on --sets.
    streams = dict(zip(SETS, np.random.SeedSequence(args.seed).spawn(len(SETS))))

    sets, draws = {}, {}
    for set_name in chosen:
        spec = SETS[set_name]
        rng = np.random.default_rng(streams[set_name])
        starts, redrawn = draw_starts(rod, rng, args.trials, spec, pairs, args.max_steps)
        floor = floors(rod, starts, args.max_steps)
        reached = [value for value in floor if value is not None]
        draws[set_name] = {
            "starts": starts,
            "redrawn": redrawn,
            "spec": spec,
            "floor": floor,
            "floor_median": float(np.median(reached)) if reached else None,
            "floor_p95": float(np.percentile(reached, 95)) if reached else None,
        }
        results = {}
        for pair in pairs:
            changes = pair_changes(pair, spec["estimator_noise"], args.max_steps)
            runs = [
                one_run(variant(rod, {**start, **changes}))
                for start in tqdm(starts, desc=f"{set_name} {pair_name(pair)}", unit="run")
            ]
            result = summarise(runs, args.max_steps)
            ratios = [k / f for k, c, f in zip(result["looks"], result["converged_runs"], floor) if c and f]
            result["looks_over_floor_median"] = float(np.median(ratios)) if ratios else None
            results[pair_name(pair)] = result
        if "estimating/active" in results and "jacobian/time_sharing" in results:
            draws[set_name]["paired"] = paired(results["estimating/active"], results["jacobian/time_sharing"])
        sets[set_name] = results

    point_results = {}
    for pair in POINT_PAIRS:
        scenario = variant(point, {**pair_changes(pair, None, args.max_steps), "camera.pixel_noise": 0.0})
        point_results[pair_name(pair)] = summarise([one_run(scenario)], args.max_steps)

    camera_step = rod.camera.step
    for set_name, results in sets.items():
        spec, drawn = SETS[set_name], draws[set_name]
        print_table(
            f"{set_name} set: {args.trials} starts ({drawn['redrawn']} redrawn), r/f error in "
            f"+-{spec['calibration']}, {spec['noise']} px noise, {spec.get('knobs', {}) or 'no truth knobs'}, "
            f"max {args.max_steps} steps; information floor median {fmt(drawn['floor_median'])}, "
            f"p95 {fmt(drawn['floor_p95'])}",
            results,
            camera_step,
        )
        for name, result in results.items():
            print(f"  {name:28s} looks / floor, median {fmt(result['looks_over_floor_median'], 2)}")
        if "paired" in drawn:
            comparison = drawn["paired"]
            fraction = comparison["no_more_looks_fraction"]
            print(
                f"  paired with jacobian/time_sharing: converges whenever it does: "
                f"{comparison['converges_whenever_paper_does']}; no more looks on "
                f"{fmt(None if fraction is None else 100 * fraction)} % "
                f"of the draws; median saving {fmt(comparison['median_saving'])} looks"
            )
    print_table(f"point task from (7, 7), noise-free, max {args.max_steps} steps", point_results, point.camera.step)

    targets = {}
    for set_name, (median, p95) in TARGETS.items():
        result = sets.get(set_name, {}).get("estimating/active")
        if result is not None:
            targets[f"{set_name}_median_le_{median}_p95_le_{p95}_all_converged"] = (
                result["success_rate"] == 1.0
                and result["looks_median"] is not None
                and result["looks_median"] <= median
                and result["looks_p95"] <= p95
            )
    for set_name in ("move_error", "outliers", "dropouts"):
        result = sets.get(set_name, {}).get("estimating/active")
        if result is not None:
            targets[f"{set_name}_all_converged_median_le_{ROBUST_TARGET}"] = (
                result["success_rate"] == 1.0 and result["looks_median"] <= ROBUST_TARGET
            )
    wall = time.perf_counter() - began
    print("\ntargets (estimating/active):")
    for key, met in targets.items():
        print(f"  {key:50s} {'met' if met else 'NOT met'}")
    print(f"wall time {wall:.1f} s")

    result = {
        "source": source,
        "scenario": "diagrams/rod_3d_fewest_looks.yaml",
        "point_scenario": "diagrams/point_2d_fewest_looks.yaml",
        "master_seed": args.seed,
        "overrides": args.set,
        "trials": args.trials,
        "max_steps": args.max_steps,
        "camera_step_limit": camera_step,
        "looks_definition": "record.steps of pipeline.run (moves before the first converged row), "
        "over converged runs; success = converged within max_steps",
        "seed_law_definition": "median over all runs of the rows before record.steps with law == 0",
        "sets": sets,
        "point": point_results,
        "draws": draws,
        "targets": targets,
        "wall_time_s": wall,
    }
    write_result(args.out, "looks.json", result)
    plot_cdf(sets, os.path.join(args.out, "looks_cdf.png"), args.max_steps)


if __name__ == "__main__":
    main()
