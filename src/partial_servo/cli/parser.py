"""The command line's options: the ``argparse`` parser of every subcommand, its examples and
its help texts (:mod:`partial_servo.cli` runs them)."""

import argparse
import re

# Matches DEFAULT_HOST of partial_servo.report.meshcat (not imported here: it loads Drake).
_MESHCAT_HOST = "localhost"

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130

# simulate --meshcat-wait: what starts the live run (partial_servo.report.meshcat.wait_for_browser).
MESHCAT_WAIT = ("browser", "none")

EXAMPLES = {
    "keys": [
        "partial-servo keys diagrams/rod_3d.yaml",
        "partial-servo keys diagrams/rod_3d.yaml --set controller.lam=0.2",
    ],
    "simulate": [
        "partial-servo simulate diagrams/rod_3d.yaml --out out/rod_3d",
        "partial-servo simulate diagrams/point_2d.yaml --set controller.lam=0.2 --set 'task.p0=[3, -2]'",
    ],
    "sweep": [
        "partial-servo sweep diagrams/point_2d.yaml --param controller.lam --values 0.05:0.95:0.05 --out out/fig4"
    ],
    "analyse": ["partial-servo analyse diagrams/rod_3d.yaml --pose -0.04,0.03,0.05,-0.2,0.15 --theta 0.3 --out out/a1"],
    "draw": ["partial-servo draw diagrams/rod_3d.yaml --out diagrams/rod_3d.svg"],
    "replay": [
        "partial-servo simulate diagrams/rod_insertion.yaml --lcm-log out/run.lcmlog --ros2-bag out/run_bag",
        "partial-servo replay diagrams/rod_insertion.yaml out/run.lcmlog --out out/replay",
        "partial-servo replay diagrams/rod_insertion.yaml out/run_bag --out out/replay_bag",
    ],
    "station": ["partial-servo station diagrams/rod_insertion.yaml --lcm 'udpm://239.255.76.67:7667?ttl=0'"],
    "controller": [
        "partial-servo controller diagrams/rod_insertion.yaml --lcm 'udpm://239.255.76.67:7667?ttl=0' --out out/c"
    ],
    "campaign": [
        "partial-servo campaign diagrams/campaigns/rod_3d_policies.yaml --trials 50 --out out/quick",
        "partial-servo campaign diagrams/campaigns/insertion.yaml --out out/cells --scheduler tls://HOST:8786 "
        "--tls-ca ca.pem --tls-cert member.pem --tls-key member.key",
    ],
}

POSE_ORDER = """pose order (--pose and task.p0): --pose X,Y,Z,dalpha,dbeta for the rod, X,Z for the point
(the stereo pair and the robot cell use the rod's); the IBVS task's task.p0: tx,ty,tz,tux,tuy,tuz
(the camera's translation [m], then its rotation as theta-u [rad])."""

EXIT_STATUS = """exit status: 0 done; 2 a bad scenario, option, recording or output path; 1 an output
could not be written, a campaign's cluster stalled, or a station or controller alone heard nobody;
130 interrupted (Ctrl-C). An output folder is replaced
whole when the run completes, and only if it holds nothing but an earlier run of the same command
(its manifest.json lists every file); --force lets another command's folder be replaced."""


def _epilog(*commands):
    lines = [line for command in commands for line in EXAMPLES[command]]
    return "examples:\n" + "".join(f"  {line}\n" for line in lines) + f"\n{POSE_ORDER}\n\n{EXIT_STATUS}\n"


# Options whose value may be a negative number or a list of them ("-0.2,0,0.2", "-1:1:0.5"),
# which argparse would otherwise take for an option.
_NUMERIC_OPTIONS = ("--pose", "--values", "--theta", "--span")
_NUMBERS = re.compile(r"-(?:\.?\d|inf|nan)[0-9a-zA-Z.+\-,:]*", re.IGNORECASE)


