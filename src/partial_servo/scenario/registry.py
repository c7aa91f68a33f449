"""What a scenario can name: the kinds of task (YAML tags), the controllers, and where plugins
come from. The one place that knows the kinds of task; everything downstream asks it.

A *task kind* (:class:`TaskKind`) declares a task's scenario block (a dataclass; its class name
is the YAML tag, ``task: !RodTask {...}``), its diagram factory, which shared blocks apply, its
checks across blocks, and its figures. The factory (``diagram``) and the figures are named as
``"module:function"`` and imported when a run needs them: this module sits in the scenario
layer, below the diagrams and the report it names (docs/ARCHITECTURE.md, "A new task"). The
factory returns a :class:`partial_servo.diagrams.loop.BuiltDiagram` with the task's ``done``
(the latest logged sample -> bool) and ``rows`` (logs, root context -> the record's rows, extra
columns, summary entries, done rows) set.

A *controller* (:class:`ControllerKind`) is a value of ``controller.name``; a user's controller
is a Drake system with the Jacobian controller's ports (inputs ``image_error``, ``valid``,
``theta``; output ``move``) made by ``system(scenario, period, offset)``. Camera policies are
pure rules, registered in the mathematics (:func:`partial_servo.maths.camera_policies.register_policy`).

Plugins (a user's tasks, controllers, policies) are Python modules that register on import:
named by the ``partial_servo.plugins`` entry-point group of an installed distribution, by the
``PARTIAL_SERVO_PLUGINS`` environment variable (comma-separated module names), by the CLI's
``--plugin MODULE``, or imported by the user's own script. :func:`loaded_plugins` lists them,
so that a campaign's workers (local or ``--scheduler``) import the same ones.
"""

import importlib
import logging
import os
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from partial_servo.scenario.checks import ScenarioError

_logger = logging.getLogger(__name__)

ENTRY_POINT_GROUP = "partial_servo.plugins"
PLUGINS_ENV = "PARTIAL_SERVO_PLUGINS"

# The kinds of task that ship with the package: one module each, registering on import. A module
# that cannot be imported is left out (logged): every other kind still loads and runs.
BUILTIN_TASK_MODULES = (
    "partial_servo.scenario.tasks.point",
    "partial_servo.scenario.tasks.rod",
    "partial_servo.scenario.tasks.stereo",
    "partial_servo.scenario.tasks.cell",
    "partial_servo.scenario.tasks.ibvs",
)
DEFAULT_TASK = "RodTask"  # the task of a Scenario() made without one


@runtime_checkable
class TaskBlock(Protocol):
    """What a kind of task's scenario block provides (:attr:`TaskKind.block` makes one): a
    dataclass whose fields are its keys (:func:`partial_servo.scenario.keys.key`) and these.

    Tasks on the camera's circle (:attr:`TaskKind.on_circle`) also provide ``image_error(q,
    X_WC, camera, noise=None) -> (E (N, m), valid (N,))`` and ``unmeasurable``; the kinematic
    ones ``converged(q, stop)`` (the diagram's ``done`` otherwise); a task may provide
    ``travel(poses) -> float`` (its own path length), ``float_image_error(camera)`` (the float
    path) and ``linearized_image_error()`` (closed-form derivatives for the estimator).
    """

    @property
    def maths(self) -> Any:
        """The task as data (:class:`partial_servo.maths.tasks.Task`: sizes, labels, the
        weak-perspective Jacobian, subtasks)."""

    @property
    def label(self) -> str:
        """A short name for logs and figures."""

    def validate(self) -> None:
        """Raise :class:`ScenarioError` for a value the task cannot take (one line)."""

    def goal_pose(self) -> np.ndarray:
        """(p,) the goal's absolute pose."""

    def initial_pose(self) -> np.ndarray:
        """(p,) the start's absolute pose (the goal plus ``p0``)."""

    def errors(self, q: np.ndarray) -> dict:
        """{name: (n,) values} of the task's true errors along poses q (n, p) (summary.json's
        ``final_*``)."""


