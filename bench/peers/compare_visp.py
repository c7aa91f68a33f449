"""Compare the project's IBVS runs with ViSP's (the peer built by bench/peers/build.sh):
iteration counts, first velocities and whole velocity trajectories per interaction choice, the
two-point variant, ViSP's adaptive gain (vpAdaptiveGain(4, 0.4, 30), each interaction), the
smooth start (continuous sequencing, mu = 4) and the velocity limit (0.1 m/s, 0.2 rad/s). Never
run by the test suite (it needs ViSP); docs/IBVS.md records its
output.

    sh bench/peers/build.sh && .venv/bin/python bench/peers/compare_visp.py [--out out/visp]

Prints one line per case and writes OUT/compare_visp.json and the peer's trajectories.
"""

import argparse
import csv
import json
import os
import subprocess
import sys

import numpy as np

from partial_servo.maths.ibvs import VELOCITY_LABELS
from partial_servo.pipeline import run
from partial_servo.scenario import load_scenario

HERE = os.path.dirname(os.path.abspath(__file__))
PEER = os.path.join(HERE, "build", "ibvs_4pts_visp")
DIAGRAMS = os.path.join(HERE, "..", "..", "diagrams")
ADAPTIVE = (
    ["--adaptive", "4,0.4,30"],
    [
        "controller.gain=adaptive",
        "controller.gain_at_zero=4",
        "controller.gain_at_infinity=0.4",
        "controller.slope_at_zero=30",
    ],
)
SMOOTH = (["--continuous", "4"], ["task.smooth_start=true", "task.smooth_start_rate=4"])
LIMIT = (["--max-velocity", "0.1,0.2"], ["task.max_linear_velocity=0.1", "task.max_angular_velocity=0.2"])
# (variant, interaction, points, the peer's options, the scenario's overrides)
CASES = [("constant", choice, points, [], []) for points in (4, 2) for choice in ("current", "desired", "mean")]
CASES += [("adaptive", choice, 4, *ADAPTIVE) for choice in ("current", "desired", "mean")]
CASES += [
    ("smooth_start", "current", 4, *SMOOTH),
    ("velocity_limit", "current", 4, *LIMIT),
    ("adaptive+smooth_start", "current", 4, ADAPTIVE[0] + SMOOTH[0], ADAPTIVE[1] + SMOOTH[1]),
    (
        "adaptive+smooth_start+limit",
        "current",
        4,
        ADAPTIVE[0] + SMOOTH[0] + ["--max-velocity", "0.05,0.3"],
        ADAPTIVE[1] + SMOOTH[1] + ["task.max_linear_velocity=0.05", "task.max_angular_velocity=0.3"],
    ),
]


def peer(choice, points, trajectory, options=()):
    """ViSP's run: (its JSON summary, its per-step [err_norm, vx..wz] (n, 7)). The summary is the
    last line of its output (ViSP's simulator prints each saturation before it)."""
    output = subprocess.run(
        [PEER, "--interaction", choice, "--points", str(points), "--trajectory", trajectory, *options],
        capture_output=True,
        text=True,
        check=True,
    )
    with open(trajectory, encoding="utf-8") as stream:
        rows = [[float(row[key]) for key in ("err_norm",) + VELOCITY_LABELS] for row in csv.DictReader(stream)]
    return json.loads(output.stdout.strip().splitlines()[-1]), np.array(rows)


def ours(choice, points, overrides=()):
    """The project's run through the pipeline: (record, per-step [err_norm, vx..wz] (n, 7))."""
    name = "ibvs_4points.yaml" if points == 4 else "ibvs_2points.yaml"
    record = run(load_scenario(os.path.join(DIAGRAMS, name), [f"task.interaction={choice}", *overrides]))
    rows = np.stack([record.extra["err_norm"]] + [record.extra[label] for label in VELOCITY_LABELS], axis=1)
    return record, rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", default="out/visp", help="folder for compare_visp.json and ViSP's trajectories (default out/visp)"
    )
    args = parser.parse_args()
    if not os.path.exists(PEER):
        sys.exit(f"compare_visp.py: {PEER} is not built (sh bench/peers/build.sh; needs libvisp-dev)")
    os.makedirs(args.out, exist_ok=True)
    results = []
    for name, choice, points, options, overrides in CASES:
        suffix = "" if name == "constant" else "_" + name.replace("+", "_")
        trajectory = os.path.join(args.out, f"visp_{choice}_{points}points{suffix}.csv")
        visp, visp_rows = peer(choice, points, trajectory, options)
        record, rows = ours(choice, points, overrides)
        same_length = rows.shape == visp_rows.shape
        difference = np.abs(rows - visp_rows) if same_length else None
        result = {
            "variant": name,
            "interaction": choice,
            "points": points,
            "visp_version": visp["visp_version"],
            "steps_visp": visp["steps"],
            "steps_partial_servo": record.steps,
            "first_velocity_visp": visp["first_velocity"],
            "first_velocity_partial_servo": rows[0, 1:].tolist(),
            "first_velocity_max_abs_difference": float(np.max(np.abs(rows[0, 1:] - visp_rows[0, 1:]))),
            "velocity_max_abs_difference": float(np.max(difference[:, 1:])) if same_length else None,
            "error_norm_max_abs_difference": float(np.max(difference[:, 0])) if same_length else None,
            "final_translation_error_m": [visp["final_translation_error_m"], float(record.errors()["translation"][-1])],
            "final_rotation_error_rad": [visp["final_rotation_error_rad"], float(record.errors()["rotation"][-1])],
        }
        results.append(result)
        print(
            f"{name:22s} {choice:8s} {points} points: steps ViSP {visp['steps']}, partial-servo {record.steps}; "
            f"first velocity max |diff| {result['first_velocity_max_abs_difference']:.1e}; whole run max |dV| "
            f"{result['velocity_max_abs_difference'] if same_length else float('nan'):.1e}"
        )
    with open(os.path.join(args.out, "compare_visp.json"), "w", encoding="utf-8") as stream:
        json.dump(results, stream, indent=2)


if __name__ == "__main__":
    main()
