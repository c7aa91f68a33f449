"""Benchmark: the tight cell campaign's trials (diagrams/campaigns/insertion_tight.yaml) on this
machine, one process, with the wall time of each trial split by where it goes.

    .venv/bin/python bench/bench_tight_trials.py [--trials 20] [--variant chamfer] [--out out/bench]

Runs the campaign's first ``--trials`` draws of one variant as its workers do
(:func:`partial_servo.campaign.trial.run_trial`'s scenario, :func:`partial_servo.pipeline.run`
reusing the previous trial's diagram, :class:`partial_servo.pipeline.DiagramReuse`; ``--no-reuse``:
a diagram built for each trial),
with timers wrapped around the systems' Python callbacks (installed on their classes before
the diagrams are built; the package itself carries no timers):

- ``build``: the diagram's construction, or its retargeting and reset (the pipeline's ``build_s``);
- ``render``: the measurement's update less its measurement (the RgbdSensor renders when the
  update evaluates its image);
- ``image_noise``: ``camera.image_noise``'s draw (its 16-bit uniforms for the whole image:
  :class:`partial_servo.cell.colour_image.NoisyImage`); ``crossing_points``: the crossing-point
  measurement of the image, which turns the draws into grey levels where it reads pixels (the
  noise's addition is there since issue 34);
- ``estimator``: the multi-view estimator's update and posterior, the active camera policy;
- ``controller``: the cell's estimating controller, ArmMotion (its IK), the turntable command,
  the force-guided insertion (its rule and differential IK);
- ``force_sensing``: the wrist sensor and the contact monitor (every plant step);
- ``plant``: the rest of the simulation: MultibodyPlant's SAP steps and the framework;
- ``outcome``: the run's record from its logs (after the simulation).

Prints the medians per trial and the totals, and writes them to OUT/bench_tight_trials.json.
With ``--floor``, also the floor of what Drake itself costs a look: the first trial's station
alone (its plant, no controller, no render, the arm held at its start) stepped through 13
looks, and the build of its diagram; each against the render.
The machine is shared: numbers from a loaded machine are not comparable.
"""

import argparse
import collections
import contextlib
import functools
import os
import time

import numpy as np
from benchkit import write_result

from partial_servo.campaign.spec import load_campaign
from partial_servo.campaign.trial import reuse_key
from partial_servo.pipeline import DiagramReuse, run
from partial_servo.scenario import ScenarioError, variant

HERE = os.path.dirname(os.path.abspath(__file__))
CAMPAIGN = os.path.join(HERE, "..", "diagrams", "campaigns", "insertion_tight.yaml")
SECONDS = collections.defaultdict(float)


def timed(bucket, function):
    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            SECONDS[bucket] += time.perf_counter() - start

    return wrapper


def install_timers():
    """Wrap the cell's system callbacks (class attributes, before any diagram is built)."""
    from partial_servo.cell import compliance, estimating, force_sensing, outcome, systems
    from partial_servo.systems import estimating as loop_estimating

    targets = [
        (systems.CrossingPointMeasurement, "_update", "measurement_update"),
        (systems.CrossingPointMeasurement, "measured_image", "image_noise"),
        (systems.CrossingPointMeasurement, "measure_image", "crossing_points"),
        (loop_estimating.MultiViewEstimator_[float], "_update", "estimator"),
        (loop_estimating.MultiViewEstimator_[float], "_calc_posterior", "estimator"),
        (loop_estimating.ActiveCameraPolicy_[float], "_update", "estimator"),
        (loop_estimating.ActiveCameraPolicy_[float], "_calc_step", "estimator"),
        (estimating.CellEstimatingController, "_update", "controller"),
        (estimating.CellEstimatingController, "decide", "controller"),
        (systems.ArmMotion, "_update", "controller"),
        (systems.ArmMotion, "_desired", "controller"),
        (systems.TableCommand, "_update", "controller"),
        (compliance.ForceGuidedInsertion, "_update", "controller"),
        (compliance.ForceGuidedInsertion, "_desired", "controller"),
        (force_sensing.ToolContactWrench, "_calc", "force_sensing"),
        (force_sensing.WristForceSensor, "_wrench", "force_sensing"),
        (force_sensing.ContactMonitor, "_update", "force_sensing"),
    ]
    for owner, name, bucket in targets:
        setattr(owner, name, timed(bucket, getattr(owner, name)))
    outcome.cell_rows = timed("outcome", outcome.cell_rows)
    from partial_servo.cell import diagram

    diagram.cell_rows = outcome.cell_rows


def split(record, seconds):
    """{bucket: seconds} of one trial from its record's timing and the timers."""
    timing = record.timing
    measurement = seconds.pop("measurement_update", 0.0)
    inside = seconds["image_noise"] + seconds["crossing_points"]
    parts = {
        "build": timing["build_s"],
        "render": measurement - inside,
        "image_noise": seconds["image_noise"],
        "crossing_points": seconds["crossing_points"],
        "estimator": seconds["estimator"],
        "controller": seconds["controller"],
        "force_sensing": seconds["force_sensing"],
    }
    parts["plant"] = timing["simulation_s"] - sum(v for k, v in parts.items() if k != "build")
    parts["outcome"] = seconds["outcome"]
    return parts


