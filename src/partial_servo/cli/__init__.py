"""Command line: ``partial-servo simulate|sweep|analyse|draw|replay|station|controller SCENARIO
[options]`` and ``partial-servo campaign CAMPAIGN --out DIR [options]``; its options are
:mod:`partial_servo.cli.parser`'s.

Every task runs through the one pipeline (:func:`partial_servo.pipeline.run`) and the one
writer (:func:`partial_servo.report.outputs.write_run`). A bad scenario, override, option or
output path is one line ``partial-servo: error: ...`` on stderr and exit status 2, given before
any simulation where it can be checked up front; Ctrl-C is ``partial-servo: interrupted`` and
exit status 130; an output that cannot be written while running is one line and exit status 1.
Output folders and files are written whole (a temporary sibling renamed into place), so an
earlier run's outputs stay intact until the new ones are complete.

The heavy imports (Drake, matplotlib) happen inside :func:`main`, so that ``--help`` and
``--version`` are quick and an interrupt during them is handled too; and each command imports
only what it uses: a kinematic ``simulate`` loads neither the analysis, nor the robot cell's
Drake modules (pydrake.visualization, pydrake.multibody), nor Dask; matplotlib only when it
draws (the figures are ``Figure`` objects on an Agg canvas, :mod:`partial_servo.report.canvas`,
so no backend is chosen). ``simulate --no-figures`` writes the summary and the trajectory only
(benchmarks, batch runs: the figures are most of a kinematic run's wall time).
"""

import logging
import os
import signal
import sys

from partial_servo.cli.parser import (  # noqa: F401 (_parser: the tests read the options)
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    _join_negative_numbers,
    _parser,
    _UsageError,
)

_logger = logging.getLogger("partial_servo")


def _commands():
    from partial_servo.report import commands
    from partial_servo.report.keys_listing import keys

    return {
        "keys": keys,
        "simulate": commands.simulate,
        "sweep": commands.sweep,
        "analyse": commands.analyse,
        "draw": commands.draw,
        "campaign": commands.campaign,
        "replay": commands.replay,
        "station": commands.station,
        "controller": commands.controller,
    }


# The exceptions that are a bad input (exit status 2), by module: (module, class name).
_BAD_INPUT_ERRORS = (
    ("partial_servo.scenario.checks", "ScenarioError"),
    ("partial_servo.analysis.linearization", "LinearizationError"),
    ("partial_servo.analysis.appendix_a", "AppendixAError"),
    ("partial_servo.cell.lcm_interface", "InterfaceError"),
)


# The exceptions that are a run that could not finish (exit status 1): a stalled cluster.
_FAILED_RUN_ERRORS = (
    ("partial_servo.campaign.runner", "CampaignStalled"),
    ("partial_servo.cell.lockstep", "Silence"),  # partial-servo station / controller: nobody talked
)


def _loaded_errors(names=_BAD_INPUT_ERRORS):
    """The exception classes ``names`` of the modules loaded so far: one that was not imported
    cannot have raised, so the analysis is not imported for a ``simulate``."""
    errors = []
    for module, name in names:
        error = getattr(sys.modules.get(module), name, None)
        if isinstance(error, type):
            errors.append(error)
    return tuple(errors)


def _error(message):
    print(f"partial-servo: error: {' '.join(str(message).split())}", file=sys.stderr)


# The lowest level of Drake's log lines shown: pydrake sets its logger to INFO when imported, so
# that the root's WARNING under -q would not hold back "Meshcat listening for connections at ...".
_drake_level = logging.NOTSET


def _not_an_interrupted_import(record):
    """Drop pydrake's own report of a Ctrl-C during its initialisation (main says 'interrupted'),
    and Drake's lines below the level chosen (-q: warnings and errors only)."""
    return "KeyboardInterrupt" not in str(record.msg) and record.levelno >= _drake_level


