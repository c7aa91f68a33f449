"""Command line: ``partial-servo simulate|sweep|analyse|draw SCENARIO [options]``.

Every task runs through the one pipeline (:func:`partial_servo.pipeline.run`) and the one
writer (:func:`partial_servo.report.outputs.write_run`). A bad scenario, override or option is
one line ``partial-servo: error: ...`` on stderr and exit status 2.
"""

import argparse
import logging
import os
import sys

import numpy as np

from partial_servo.analysis.appendix_a import AppendixAError
from partial_servo.analysis.linearization import LinearizationError
from partial_servo.report.meshcat import DEFAULT_HOST, make_meshcat
from partial_servo.scenario import InsertionCell, ScenarioError, load_scenario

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
                         help="override a scenario key by its dotted path (controller.lam=0.2; VALUE "
                              "is YAML); repeatable")
        sub.add_argument("--out", help="output folder")

    simulate = commands.add_parser("simulate", help="simulate one scenario, write summary, "
                                   "trajectory and figures")
    common(simulate)
    simulate.add_argument("--meshcat", action="store_true",
                          help="robot cell: watch live in Meshcat (real time; prints the URL)")
    simulate.add_argument("--meshcat-host", default=DEFAULT_HOST,
                          help=f"interface Meshcat binds to (default {DEFAULT_HOST} only)")
    simulate.add_argument("--record", metavar="HTML", help="robot cell: write a self-contained "
                          "Meshcat replay to this file")
    sweep = commands.add_parser("sweep", help="run a scenario over values of one key (seed Fig. 4)")
    common(sweep)
    sweep.add_argument("--param", required=True, help="the dotted path of the key to sweep, "
                       "e.g. controller.lam")
    sweep.add_argument("--values", required=True, help="comma list or start:stop:step")
    sweep.add_argument("--no-fig5", action="store_true", help="skip the Fig. 5 rows (lam sweeps)")
    analyse = commands.add_parser("analyse", help="stability analysis by linearisation "
                                  "(analysis.json and figures)")
    common(analyse)
    analyse.add_argument("--pose", help="pose error P, comma-separated (default: the goal)")
    analyse.add_argument("--theta", type=float, help="camera angle [rad] (default: camera.theta0)")
    analyse.add_argument("--quick", action="store_true", help="coarser grids, fewer steps")
    analyse.add_argument("--compare", metavar="SCENARIO", help="also draw this scenario's camera-cycle "
                         "contraction in cycle_lambda.png (e.g. the 2-D task beside the 3-D one)")
    drawing = commands.add_parser("draw", help="draw the scenario's Drake diagram (Graphviz)")
    drawing.add_argument("scenario", help="scenario YAML file")
    drawing.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    drawing.add_argument("--out", required=True, help="picture: .svg, .png or .dot")
    return parser


def _use_agg():
    """Figures go to files: the non-interactive backend, chosen before any report module (and
    with it pyplot) is imported."""
    import matplotlib

    matplotlib.use("Agg")


def _draw(args):
    from partial_servo.report.draw import draw  # defer heavy imports

    for path in draw(load_scenario(args.scenario, args.overrides), args.out):
        _logger.info("wrote %s", path)
    return 0


def _analyse(args):
    _use_agg()
    # defer heavy imports
    from partial_servo.analysis.study import analyse, parse_pose
    from partial_servo.report.outputs import write_analysis

    scenario = load_scenario(args.scenario, args.overrides)
    pose = parse_pose(args.pose, scenario.task) if args.pose else None
    compare = load_scenario(args.compare) if args.compare else None
    result, region = analyse(scenario, pose, args.theta, quick=args.quick, compare=compare)
    if args.out:
        write_analysis(result, region, args.out)
    if "fewest_looks" in result:
        study = result["fewest_looks"]
        _logger.info("fewest looks: %d looks; linearised (pose, estimate): eig = %s with the estimate, %s with "
                     "the fallback", study["looks"], np.round(study["estimating"]["eig"], 4).tolist(),
                     np.round(study["fallback"]["eig"], 4).tolist())
    _logger.info("eig(A) = %s", np.round(result["eig_A"], 6).tolist())
    _logger.info("eig(J_pers pinv(J_weak)) = %s", np.round(result["eig_Jpers_pinvJweak"], 6).tolist())
    for policy, value in result["cycle"]["at_scenario"].items():
        _logger.info("contraction per step, policy %s, lam %g: %.4f", policy, scenario.controller.lam, value)
    return 0


def _simulate(args):
    _use_agg()
    # defer heavy imports
    from partial_servo.pipeline import run
    from partial_servo.report.outputs import summarise, write_run

    scenario = load_scenario(args.scenario, args.overrides)
    cell = isinstance(scenario.task, InsertionCell)
    if (args.meshcat or args.record) and not cell:
        raise ScenarioError("--meshcat and --record need the robot cell (a task: !InsertionCell scenario)")
    meshcat = None
    if args.meshcat or args.record:
        meshcat = make_meshcat(args.meshcat_host)
        if args.meshcat:
            _logger.info("Meshcat: %s", meshcat.web_url())
    if args.record:
        os.makedirs(os.path.dirname(os.path.abspath(args.record)), exist_ok=True)
    record = run(scenario, meshcat=meshcat, record_html=args.record, progress=sys.stderr.isatty(),
                 realtime=bool(args.meshcat))
    if args.record:
        with open(args.record, "w", encoding="utf-8") as stream:
            stream.write(meshcat.StaticHtml())
        _logger.info("wrote the Meshcat replay %s", args.record)
    summary = write_run(record, args.out) if args.out else summarise(record)
    _logger.info("converged: %s, steps: %d, travel: %.6g, %.2f s simulation", summary["converged"],
                 summary["steps"], summary["travel"], summary["wall_time_s"])
    if "inserted" in summary:
        _logger.info("inserted: %s (insertion started at step %s), depth %.1f mm, max axis offset %.2f mm "
                     "(clearance %.1f mm), %d renders, real-time factor %.1f", summary["inserted"],
                     summary["insertion_step"], summary["insertion_depth_mm"], summary["max_axis_offset_mm"],
                     summary["clearance_mm"], summary["renders"], summary["real_time_factor"])
    elif "final_position_error_m" in summary:
        _logger.info("final position error %.3g mm, angle error %.3g deg",
                     1000 * summary["final_position_error_m"], summary["final_angle_error_deg"])
    if args.meshcat and sys.stdin.isatty():
        input("Meshcat is still serving the scene; press Enter to quit. ")
    return 0


def _sweep(args):
    _use_agg()
    # defer heavy imports
    from partial_servo.report.outputs import write_sweep
    from partial_servo.sweep import FIG5_PARAM, parse_values, run_fig5_rows, run_sweep

    values = parse_values(args.values)
    records = run_sweep(args.scenario, args.param, values, args.overrides)
    rows = None
    if args.param == FIG5_PARAM and not args.no_fig5:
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
