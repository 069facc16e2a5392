"""The package layout: data flows one way (model → solvers → scheduler → sim, app), no cycles."""

import ast
import importlib
from pathlib import Path

import pytest

from wbc._legacy_paths import MOVED

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("wbc", "tasks", "robots", "scenarios")
#: Standalone scripts run under another interpreter (they never import the project).
STANDALONE = {"wbc.app.peers.placo_case", "wbc.app.peers.tsid_case"}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    found = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            found[_module_name(path)] = path
    return found


MODULES = _modules()


def _imports(path: Path, top_level_only: bool) -> set[str]:
    """Project modules that ``path`` imports (``from a.b import c`` counts module ``a.b.c`` too)."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    names: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return {n for n in names if n in MODULES}


def test_no_import_cycles_between_modules():
    """Module-level imports form a DAG (a package ``__init__`` re-exporting its children aside)."""
    graph = {
        m: {d for d in _imports(p, True) if not m.startswith(d + ".") and d != m}
        for m, p in MODULES.items()
    }
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in graph[m]:
            if state.get(d) == 1:
                cycle = stack[stack.index(d) :] + [d]
                pytest.fail("import cycle: " + " → ".join(cycle))
            if d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


@pytest.mark.parametrize(
    "layer",
    [
        "wbc.robot",
        "wbc.robot_description",
        "wbc.task",
        "wbc.stack",
        "wbc.level_rows",
        "wbc.solvers",
        "tasks",
    ],
)
def test_model_and_solvers_never_import_sim_or_app(layer):
    """Not even inside a function: the model and the solvers know nothing of what runs them."""
    offenders = []
    for m, p in MODULES.items():
        if m == layer or m.startswith(layer + "."):
            bad = {d for d in _imports(p, False) if d.startswith(("wbc.app", "wbc.sim"))}
            offenders += [f"{m} imports {d}" for d in sorted(bad)]
    assert offenders == []


def test_standalone_peer_scripts_import_nothing_of_the_project():
    for m in STANDALONE:
        assert _imports(MODULES[m], False) == set(), m


@pytest.mark.parametrize("old", sorted(MOVED))
def test_earlier_import_paths_give_the_same_module(old):
    assert importlib.import_module(old) is importlib.import_module(MOVED[old])


def test_public_names_from_their_earlier_paths():
    from wbc.gauss_solver import GaussSolver
    from wbc.qp_solver import QPSolver
    from wbc.simulation import SimulationError, make_simulator

    import wbc
    from wbc import errors

    assert GaussSolver is wbc.GaussSolver and QPSolver is wbc.QPSolver
    assert SimulationError is errors.SimulationError and callable(make_simulator)


#: Longest function (lines, ``def`` to its last line) in the packages.
MAX_FUNCTION_LINES = 60

#: Functions over the limit, kept for now: (module, qualified name) → reason.
LONG_FUNCTIONS: dict[tuple[str, str], str] = {}


def _function_lengths(source: str) -> dict[str, int]:
    """Lines of every function and method of a module's source, by qualified name."""
    lengths: dict[str, int] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                name = prefix + child.name
                lengths[name] = child.end_lineno - child.lineno + 1
                visit(child, name + ".")
            elif isinstance(child, ast.ClassDef):
                visit(child, prefix + child.name + ".")
            else:
                visit(child, prefix)

    visit(ast.parse(source), "")
    return lengths


FUNCTION_LENGTHS = {
    (m, name): n for m, p in MODULES.items() for name, n in _function_lengths(p.read_text()).items()
}


def test_no_function_over_the_line_limit():
    """Each function fits on a screen; the allow-list names the few that do not yet, and why."""
    offenders = [
        f"{m}:{name} has {n} lines (limit {MAX_FUNCTION_LINES})"
        for (m, name), n in sorted(FUNCTION_LENGTHS.items())
        if n > MAX_FUNCTION_LINES and (m, name) not in LONG_FUNCTIONS
    ]
    assert offenders == []


def test_allowed_long_functions_still_exist_and_are_still_long():
    """An entry of the allow-list goes once its function is split (or renamed)."""
    stale = [k for k in LONG_FUNCTIONS if FUNCTION_LENGTHS.get(k, 0) <= MAX_FUNCTION_LINES]
    assert stale == []


def test_function_lengths_count_methods_and_nested_functions():
    """The measure runs from ``def`` to the last line, for methods and nested functions too."""
    source = (
        "class A:\n"
        "    def method(self):\n"
        "        def inner():\n"
        "            return 1\n"
        "\n"
        "        return inner()\n"
        "\n"
        "\n"
        "async def top():\n"
        "    pass\n"
    )
    assert _function_lengths(source) == {"A.method": 5, "A.method.inner": 2, "top": 2}