def _configure_logging(args):
    """Root logging as before (INFO, or WARNING with --quiet); the package's own logger at the
    chosen level; matplotlib's and PIL's kept at WARNING (their debug lines are noise); Drake's
    held back to warnings under -q (:data:`_drake_level`)."""
    global _drake_level
    level = logging.WARNING if args.quiet else logging.DEBUG if args.verbose else logging.INFO
    _drake_level = logging.WARNING if args.quiet else logging.NOTSET
    logging.basicConfig(level=max(level, logging.INFO), format="%(levelname)s %(name)s: %(message)s")
    for name in ("matplotlib", "PIL"):
        logging.getLogger(name).setLevel(logging.WARNING)
    logging.getLogger("drake").addFilter(_not_an_interrupted_import)
    previous = _logger.level
    _logger.setLevel(level)
    return previous


def _restore_logging(previous):
    """Undo :func:`_configure_logging`'s levels (``previous``: the package logger's)."""
    global _drake_level
    _logger.setLevel(previous)
    _drake_level = logging.NOTSET


def _load_plugins(modules):
    """Import the --plugin modules; local campaign workers inherit them through the environment."""
    if not modules:
        return
    from partial_servo.scenario.registry import PLUGINS_ENV, load_plugins

    load_plugins(modules)
    named = [name for name in os.environ.get(PLUGINS_ENV, "").split(",") if name]
    os.environ[PLUGINS_ENV] = ",".join(dict.fromkeys(named + list(modules)))


def _main(argv):
    try:
        args = _parser().parse_args(_join_negative_numbers(argv))
    except _UsageError as error:
        _error(error)
        return EXIT_BAD_INPUT
    except SystemExit as done:  # --help, --version
        return done.code if isinstance(done.code, int) else EXIT_OK
    if getattr(args, "verbose", False) and getattr(args, "quiet", False):
        _error("-v/--verbose and -q/--quiet: choose one")
        return EXIT_BAD_INPUT
    previous = _configure_logging(args)
    try:
        try:
            _load_plugins(args.plugin + getattr(args, "plugin_after", []))
            status = _commands()[args.command](args)
            return EXIT_OK if status is None else status
        except Exception as error:
            if isinstance(error, _loaded_errors()):
                _error(error)
                return EXIT_BAD_INPUT
            if isinstance(error, _loaded_errors(_FAILED_RUN_ERRORS)):
                _error(error)
                return EXIT_FAILED
            if isinstance(error, OSError):  # the output paths were checked; the disk filled, a folder went away
                where = f"{error.filename}: " if error.filename else ""
                _error(f"cannot write the outputs: {where}{error.strerror or error}")
                return EXIT_FAILED
            raise
    finally:
        _restore_logging(previous)


def _interrupted(error):
    """Whether ``error`` is, or was raised because of, a KeyboardInterrupt (Ctrl-C while a
    compiled module such as pydrake's initialises comes back as an ImportError caused by it)."""
    seen = set()
    while error is not None and id(error) not in seen:
        if isinstance(error, KeyboardInterrupt):
            return True
        seen.add(id(error))
        error = error.__cause__ or error.__context__
    return False


class _CtrlC:
    """Python's SIGINT handler (KeyboardInterrupt), remembering that Ctrl-C came: raised inside a
    callback from compiled code (a Drake system's calc), the KeyboardInterrupt can come back as
    another error (pybind11 reports a TypeError), which main then still calls an interrupt."""

    seen = False

    @classmethod
    def handler(cls, signum, frame):
        cls.seen = True
        raise KeyboardInterrupt

    @classmethod
    def install(cls):
        """Install the handler where SIGINT has Python's default one (in the main thread)."""
        cls.seen = False
        try:
            if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
                signal.signal(signal.SIGINT, cls.handler)
                return True
        except ValueError:  # not the main thread
            pass
        return False

    @classmethod
    def uninstall(cls, installed):
        if installed:
            signal.signal(signal.SIGINT, signal.default_int_handler)


def main(argv=None):
    """Run the command line on ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    installed = _CtrlC.install()
    try:
        return _main(sys.argv[1:] if argv is None else list(argv))
    except BaseException as error:
        if not (_interrupted(error) or _CtrlC.seen):
            raise
        if sys.stderr.isatty():
            print(file=sys.stderr)  # after a progress bar's line
        print("partial-servo: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        _CtrlC.uninstall(installed)