def resolve(reference: str | Callable) -> Any:
    """The object a ``"module:attribute"`` reference names (a callable passes through)."""
    if callable(reference):
        return reference
    module, _, attribute = reference.partition(":")
    return getattr(importlib.import_module(module), attribute)


@dataclass(frozen=True)
class TaskKind:
    """One kind of task.

    Attributes:
        block: the scenario block, a dataclass that is a :class:`TaskBlock` (``validate()``,
            ``maths``, ``goal_pose()``, ``initial_pose()``, ``errors(q)``, ``label`` and, for
            tasks on the camera's circle, ``image_error`` and ``unmeasurable``). Its class name
            is the tag.
        diagram: ``"module:function"`` of the factory ``(scenario[, meshcat]) -> BuiltDiagram``.
        turntable: one camera on the turntable, moved by the camera policy (``camera.step``,
            ``policy`` apply).
        on_circle: the camera(s) sit on the circle about the goal at an angle theta.
        estimator: the multi-view estimator may run (``controller.name: estimating``,
            ``policy.name: active``).
        own_gain_check: the task checks ``controller.lam`` itself (``validate``), not in (0, 2).
        not_applicable: {``--set`` path or block: why}; naming one in a file is an error, and
            a named block is not validated.
        validate: ``(scenario, check_gain, warn) -> None``: the task's checks across blocks.
        figures: ``"module:function"`` of ``record -> {file stem: Figure}`` (default: the
            kinematic run's figures); a value may instead be a zero-argument callable that
            makes the Figure, so that the command line may draw them in two processes
            (:func:`partial_servo.report.figure_writer.write_figures`).
        figure_renders: how many views the figures render (the summary's ``figure_renders``; 0:
            no such entry), a number or the ``"module:NAME"`` of one beside the figures
            (:meth:`renders`).
        summary_line: ``"module:function"`` of ``summary -> str``, the line the command line
            logs after the common one (:mod:`partial_servo.report.summary_lines`; None: none).
        sweep_rows: ``"module:function"`` of ``(records, row label, caption=None) -> Figure``, a sweep's
            rows of runs (fig5.png).
        meshcat: the diagram can draw in Meshcat (``--meshcat``, ``--record``).
        lcm: a station and a controller that may talk over LCM (``cell.interface: lcm``,
            :mod:`partial_servo.cell.lcm_interface`).
        sweep: ``sweep`` may run it (one diagram per value, seconds each).
        twin: the numpy twin (:mod:`partial_servo.analysis.numpy_loop`) and the ``analyse`` study
            cover it (one turntable camera, a weak-perspective Jacobian of :mod:`partial_servo.maths.tasks`).
        retarget: ``"module:function"`` of ``(built, scenario) -> bool``, which sets in a built
            diagram the :attr:`resettable` keys of another scenario (else the same), so that a
            campaign's trial process reuses one diagram (:class:`partial_servo.pipeline.DiagramReuse`);
            None: every run builds its own.
        resettable: the ``--set`` paths :attr:`retarget` sets anew.
    """

    block: type[TaskBlock]
    diagram: str
    turntable: bool = True
    on_circle: bool = True
    estimator: bool = False
    own_gain_check: bool = False
    not_applicable: dict = field(default_factory=dict)
    validate: Callable | None = None
    figures: str = "partial_servo.report.plotting:run_figure_makers"
    sweep_rows: str = "partial_servo.report.plotting:plot_rows"
    summary_line: str | None = None
    figure_renders: int | str = 0
    meshcat: bool = False
    lcm: bool = False
    sweep: bool = True
    twin: bool = False
    retarget: str | None = None
    resettable: tuple = ()

    @property
    def name(self) -> str:
        return self.block.__name__

    @property
    def tag(self) -> str:
        return f"!{self.name}"

    def renders(self) -> int:
        """How many views the figures render (:attr:`figure_renders`, resolved)."""
        value = self.figure_renders
        return int(resolve(value) if isinstance(value, str) else value)

    def require_meshcat(self, what: str = "Meshcat") -> None:
        """Raise a :class:`ScenarioError` unless this kind draws in Meshcat (:attr:`meshcat`);
        ``what`` names what asked for it (``"--meshcat and --record"``)."""
        if not self.meshcat:
            able = ", ".join(other.tag for other in _TASKS.values() if other.meshcat)
            raise ScenarioError(f"{what}: only a task that draws in Meshcat can ({able}), not {self.tag}")

    def build(self, scenario: Any, meshcat: Any = None) -> Any:
        """The task's diagram of ``scenario`` (``meshcat`` only where :attr:`meshcat`)."""
        factory = resolve(self.diagram)
        return factory(scenario, meshcat) if self.meshcat else factory(scenario)