class _UsageError(Exception):
    """argparse's error, turned into the one-line message and exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise _UsageError(f"{message} (see {self.prog} --help)")


def _verbosity(parser, top_level):
    """-v/--verbose and -q/--quiet, before or after the subcommand."""
    default = {} if top_level else {"default": argparse.SUPPRESS}
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        help="also log debug messages",
        **({"default": False} if top_level else default),
    )
    group.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        help="log warnings and errors only",
        **({"default": False} if top_level else default),
    )
    parser.add_argument(
        "--plugin",
        dest="plugin" if top_level else "plugin_after",
        action="append",
        metavar="MODULE",
        help="import this Python module first: it registers its tasks, controllers and camera policies "
        "(docs/YOUR_OWN_CONTROLLER.md); repeatable; campaign workers import it too",
        **({"default": []} if top_level else default),
    )


def _parser():
    import partial_servo

    parser = _Parser(
        prog="partial-servo",
        epilog=_epilog(*EXAMPLES),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Visual servoing with partial visual information (Kinoshita & Lindenbaum).",
    )
    version = f"partial-servo {partial_servo.__version__}"
    parser.add_argument("--version", action="version", version=version)
    _verbosity(parser, top_level=True)
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def overrides(sub):
        sub.add_argument(
            "--set",
            dest="overrides",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help="override a scenario key by its dotted path (controller.lam=0.2; VALUE is YAML); repeatable",
        )

    def command(name, help_text):
        sub = commands.add_parser(
            name,
            help=help_text,
            description=help_text,
            epilog=_epilog(name),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        _verbosity(sub, top_level=False)
        sub.add_argument("--version", action="version", version=version, help="show the version and exit")
        return sub

    def lcm_option(sub):
        sub.add_argument(
            "--lcm",
            metavar="URL",
            help="robot cell: the LCM bus (cell.lcm_url: memq:// in this process, udpm://239.255.76.67:7667?ttl=0 "
            "on a lab network; simulate mirrors its messages onto it); sets cell.interface: lcm",
        )

    def common(sub, out_help):
        sub.add_argument("scenario", help="scenario YAML file (diagrams/*.yaml)")
        overrides(sub)
        sub.add_argument("--out", metavar="DIR", help=out_help)
        sub.add_argument(
            "--force",
            action="store_true",
            help="let --out replace a folder of another "
            "partial-servo command (a sweep's given to simulate); a folder holding files "
            "partial-servo did not write is never replaced",
        )

    keys = command("keys", "list the --set paths a scenario accepts: its values, defaults, units and ranges")
    keys.add_argument(
        "scenario", nargs="?", help="scenario YAML file (diagrams/*.yaml); without it, every kind of task's keys"
    )
    overrides(keys)

    simulate = command("simulate", "simulate one scenario, write summary, trajectory and figures")
    common(
        simulate,
        "output folder: summary.json, trajectory.csv, the figures and manifest.json "
        "(without it nothing is written); an earlier simulate's folder is replaced whole",
    )
    simulate.add_argument(
        "--meshcat",
        action="store_true",
        help="robot cell: watch live in Meshcat: prints the URL, waits for a browser (--meshcat-wait), "
        "runs at real time while recording, then serves the replay (with its controls) until Ctrl-C "
        "(exit status 130) or --meshcat-serve SECONDS",
    )
    simulate.add_argument(
        "--meshcat-host", default=_MESHCAT_HOST, help=f"interface Meshcat binds to (default {_MESHCAT_HOST} only)"
    )
    simulate.add_argument(
        "--meshcat-wait",
        choices=MESHCAT_WAIT,
        help="with --meshcat: 'browser' (default) starts the run once a browser has connected to the URL, "
        "or Enter is pressed where stdin is a terminal (otherwise only a browser, or Ctrl-C, ends the "
        "wait); 'none' starts at once (scripts)",
    )
    simulate.add_argument(
        "--meshcat-serve",
        type=float,
        metavar="SECONDS",
        help="with --meshcat: after the run, serve the replay this long, then exit 0 (default: until Ctrl-C)",
    )
    simulate.add_argument(
        "--record", metavar="HTML", help="robot cell: write a self-contained Meshcat replay to this file"
    )
    lcm_option(simulate)
    simulate.add_argument(
        "--lcm-log",
        metavar="FILE",
        help="robot cell: run over the LCM seam (cell.interface: lcm) and record every channel as an LCM log "
        "(lcm-logplayer, lcm-spy and partial-servo replay read it)",
    )
    simulate.add_argument(
        "--ros2-bag",
        metavar="DIR",
        help="robot cell: run over the LCM seam and write its messages as a ROS 2 bag (sqlite3), on the topics "
        "of cell.ros2_topics (partial-servo replay reads it)",
    )
    simulate.add_argument(
        "--no-figures",
        action="store_true",
        help="with --out: write summary.json and "
        "trajectory.csv only (no figure: the figures take most of a kinematic run's time)",
    )
    sweep = command("sweep", "run a scenario over values of one key (paper Fig. 4)")
    common(sweep, "output folder: sweep.csv, fig4.png and (lam sweeps) fig5.png")
    sweep.add_argument("--param", required=True, help="the dotted path of the key to sweep, e.g. controller.lam")
    sweep.add_argument(
        "--values", required=True, help="comma list or start:stop:step (negative numbers allowed; at most 10000 values)"
    )
    sweep.add_argument("--no-fig5", action="store_true", help="skip the Fig. 5 rows (lam sweeps)")
    analyse = command("analyse", "stability analysis by linearisation (analysis.json and figures)")
    common(analyse, "output folder: analysis.json and the analysis figures")
    analyse.add_argument(
        "--pose",
        help="pose error P, comma-separated: X,Y,Z,dalpha,dbeta for the rod, X,Z for the point (default: the goal)",
    )
    analyse.add_argument("--theta", type=float, help="camera angle [rad] (default: camera.theta0)")
    analyse.add_argument("--quick", action="store_true", help="coarser grids, fewer steps")
    analyse.add_argument(
        "--compare",
        metavar="SCENARIO",
        help="also draw this scenario's camera-cycle "
        "contraction in cycle_lambda.png (e.g. the 2-D task beside the 3-D one)",
    )
    analyse.add_argument(
        "--basin",
        metavar="A,B",
        help="instead, the convergence-basin map over two pose coordinates (e.g. X,Z): looks to converge "
        "from a grid of starts (basin.png, basin.csv, basin.json)",
    )
    analyse.add_argument("--grid", metavar="N|NxM", help="basin: grid points per axis (default 1000)")
    analyse.add_argument(
        "--span", metavar="LOW:HIGH,LOW:HIGH", help="basin: the two coordinates' ranges (default +-2 |task.p0|)"
    )
    analyse.add_argument(
        "--check", type=int, metavar="N", help="basin: grid points also run with the diagram (default 12)"
    )
    campaign = command(
        "campaign",
        "Monte Carlo campaign over scenario distributions on Dask (resumable; "
        "results.csv, report.md, report.json, figures)",
    )
    campaign.add_argument("campaign", help="campaign YAML file (diagrams/campaigns/*.yaml)")
    campaign.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="campaign folder: results.csv (appended as trials finish), campaign.json, "
        "report.md, report.json and the figures; rerun on it to resume",
    )
    campaign.add_argument(
        "--trials",
        type=int,
        help="the number of trials (overrides the file's; a larger "
        "one on a finished folder adds trials with the same draws)",
    )
    campaign.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    campaign.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a running Dask scheduler instead of a local cluster: tls://HOST:8786 (the cluster's certificates: "
        "--tls-* or Dask's configuration) or tcp://HOST:8786 (anyone who reaches it can run code: warned)",
    )
    for option, what in (
        ("--tls-ca", "the cluster's certificate authority (PEM)"),
        ("--tls-cert", "this client's certificate, signed by it (PEM)"),
        ("--tls-key", "this client's private key (PEM)"),
    ):
        campaign.add_argument(option, metavar="FILE", help=f"with --scheduler tls://...: {what}")
    campaign.add_argument(
        "--dashboard",
        action="store_true",
        help="the local cluster's Dask dashboard on 127.0.0.1:8787 (default off; needs "
        "bokeh: pip install 'bokeh>=3.1')",
    )
    replay = command("replay", "run the cell's controller on a recording's sensor messages, open loop")
    replay.add_argument("scenario", help="the scenario the recording was made with (diagrams/*.yaml)")
    replay.add_argument("recording", help="an LCM log (simulate --lcm-log) or a ROS 2 bag folder (--ros2-bag)")
    overrides(replay)
    replay.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="output folder: replay.csv (replayed and recorded commands, image errors; the estimate and covariance "
        "where the estimating controller runs), "
        "replay.png and replay.json",
    )
    replay.add_argument("--force", action="store_true", help="let --out replace a folder of another command")
    replay.add_argument(
        "--topic",
        dest="topics",
        action="append",
        default=[],
        metavar="NAME=TOPIC",
        help="a ROS 2 bag's topic (cell.ros2_topics.NAME: image, arm_joints, table_joints, wrist, arm_command, "
        "table_command); repeatable",
    )

    def side_alone(name, help_text, silence):
        sub = command(name, help_text)
        sub.add_argument("scenario", help="scenario YAML file (an InsertionCell)")
        overrides(sub)
        lcm_option(sub)
        sub.add_argument(
            "--timeout",
            type=float,
            default=10.0,
            metavar="SECONDS",
            help=f"stop when no {silence} came for this long (wall clock; default 10)",
        )
        return sub

    side_alone("station", "the simulated station alone on LCM: a stand-in for a real cell", "command")
    controller = side_alone(
        "controller", "the cell's controller alone on LCM, against a station or a real cell", "sensor message"
    )
    controller.add_argument("--out", metavar="DIR", help="output folder: what it commanded (replay.csv, replay.png)")
    controller.add_argument("--force", action="store_true", help="let --out replace a folder of another command")
    drawing = command("draw", "draw the scenario's Drake diagram (Graphviz)")
    drawing.add_argument("scenario", help="scenario YAML file")
    overrides(drawing)
    drawing.add_argument(
        "--out",
        required=True,
        metavar="PICTURE",
        help="picture: .svg or .png (rendered by Graphviz's dot, Debian: graphviz; "
        "the .dot is written beside it) or .dot only",
    )
    drawing.add_argument(
        "--force",
        action="store_true",
        help="let the .dot written beside a picture replace a .dot file that partial-servo draw did not write",
    )
    return parser


def _join_negative_numbers(argv):
    """``--pose -0.04,0.03`` -> ``--pose=-0.04,0.03`` (likewise --values, --theta)."""
    joined = []
    index = 0
    while index < len(argv):
        token = argv[index]
        if token == "--":
            joined.extend(argv[index:])
            break
        if token in _NUMERIC_OPTIONS and index + 1 < len(argv) and _NUMBERS.fullmatch(argv[index + 1]):
            joined.append(f"{token}={argv[index + 1]}")
            index += 2
            continue
        joined.append(token)
        index += 1
    return joined
