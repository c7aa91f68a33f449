"""The subcommands' bodies (``partial-servo simulate|sweep|analyse|draw|campaign``): each loads
its inputs, runs the computation of its layer and writes its outputs; :mod:`partial_servo.cli`
parses the arguments and maps errors to exit statuses. Every import is made by the command that
needs it (a kinematic ``simulate`` loads neither the analysis, nor the robot cell's modules, nor
Dask, nor matplotlib before it draws)."""

import functools
import json
import logging
import math
import os
import sys

_logger = logging.getLogger("partial_servo")
# The live view's lines (its URL, the wait for a browser, the replay being served): shown under
# -q too, since ``--meshcat`` cannot be used without them.
_live = logging.getLogger("partial_servo.meshcat")
_live.setLevel(logging.INFO)


def draw(args):
    from partial_servo.report import draw as drawing  # defer heavy imports
    from partial_servo.scenario import load_scenario

    drawing.check_draw_paths(args.out, force=args.force)
    for path in drawing.draw(load_scenario(args.scenario, args.overrides), args.out, force=args.force):
        _logger.info("wrote %s", path)


def analyse(args):
    # defer heavy imports
    import numpy as np

    from partial_servo.analysis import study
    from partial_servo.files.output_folders import check_output_folder
    from partial_servo.report.outputs import write_analysis
    from partial_servo.scenario import ScenarioError, load_scenario

    if args.theta is not None and not math.isfinite(args.theta):
        raise ScenarioError(f"--theta must be a finite number (radians); got {args.theta}")
    if args.out:
        check_output_folder(args.out, "analyse", force=args.force)
    if args.basin is not None:
        _basin(args)
        return
    if args.grid is not None or args.span is not None or args.check is not None:
        raise ScenarioError("--grid, --span and --check go with --basin A,B")
    scenario = load_scenario(args.scenario, args.overrides)
    pose = study.parse_pose(args.pose, scenario.task) if args.pose else None
    compare = load_scenario(args.compare) if args.compare else None
    result, region = study.analyse(
        scenario, pose, args.theta, quick=args.quick, compare=compare, progress=not args.quiet
    )
    if args.out:
        write_analysis(result, region, args.out, force=args.force)
    if "fewest_looks" in result:
        fewest = result["fewest_looks"]
        _logger.info(
            "fewest looks: %d looks; linearised (pose, estimate): eig = %s with the estimate, %s with the fallback",
            fewest["looks"],
            np.round(fewest["estimating"]["eig"], 4).tolist(),
            np.round(fewest["fallback"]["eig"], 4).tolist(),
        )
    if "information_floor" in result:
        from partial_servo.analysis.floor import describe

        _logger.info("information floor: %s", describe(result["information_floor"]))
    _logger.info("eig(A) = %s", np.round(result["eig_A"], 6).tolist())
    _logger.info("eig(J_pers pinv(J_weak)) = %s", np.round(result["eig_Jpers_pinvJweak"], 6).tolist())
    for policy, value in result["cycle"]["at_scenario"].items():
        _logger.info("contraction per step, policy %s, lam %g: %.4f", policy, scenario.controller.lam, value)
    if not args.out:
        _logger.info("nothing written: give --out DIR to write analysis.json and the figures")