@dataclass(frozen=True)
class ControllerKind:
    """A value of ``controller.name``.

    Attributes:
        name: its name in scenario files.
        system: ``"module:function"`` or callable ``(scenario, period, offset) -> LeafSystem``
            with the inputs ``image_error``, ``valid``, ``theta`` and the output ``move`` (None
            for the built-in ones, which the loop's wiring makes itself).
        estimating: the controller reads the multi-view estimator (it needs it in the loop).
        description: one line for the scenario reference.
    """

    name: str
    system: Callable | str | None = None
    estimating: bool = False
    description: str = ""


_TASKS: dict[str, "TaskKind"] = {}
_CONTROLLERS: dict[str, ControllerKind] = {
    "jacobian": ControllerKind("jacobian", description="the paper's dP = -lam pinv(J) E (eq. 2)"),
    "estimating": ControllerKind(
        "estimating", estimating=True, description="dP = -lam_estimate P_hat on the multi-view estimate"
    ),
}
_PLUGINS: list[str] = []  # module names imported as plugins, in order
_LISTENERS: list[Callable[[], None]] = []
_state = {"builtin": False, "loaded": False, "loading": False}


def on_task_change(listener: Callable[[], None]) -> None:
    """Call ``listener()`` whenever the registered kinds of task change (the scenario's union)."""
    _LISTENERS.append(listener)


def register_task(kind: TaskKind) -> TaskKind:
    """Register a :class:`TaskKind` (its tag must be new); returns it."""
    if not isinstance(kind, TaskKind):
        raise TypeError(f"register_task takes a TaskKind, not {type(kind).__name__}")
    if kind.name in _TASKS and _TASKS[kind.name] is not kind:
        raise ValueError(f"a task kind named {kind.name} is already registered")
    _TASKS[kind.name] = kind
    for listener in _LISTENERS:
        listener()
    return kind


def register_controller(
    name: str, system: Callable | str, estimating: bool = False, description: str = ""
) -> ControllerKind:
    """Register a controller under ``name`` (a value of ``controller.name``): ``system`` is a
    ``"module:function"`` or a callable ``(scenario, period, offset) -> LeafSystem`` with the
    Jacobian controller's ports. Returns its :class:`ControllerKind`."""
    if not (isinstance(name, str) and name.isidentifier()):
        raise ValueError(f"a controller's name must be an identifier; got {name!r}")
    if name in _CONTROLLERS and _CONTROLLERS[name].system is None:
        raise ValueError(f"controller {name!r} is built in")
    kind = ControllerKind(name, system, estimating, description)
    _CONTROLLERS[name] = kind
    return kind


def load_builtin_tasks() -> None:
    """Import the package's task modules (each registers its kind); one that cannot be imported
    is left out (logged). Called when the scenario package is imported."""
    if _state["builtin"]:
        return
    _state["builtin"] = True
    for module in BUILTIN_TASK_MODULES:
        try:
            importlib.import_module(module)
        except ImportError as error:
            _logger.info("task module %s left out: %s", module, error)


def _ensure_loaded():
    """The built-in kinds, then (on first use, once the package is imported: a plugin may import
    any of it) the configured plugins; a plugin that fails is reported each time until it loads."""
    load_builtin_tasks()
    if _state["loaded"] or _state["loading"]:
        return
    _state["loading"] = True
    try:
        load_plugins(_configured_plugins())
        _state["loaded"] = True
    finally:
        _state["loading"] = False


