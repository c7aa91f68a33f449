"""The package's layers (docs/ARCHITECTURE.md): no module imports from a layer above its own,
function-local imports included."""

import ast
import pathlib

import pytest

SOURCE = pathlib.Path(__file__).resolve().parents[1] / "src" / "partial_servo"

# Lowest first. A module may import its own layer and the layers below.
LAYERS = [
    ("maths", {"maths"}),
    ("scenario", {"scenario"}),
    ("files", {"files"}),
    ("systems", {"systems"}),
    ("diagrams", {"diagrams", "cell"}),
    ("pipeline", {"pipeline"}),
    ("studies", {"analysis", "campaign"}),
    ("report", {"report"}),
    ("cli", {"cli"}),
]


def layer_of(dotted):
    """Layer index of a module path under partial_servo ('cell.model' -> its top name)."""
    top = dotted.split(".")[0]
    for index, (_, names) in enumerate(LAYERS):
        if top in names:
            return index
    raise KeyError(dotted)


def project_imports(path):
    """The partial_servo modules a file imports (anywhere in it)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = path.relative_to(SOURCE).parent.parts
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level:  # relative: from .x import y
            base = package[: len(package) - node.level + 1]
            module = ".".join(base + tuple((node.module or "").split("."))).strip(".")
            yield module or node.names[0].name
        elif isinstance(node, ast.ImportFrom) and node.module == "partial_servo":
            for alias in node.names:
                yield alias.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("partial_servo."):
            yield node.module[len("partial_servo.") :]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("partial_servo."):
                    yield alias.name[len("partial_servo.") :]


MODULES = sorted(p for p in SOURCE.rglob("*.py") if p.name != "__init__.py" or p.parent != SOURCE)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(SOURCE)))
def test_no_module_imports_from_a_layer_above(path):
    own = layer_of(".".join(path.relative_to(SOURCE).with_suffix("").parts))
    for imported in project_imports(path):
        assert layer_of(imported) <= own, (
            f"{path.relative_to(SOURCE)} ({LAYERS[own][0]}) imports {imported} ({LAYERS[layer_of(imported)][0]})"
        )


def test_every_module_has_a_layer():
    for path in MODULES:
        layer_of(".".join(path.relative_to(SOURCE).with_suffix("").parts))


MAX_MODULE_LINES = 500


def test_no_module_is_longer_than_500_lines():
    long = {
        str(p.relative_to(SOURCE)): n for p in MODULES if (n := len(p.read_text(encoding="utf-8").splitlines())) > 500
    }
    assert not long, f"split these modules (at most {MAX_MODULE_LINES} lines): {long}"


def test_every_task_kind_names_importable_callables_below_or_at_its_layer():
    """The registry names factories and figures by "module:function" (imported when a run needs
    them, the inversion that keeps the scenario layer below them): each must resolve."""
    from partial_servo.scenario.registry import resolve, task_kinds

    for name, kind in task_kinds().items():
        for reference in (kind.diagram, kind.figures, kind.sweep_rows):
            assert callable(resolve(reference)), f"{name}: {reference}"
            layer_of(reference.partition(":")[0][len("partial_servo.") :])  # a module of a known layer


def test_the_cells_figure_renders_are_the_figures_own_count():
    from partial_servo.report.cell_figures import FIGURE_RENDERS
    from partial_servo.scenario import task_kinds

    assert task_kinds()["InsertionCell"].renders() == FIGURE_RENDERS


def _module_name(path):
    """'maths.estimating' of src/partial_servo/maths/estimating.py ('systems' of its __init__)."""
    parts = path.relative_to(SOURCE).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def module_graph():
    """{module: the package modules it imports, anywhere in it}: ``from partial_servo.maths import
    estimating`` names the module maths.estimating; a package's ``__init__`` (which re-exports
    its modules' names) is left out, as are imports of it."""
    names = {_module_name(path) for path in MODULES if path.name != "__init__.py"}
    graph = {}
    for path in MODULES:
        if path.name == "__init__.py":
            continue
        own = _module_name(path)
        found = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("partial_servo"):
                base = node.module[len("partial_servo.") :] if "." in node.module else ""
                found.add(base)
                found.update(f"{base}.{alias.name}".strip(".") for alias in node.names)
            elif isinstance(node, ast.Import):
                found.update(a.name[len("partial_servo.") :] for a in node.names if a.name.startswith("partial_servo."))
        graph[own] = sorted(found & names - {own})
    return graph


def import_loops(graph):
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index, low, stack, on_stack, loops = {}, {}, [], set(), []

    def visit(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for other in graph.get(node, ()):
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in on_stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                loops.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return loops


def test_import_loops_are_found():
    assert import_loops({"a": ["b"], "b": ["c"], "c": ["a"], "d": ["a"]}) == [["a", "b", "c"]]
    assert import_loops({"a": ["b"], "b": []}) == []


def test_no_two_modules_of_one_layer_import_each_other_in_a_loop():
    """Issue 35: the maths layer had a circle (estimating, gauss_newton, next_view); no layer may.
    Function-local imports count: a loop deferred to call time is still a loop."""
    graph = module_graph()
    for layer in range(len(LAYERS)):
        inside = {
            m: [o for o in imports if layer_of(o) == layer] for m, imports in graph.items() if layer_of(m) == layer
        }
        assert import_loops(inside) == [], LAYERS[layer][0]
    assert (
        "maths.estimator_model" in graph["maths.gauss_newton"] and "maths.estimating" not in graph["maths.gauss_newton"]
    )