def _basin(args):
    """``analyse --basin``: the basin map of :mod:`partial_servo.analysis.basin`."""
    from partial_servo.analysis import basin
    from partial_servo.scenario import ScenarioError, load_scenario

    if args.pose or args.compare or args.quick:
        raise ScenarioError("--basin maps the starts itself: give no --pose, --compare or --quick")
    checks = basin.DEFAULT_CHECKS if args.check is None else args.check
    if not 0 <= checks <= 1000:
        raise ScenarioError(f"--check must lie in [0, 1000]; got {checks}")
    grid = basin.parse_grid(args.grid or str(basin.DEFAULT_GRID))
    spans = basin.parse_span(args.span) if args.span else None
    overrides = list(args.overrides) + ([f"camera.theta0={args.theta!r}"] if args.theta is not None else [])
    scenario = load_scenario(args.scenario, overrides)
    indices = basin.parse_coordinates(args.basin, scenario.task)
    result = basin.basin_map(scenario, indices, grid, spans, checks=checks)
    summary = result.summary()
    _logger.info(
        "basin %s: %d starts, %.1f %% converged, looks median %s, max %s; round-off decides %.2f %%; "
        "the diagram agrees on %d of %d",
        ",".join(result.coordinates),
        summary["starts"],
        100 * summary["converged_fraction"],
        summary["looks_median"],
        summary["looks_max"],
        100 * summary["roundoff_sensitive_fraction"],
        summary["diagram_check"]["agree"],
        summary["diagram_check"]["ran"],
    )
    if args.out:
        from partial_servo.report.basin import write_basin

        write_basin(result, args.out, force=args.force)
    else:
        _logger.info("nothing written: give --out DIR to write basin.png, basin.csv and basin.json")


def _inside(path, folder):
    """``path`` relative to ``folder`` when it lies inside it, else None."""
    path, folder = os.path.abspath(path), os.path.abspath(folder)
    if path != folder and os.path.commonpath([path, folder]) == folder:
        return os.path.relpath(path, folder)
    return None


def _write_text(path, text):
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w", encoding="utf-8") as stream:
        stream.write(text)


def simulate(args):
    # The figures' process first: it imports matplotlib while this one imports Drake and simulates.
    from partial_servo.report.figure_writer import FigureProcess

    early = args.out and not args.no_figures and not (args.meshcat or args.record)
    figures = FigureProcess.start() if early else None
    try:
        return _simulate(args, figures)
    finally:
        if figures is not None:
            figures.close()


def _simulate(args, figures):
    # defer heavy imports
    from partial_servo import pipeline
    from partial_servo.files.output_folders import check_output_file, check_output_folder, staged_file, staged_folder
    from partial_servo.report.outputs import summarise, write_run
    from partial_servo.scenario import ScenarioError, kind_of, load_scenario
    from partial_servo.scenario.registry import resolve

    _check_live_options(args)
    if args.out:
        check_output_folder(args.out, "simulate", force=args.force)
    if args.record:
        check_output_file(args.record, "--record")
    for option, path in (("--lcm-log", args.lcm_log), ("--ros2-bag", args.ros2_bag)):
        if path and args.out and _inside(path, args.out) is not None:
            raise ScenarioError(
                f"{option} {path}: give a path outside --out {args.out} (that folder is replaced whole)"
            )
    if args.lcm_log:
        check_output_file(args.lcm_log, "--lcm-log")
    if args.ros2_bag:
        _check_bag_folder(args.ros2_bag)
    scenario = load_scenario(args.scenario, args.overrides + _lcm_overrides(args))
    kind = kind_of(scenario.task)
    if figures is not None and not figures.draws(kind.figures):
        figures.close()  # the cell's figures render with its diagram: drawn here
        figures = None
    if args.meshcat or args.record:
        kind.require_meshcat("--meshcat and --record")
    meshcat = viewer = before_run = None
    if args.meshcat or args.record:
        from partial_servo.report import meshcat as viewer  # Drake's geometry: the cell's alone

        meshcat = viewer.make_meshcat(args.meshcat_host)
        if args.meshcat:
            _live.info("Meshcat: %s", meshcat.web_url())
        if args.meshcat and args.meshcat_wait != "none":
            before_run = functools.partial(viewer.wait_for_browser, meshcat, _live.info)
    progress = sys.stderr.isatty() and not args.quiet
    events = [] if (args.lcm_log or args.ros2_bag) else None
    if scenario.cell.interface == "lcm":
        if args.meshcat:
            raise ScenarioError("--meshcat runs the one Diagram at real time; with cell.interface: lcm use --record")
        record = pipeline.run_over_lcm(
            scenario, meshcat=meshcat, record=meshcat is not None, progress=progress, lcm_events=events
        )
    else:
        record = pipeline.run(
            scenario,
            meshcat=meshcat,
            record=meshcat is not None,
            progress=progress,
            realtime=bool(args.meshcat),
            before_run=before_run,
        )
    if args.lcm_log:
        from partial_servo.cell.recording import write_lcm_log

        with staged_file(args.lcm_log) as temp:
            write_lcm_log(temp, events)
        _logger.info("wrote the LCM log %s (%d messages)", args.lcm_log, len(events))
    if args.ros2_bag:
        _write_bag(args.ros2_bag, events, record)
        _logger.info("wrote the ROS 2 bag %s", args.ros2_bag)
    replay = meshcat.StaticHtml() if args.record else None
    replay_in_out = _inside(args.record, args.out) if args.record and args.out else None
    if args.record and replay_in_out is None:
        with staged_file(args.record) as temp:
            _write_text(temp, replay)
        _logger.info("wrote the Meshcat replay %s", args.record)
    if args.out:
        with staged_folder(args.out, "simulate", force=args.force) as folder:
            summary = write_run(record, folder, stage=False, draw_figures=not args.no_figures, figure_process=figures)
            if replay_in_out is not None:
                _write_text(os.path.join(folder, replay_in_out), replay)
        _logger.info("wrote %s", args.out)
        if replay_in_out is not None:
            _logger.info("wrote the Meshcat replay %s", args.record)
    else:
        summary = summarise(record)
    _logger.info(
        "converged: %s, steps: %d, travel: %.6g, %.2f s simulation",
        summary["converged"],
        summary["steps"],
        summary["travel"],
        summary["wall_time_s"],
    )
    if record.scenario.kind.summary_line:
        _logger.info("%s", resolve(record.scenario.kind.summary_line)(summary))
    if not args.out:
        _logger.info("nothing written: give --out DIR to write summary.json, trajectory.csv and the figures")
    if args.meshcat:
        viewer.serve(meshcat, _live.info, seconds=args.meshcat_serve)