def plant_floor(scenario, looks=13, repeats=5):
    """Median seconds a look of the station alone: its plant stepped through ``looks`` periods
    with the arm held at the start joints and the table at camera.theta0 (no contact), nothing
    else evaluated (no controller, no render, no Python system)."""
    from pydrake.systems.analysis import Simulator

    from partial_servo.cell.diagram import start_joints
    from partial_servo.cell.station import build_station

    seconds = []
    for _ in range(repeats):
        q0, reference = start_joints(scenario)
        station, _cell = build_station(scenario, q0, reference=reference)
        context = station.CreateDefaultContext()
        station.GetInputPort("arm.position").FixValue(context, q0)
        station.GetInputPort("arm.velocity").FixValue(context, np.zeros(len(q0)))
        station.GetInputPort("arm.torque").FixValue(context, np.zeros(len(q0)))
        station.GetInputPort("table.position").FixValue(context, [scenario.camera.theta0])
        simulator = Simulator(station, context)
        simulator.Initialize()
        start = time.perf_counter()
        simulator.AdvanceTo(looks * scenario.camera.period)
        seconds.append((time.perf_counter() - start) / looks)
    return float(np.median(seconds))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20, help="the campaign's first TRIALS draws (default 20)")
    parser.add_argument("--variant", default="chamfer", help="the campaign's variant to run (default chamfer)")
    parser.add_argument("--campaign", default=CAMPAIGN, help="the campaign file (default insertion_tight.yaml)")
    parser.add_argument("--out", default=os.path.join("out", "bench"), help="folder of bench_tight_trials.json")
    parser.add_argument(
        "--floor", action="store_true", help="also time the station's plant alone (Drake's own cost of a look)"
    )
    parser.add_argument(
        "--no-reuse", action="store_true", help="build a diagram for each trial (the workers reuse the previous one)"
    )
    args = parser.parse_args()
    install_timers()
    campaign = load_campaign(args.campaign, trials=args.trials)
    reuse = None if args.no_reuse else DiagramReuse()
    rows = []
    for trial in range(args.trials):
        SECONDS.clear()
        started = time.perf_counter()
        try:
            overrides = campaign.overrides(trial, args.variant)
            scenario = variant(campaign.base, overrides, warn=False)
            keyed = None if reuse is None else reuse.keyed(reuse_key(args.campaign, (), overrides, scenario))
            with contextlib.redirect_stderr(open(os.devnull, "w")):
                record = run(scenario, progress=False, reuse=keyed)
        except ScenarioError:
            continue  # refused draws cost no run
        wall = time.perf_counter() - started
        parts = split(record, dict(SECONDS))
        rows.append(
            {
                "trial": trial,
                "wall_s": wall,
                "images": int(record.step.size),
                "inserted": record.summary["inserted"],
                **parts,
            }
        )
        print(
            f"trial {trial}: {wall:.2f} s, {record.step.size} images, inserted {record.summary['inserted']}: "
            + ", ".join(f"{k} {v:.2f}" for k, v in parts.items())
        )
    keys = [
        "wall_s",
        "build",
        "render",
        "image_noise",
        "crossing_points",
        "estimator",
        "controller",
        "force_sensing",
        "plant",
        "outcome",
    ]
    medians = {k: float(np.median([r[k] for r in rows])) for k in keys}
    means = {k: float(np.mean([r[k] for r in rows])) for k in keys}
    images = int(np.sum([r["images"] for r in rows]))
    print(f"{len(rows)} runs ({args.variant}), {images} images; mean per run [s]:")
    for k in keys:
        print(
            f"  {k:16s} {means[k]:.3f}   (median {medians[k]:.3f}; "
            f"{1000 * means[k] * len(rows) / images:.1f} ms per image)"
        )
    per_image = {k: means[k] * len(rows) / images for k in keys}
    non_render = sum(per_image[k] for k in keys if k not in ("wall_s", "render"))
    print(f"  all but the render / the render: {non_render / per_image['render']:.2f} (per image, means)")
    result = {
        "variant": args.variant,
        "reuse": reuse is not None,
        "runs": len(rows),
        "images": images,
        "mean_s": means,
        "median_s": medians,
        "per_image_s": per_image,
        "all_but_render_over_render": non_render / per_image["render"],
    }
    if args.floor:
        scenario = variant(campaign.base, campaign.overrides(rows[0]["trial"], args.variant), warn=False)
        floor = plant_floor(scenario)
        print(
            f"  floor: the station's plant alone {1000 * floor:.1f} ms a look "
            f"({floor / per_image['render']:.2f} x the render); the build {1000 * per_image['build']:.1f} ms an image"
        )
        result["plant_alone_per_look_s"] = floor
    write_result(args.out, "bench_tight_trials.json", {**result, "rows": rows})


if __name__ == "__main__":
    main()
