"""Command line: ``partial-servo simulate|sweep SCENARIO [options]``."""

import argparse
import logging
import sys

import numpy as np

from partial_servo.analysis.appendix_a import AppendixAError
from partial_servo.analysis.linearization import LinearizationError
from partial_servo.scenario import ScenarioError, load_scenario

_logger = logging.getLogger("partial_servo")


def _parser():
    parser = argparse.ArgumentParser(
        prog="partial-servo",
        description="Visual servoing with partial visual information (Kinoshita & Lindenbaum).")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    commands = parser.add_subparsers(dest="command", required=True)

    def common(sub):
        sub.add_argument("scenario", help="scenario YAML file (diagrams/*.yaml)")
        sub.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                         help="override a scenario key (VALUE is YAML; dotted keys for nested ones); "
                              "repeatable")
        sub.add_argument("--out", help="output folder")

    simulate = commands.add_parser("simulate", help="simulate one scenario, write summary, "
                                   "trajectory and figures")
    common(simulate)
    simulate.add_argument("--meshcat", action="store_true",
                          help="robot cell: watch live in Meshcat (real time; prints the URL)")
    simulate.add_argument("--meshcat-host", default="localhost",
                          help="interface Meshcat binds to (default localhost only)")
    simulate.add_argument("--record", metavar="HTML", help="robot cell: write a self-contained "
                          "Meshcat replay to this file")
    sweep = commands.add_parser("sweep", help="run a scenario over values of one key (seed Fig. 4)")
    common(sweep)
    sweep.add_argument("--param", required=True, help="the key to sweep, e.g. lam")
    sweep.add_argument("--values", required=True, help="comma list or start:stop:step")
    sweep.add_argument("--no-fig5", action="store_true", help="skip the Fig. 5 rows (lam sweeps)")
    analyse = commands.add_parser("analyse", help="stability analysis by linearisation "
                                  "(analysis.json and figures)")
    common(analyse)
    analyse.add_argument("--pose", help="pose error P, comma-separated (default: the goal)")
    analyse.add_argument("--theta", type=float, help="camera angle [rad] (default: theta0)")
    analyse.add_argument("--quick", action="store_true", help="coarser grids, fewer steps")
    analyse.add_argument("--compare", metavar="SCENARIO", help="also draw this scenario's camera-cycle "
                         "contraction in cycle_lambda.png (e.g. the 2-D task beside the 3-D one)")
    drawing = commands.add_parser("draw", help="draw the scenario's Drake diagram (Graphviz)")
    drawing.add_argument("scenario", help="scenario YAML file")
    drawing.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    drawing.add_argument("--out", required=True, help="picture: .svg, .png or .dot")
    return parser


def _draw(args):
    from partial_servo.draw import draw

    for path in draw(load_scenario(args.scenario, args.overrides), args.out):
        _logger.info("wrote %s", path)
    return 0


def _analyse(args):
    from partial_servo.analysis.report import analyse, parse_pose

    scenario = load_scenario(args.scenario, args.overrides)
    pose = parse_pose(args.pose, scenario.task) if args.pose else None
    compare = load_scenario(args.compare) if args.compare else None
    result = analyse(scenario, pose, args.theta, args.out, quick=args.quick, compare=compare)
    _logger.info("eig(A) = %s", np.round(result["eig_A"], 6).tolist())
    _logger.info("eig(J_pers pinv(J_weak)) = %s", np.round(result["eig_Jpers_pinvJweak"], 6).tolist())
    for policy, value in result["cycle"]["at_scenario"].items():
        _logger.info("contraction per step, policy %s, lam %g: %.4f", policy, scenario.lam, value)
    return 0


def _simulate(args):
    from partial_servo.outputs import summarise, write_run
    from partial_servo.simulation import run_scenario

    scenario = load_scenario(args.scenario, args.overrides)
    if scenario.task == "rod_insertion":
        return _simulate_cell(scenario, args)
    if args.meshcat or args.record:
        raise ScenarioError("--meshcat and --record need the robot cell (task rod_insertion)")
    record = run_scenario(scenario)
    summary = write_run(record, args.out) if args.out else summarise(record)
    _logger.info("converged: %s, steps: %d, travel: %.6g", summary["converged"], summary["steps"],
                 summary["travel"])
    if scenario.task == "rod_3d":
        _logger.info("final position error %.3g mm, angle error %.3g deg",
                     1000 * summary["final_position_error_m"], summary["final_angle_error_deg"])
    return 0


def _simulate_cell(scenario, args):
    import os

    from partial_servo.cell_diagram import run_insertion
    from partial_servo.cell_outputs import write_insertion

    meshcat = None
    if args.meshcat or args.record:
        from pydrake.geometry import Meshcat, MeshcatParams
        meshcat = Meshcat(MeshcatParams(host=args.meshcat_host))
        if args.meshcat:
            _logger.info("Meshcat: %s", meshcat.web_url())
    if args.record:
        folder = os.path.dirname(os.path.abspath(args.record))
        os.makedirs(folder, exist_ok=True)
    record, built = run_insertion(scenario, meshcat=meshcat, record_html=args.record,
                                  realtime=bool(args.meshcat))
    summary = write_insertion(record, built, args.out) if args.out else record.summary
    _logger.info("inserted: %s at step %d (insertion started at step %s), depth %.1f mm, angle %.2f deg, "
                 "max axis offset %.2f mm (clearance %.1f mm), %d renders, %.1f s wall",
                 summary["inserted"], summary["steps"], summary["insertion_step"], summary["insertion_depth_mm"],
                 summary["final_angle_error_deg"], summary["max_axis_offset_mm"], summary["clearance_mm"],
                 summary["renders"], summary["wall_time_s"])
    if args.record:
        _logger.info("wrote the Meshcat replay %s", args.record)
    if args.meshcat and sys.stdin.isatty():
        input("Meshcat is still serving the scene; press Enter to quit. ")
    return 0


def _sweep(args):
    from partial_servo.outputs import write_sweep
    from partial_servo.sweep import parse_values, run_fig5_rows, run_sweep

    values = parse_values(args.values)
    records = run_sweep(args.scenario, args.param, values, args.overrides)
    rows = None
    if args.param == "lam" and not args.no_fig5:
        rows = run_fig5_rows(args.scenario, args.overrides)
    for value, record in zip(values, records):
        _logger.info("%s = %g: steps %d, travel %.4g, converged %s", args.param, value, record.steps,
                     record.travel, record.converged)
    if args.out:
        write_sweep(args.param, values, records, args.out, rows)
    return 0


def main(argv=None):
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return {"simulate": _simulate, "sweep": _sweep, "analyse": _analyse, "draw": _draw}[args.command](args)
    except (ScenarioError, LinearizationError, AppendixAError) as error:
        print(f"partial-servo: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