def _lcm_overrides(args, lcm=False):
    """The scenario keys ``--lcm URL``, ``--lcm-log`` and ``--ros2-bag`` set: the LCM seam
    (``cell.interface: lcm``; always with ``lcm``: station, controller) and its bus."""
    keys = []
    if lcm or getattr(args, "lcm", None) or getattr(args, "lcm_log", None) or getattr(args, "ros2_bag", None):
        keys.append("cell.interface=lcm")
    if getattr(args, "lcm", None):
        keys.append(f"cell.lcm_url={json.dumps(args.lcm)}")
    return keys


def _check_bag_folder(path):
    """A ROS 2 bag's folder may be written: absent, or an earlier bag (metadata.yaml and .db3/.mcap files)."""
    from partial_servo.scenario import ScenarioError

    if os.path.isdir(path):
        names = os.listdir(path)
        if "metadata.yaml" not in names or any(not n.endswith((".db3", ".mcap", ".yaml")) for n in names):
            raise ScenarioError(f"--ros2-bag {path}: a folder that is not a ROS 2 bag; it is not replaced")
    elif os.path.exists(path):
        raise ScenarioError(f"--ros2-bag {path}: a file, not a folder")
    parent = os.path.dirname(os.path.realpath(path))
    while not os.path.isdir(parent):
        parent = os.path.dirname(parent)
    if not os.access(parent, os.W_OK):
        raise ScenarioError(f"--ros2-bag {path}: {parent} cannot be written")


def _write_bag(path, events, record):
    """Write ``events`` as a ROS 2 bag at ``path``, whole: into a temporary sibling, then renamed."""
    import shutil
    import tempfile

    from partial_servo.cell.recording import joint_names, write_ros2_bag

    names = joint_names(record.built.cell.models)
    target = os.path.realpath(path)
    parent = os.path.dirname(target)
    os.makedirs(parent, exist_ok=True)
    temp = tempfile.mkdtemp(prefix=f".{os.path.basename(target)}.tmp-", dir=parent)
    try:
        write_ros2_bag(os.path.join(temp, "bag"), events, record.scenario, names)
        if os.path.isdir(target):  # the earlier bag moved aside, the new one renamed in
            os.replace(target, os.path.join(temp, "earlier"))
        os.replace(os.path.join(temp, "bag"), target)
    finally:
        shutil.rmtree(temp, ignore_errors=True)