def _configured_plugins():
    """Module names of the installed entry points and of PARTIAL_SERVO_PLUGINS."""
    names = [point.value for point in metadata.entry_points(group=ENTRY_POINT_GROUP)]
    names += [name.strip() for name in os.environ.get(PLUGINS_ENV, "").split(",") if name.strip()]
    return names


def load_plugins(modules: list[str]) -> list[str]:
    """Import each plugin module (it registers its tasks, controllers and policies); a module
    that cannot be imported, or raises while it registers, is a :class:`ScenarioError` naming it.
    An entry point's ``module:attribute`` imports the module (the attribute is not used)."""
    for module in modules:
        module = module.partition(":")[0]
        if module in _PLUGINS:
            continue
        if module.endswith(".py") or os.sep in module or "/" in module:
            folder, name = os.path.split(module[:-3] if module.endswith(".py") else module)
            raise ScenarioError(
                f"plugin {module!r}: give a module name, not a file: put its folder on PYTHONPATH and name "
                f"the module (PYTHONPATH={folder or '.'} partial-servo --plugin {name} ...)"
            )
        try:
            importlib.import_module(module)
        except Exception as error:  # a plugin's own error too (a bad registration, a syntax error)
            hint = ""
            if isinstance(error, ModuleNotFoundError) and error.name == module.split(".")[0]:
                hint = (
                    f" (the module is looked for on sys.path, which does not hold the current folder for the "
                    f"console script: PYTHONPATH=FOLDER partial-servo --plugin {module} ..., FOLDER holding "
                    f"{module.split('.')[0]}.py or its package)"
                )
            raise ScenarioError(
                f"plugin {module!r} could not be imported: {type(error).__name__}: {' '.join(str(error).split())}"
                + hint
            ) from None
        _PLUGINS.append(module)
    return list(_PLUGINS)


def _defining_modules():
    """The modules that define the users' registered tasks, controllers and policies."""
    from partial_servo.maths.camera_policies import user_rules

    objects = [kind.block for kind in _TASKS.values()]
    objects += [kind.system for kind in _CONTROLLERS.values() if kind.system is not None]
    objects += list(user_rules().values())
    modules = []
    for item in objects:
        module = item.partition(":")[0] if isinstance(item, str) else getattr(item, "__module__", None)
        if module and module.split(".")[0] != "partial_servo":
            modules.append(module)
    return modules


def loaded_plugins() -> list[str]:
    """The modules a campaign's workers must import to know what this process registered: the
    plugins imported so far and the modules that define the users' registrations. A
    registration made in ``__main__`` (a script) is a ScenarioError: workers cannot import it."""
    _ensure_loaded()
    modules = list(dict.fromkeys(_PLUGINS + _defining_modules()))
    if "__main__" in modules:
        raise ScenarioError(
            "a task, controller or policy registered in the running script (__main__) cannot reach the "
            "campaign's workers: register it in an importable module and load it as a plugin "
            "(--plugin MODULE, PARTIAL_SERVO_PLUGINS, or an entry point)"
        )
    return modules


def registered_tasks() -> dict[str, TaskKind]:
    """{tag name: TaskKind} registered so far (no plugin is loaded: the scenario's union)."""
    return dict(_TASKS)


def task_kinds() -> dict[str, TaskKind]:
    """{tag name: TaskKind} of every registered kind of task."""
    _ensure_loaded()
    return dict(_TASKS)


def kind_of(task: object) -> TaskKind:
    """The :class:`TaskKind` of a task block (or of its class)."""
    _ensure_loaded()
    block = task if isinstance(task, type) else type(task)
    kind = _TASKS.get(block.__name__)
    if kind is None or kind.block is not block:
        raise ScenarioError(f"{block.__name__} is not a registered kind of task; known: {', '.join(_TASKS)}")
    return kind


def default_task() -> TaskBlock:
    """A task block of the default kind (:data:`DEFAULT_TASK`, else the first registered)."""
    kinds = task_kinds()
    kind = kinds.get(DEFAULT_TASK) or next(iter(kinds.values()))
    return kind.block()


def controllers() -> dict[str, ControllerKind]:
    """{name: ControllerKind} of every value ``controller.name`` may take."""
    _ensure_loaded()
    return dict(_CONTROLLERS)