def replay(args):
    """``partial-servo replay SCENARIO RECORDING --out DIR``: the controller on a recording."""
    from partial_servo.cell.recording import read_lcm_log, read_ros2_bag
    from partial_servo.cell.replay import replay as run_replay
    from partial_servo.files.output_folders import check_output_folder, staged_folder
    from partial_servo.report.replay_outputs import write_replay
    from partial_servo.scenario import ScenarioError, load_scenario

    check_output_folder(args.out, "replay", force=args.force)
    topics = []
    for item in args.topics:
        name, _, topic = item.partition("=")
        if not topic:
            raise ScenarioError(f"--topic {item!r}: give NAME=TOPIC (e.g. image=/camera/image_raw)")
        topics.append(f"cell.ros2_topics.{name}={json.dumps(topic)}")
    scenario = load_scenario(args.scenario, args.overrides + topics + ["cell.interface=lcm"])
    if not scenario.kind.lcm:
        raise ScenarioError(f"replay needs the robot cell (an InsertionCell), not a {scenario.kind.name}")
    if os.path.isdir(args.recording):
        from partial_servo.cell.cell_models import control_plant
        from partial_servo.cell.recording import joint_names

        events = read_ros2_bag(args.recording, scenario, joint_names(control_plant(scenario)[1]))
        source = f"the ROS 2 bag {args.recording}"
    else:
        events = read_lcm_log(args.recording)
        source = f"the LCM log {args.recording}"
    result = run_replay(scenario, events, source, progress=sys.stderr.isatty() and not args.quiet)
    with staged_folder(args.out, "replay", force=args.force) as folder:
        summary = write_replay(result, folder, scenario)
    difference = summary["max_abs_difference"]
    _logger.info(
        "replayed %d images, %d commands (%d compared with the recording's: largest difference %s) in %.2f s; wrote %s",
        summary["images"],
        summary["commands"],
        summary["commands_compared"],
        "n/a" if difference is None else f"{difference:.3g}",
        summary["replay_s"],
        args.out,
    )


def station(args):
    """``partial-servo station SCENARIO [--lcm URL]``: the simulated station alone on LCM."""
    from partial_servo.cell.lockstep import run_station
    from partial_servo.scenario import ScenarioError, load_scenario

    _check_timeout(args.timeout)
    scenario = load_scenario(args.scenario, args.overrides + _lcm_overrides(args, lcm=True))
    if not scenario.kind.lcm:
        raise ScenarioError(f"station needs the robot cell (an InsertionCell), not a {scenario.kind.name}")
    steps, why = run_station(scenario, args.timeout)
    _logger.info("the station stops after %d plant steps: %s", steps, why)


def controller(args):
    """``partial-servo controller SCENARIO [--lcm URL] [--out DIR]``: the controller alone on LCM."""
    from partial_servo.cell.replay import run_controller
    from partial_servo.files.output_folders import check_output_folder, staged_folder
    from partial_servo.report.replay_outputs import write_replay
    from partial_servo.scenario import ScenarioError, load_scenario

    _check_timeout(args.timeout)
    if args.out:
        check_output_folder(args.out, "controller", force=args.force)
    scenario = load_scenario(args.scenario, args.overrides + _lcm_overrides(args, lcm=True))
    if not scenario.kind.lcm:
        raise ScenarioError(f"controller needs the robot cell (an InsertionCell), not a {scenario.kind.name}")
    result, why = run_controller(scenario, args.timeout)
    _logger.info("the controller stops after %d commands: %s", len(result.t), why)
    if args.out:
        with staged_folder(args.out, "controller", force=args.force) as folder:
            write_replay(result, folder, scenario)
        _logger.info("wrote %s", args.out)


def _check_timeout(value):
    from partial_servo.scenario import ScenarioError

    if not (math.isfinite(value) and value > 0):
        raise ScenarioError(f"--timeout must be a positive number of seconds; got {value}")


def _check_live_options(args):
    """``--meshcat-wait`` and ``--meshcat-serve``: with ``--meshcat``; SECONDS finite and >= 0."""
    from partial_servo.scenario import ScenarioError

    given = [name for name in ("meshcat_wait", "meshcat_serve") if getattr(args, name) is not None]
    if given and not args.meshcat:
        options = " and ".join("--" + name.replace("_", "-") for name in given)
        raise ScenarioError(f"{options} go{'es' if len(given) == 1 else ''} with --meshcat (the live view)")
    seconds = args.meshcat_serve
    if seconds is not None and not (math.isfinite(seconds) and seconds >= 0):
        raise ScenarioError(f"--meshcat-serve must be a finite number of seconds >= 0; got {seconds}")


def sweep(args):
    # defer heavy imports
    from partial_servo.campaign import sweep
    from partial_servo.files.output_folders import check_output_folder
    from partial_servo.report.outputs import write_sweep

    values = sweep.parse_values(args.values)
    if args.out:
        check_output_folder(args.out, "sweep", force=args.force)
    warnings = sweep.SweepWarnings()  # each scenario warning once per sweep (fig5.png draws its runs)
    records = sweep.run_sweep(
        args.scenario, args.param, values, args.overrides, progress=not args.quiet, warnings=warnings
    )
    rows = None
    if args.param == sweep.FIG5_PARAM and not args.no_fig5:
        rows = [records[index] for index in sweep.fig5_rows(values)]
    for value, record in zip(values, records):
        _logger.info(
            "%s = %g: steps %d, travel %.4g, converged %s",
            args.param,
            value,
            record.steps,
            record.travel,
            record.converged,
        )
    if args.out:
        write_sweep(args.param, values, records, args.out, rows, force=args.force)
    else:
        _logger.info("nothing written: give --out DIR to write sweep.csv and the figures")


def campaign(args):
    # defer heavy imports
    from partial_servo.campaign import load_campaign
    from partial_servo.campaign.runner import run_campaign
    from partial_servo.files.output_folders import check_output_folder
    from partial_servo.report.campaign_report import write_campaign_report
    from partial_servo.scenario import ScenarioError

    if args.workers is not None and not 1 <= args.workers <= 1024:
        raise ScenarioError(f"--workers must lie in [1, 1024]; got {args.workers}")
    if args.scheduler and args.workers is not None:
        raise ScenarioError("--workers applies to the local cluster; with --scheduler the cluster has its own")
    if args.scheduler and args.dashboard:
        raise ScenarioError("--dashboard applies to the local cluster; a remote scheduler serves its own")
    tls = (args.tls_ca, args.tls_cert, args.tls_key)
    if any(tls) and not args.scheduler:
        raise ScenarioError(
            "--tls-ca, --tls-cert and --tls-key apply to --scheduler tls://...; the local cluster is on 127.0.0.1"
        )
    security = None
    if args.scheduler:
        from partial_servo.campaign.security import client_security

        security = client_security(args.scheduler, *tls)
    if not (os.path.isdir(args.out) and os.listdir(args.out)):  # else the runner checks it is this campaign's
        check_output_folder(args.out, "campaign")
    campaign = load_campaign(args.campaign, trials=args.trials)
    counts = run_campaign(
        campaign,
        args.out,
        scheduler=args.scheduler,
        workers=args.workers,
        dashboard=args.dashboard,
        progress=not args.quiet,
        security=security,
    )
    report = write_campaign_report(campaign, args.out)
    _logger.info("%d runs made, %d found finished, of %d", counts["ran"], counts["skipped"], counts["total"])
    for name, stats in report["variants"].items():
        rate = "-" if stats["success_rate"] is None else f"{100 * stats['success_rate']:.1f} %"
        looks = stats["looks"]["median"] if stats["looks"] else float("nan")
        _logger.info(
            "%s: %d / %d converged (%s), median looks %g, %d crashes, %d refused",
            name,
            stats["successes"],
            stats["trials"],
            rate,
            looks,
            stats["crashes"],
            stats["refusals"],
        )
    _logger.info("wrote %s (report.md, report.json, results.csv)", args.out)
