"""Import structure: a light ``import hatp``, a lazy solver registry, layers, no circles."""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import networkx as nx
import pytest

from hatp.errors import PlanningError
from hatp.planning.solvers.registry import SOLVERS, get_solver

SRC = Path(__file__).resolve().parents[1] / "src"
HEAVY = ("ortools", "torch", "zenoh", "fastapi", "rclpy", "rosbags")


def _python(code: str) -> str:
    """Run ``code`` in a fresh interpreter (this one has imported everything); its stdout."""
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=False
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_import_hatp_loads_no_heavy_library() -> None:
    loaded = _python(f"import sys, hatp; print(sorted(m for m in {HEAVY!r} if m in sys.modules))")
    assert loaded == "[]"


def test_a_solver_loads_its_library_on_first_use() -> None:
    out = _python(
        "import sys, hatp\n"
        "hatp.get_solver('greedy'); print('ortools' in sys.modules)\n"
        "hatp.get_solver('cpsat'); print('ortools' in sys.modules)\n"
    )
    assert out.split() == ["False", "True"]


def test_a_solver_whose_library_is_missing_says_not_installed() -> None:
    # None in sys.modules makes `import ortools` raise ImportError, as on a machine without it
    out = _python(
        "import sys\n"
        "sys.modules['ortools'] = None\n"
        "import hatp\n"
        "print(hatp.get_solver('exact').name)\n"
        "for name in ('cpsat', 'auto'):\n"
        "    try:\n"
        "        hatp.get_solver(name)\n"
        "    except hatp.PlanningError as exc:\n"
        "        print(exc)\n"
    )
    assert out.splitlines() == [
        "exact",
        "solver 'cpsat' needs ortools: not installed (pip install ortools)",
        "solver 'auto' needs ortools: not installed (pip install ortools)",
    ]


def test_the_registry_names_every_solver_without_importing_it() -> None:
    assert sorted(SOLVERS) == ["auto", "cpsat", "enumerate", "exact", "greedy"]
    with pytest.raises(PlanningError, match="unknown solver 'simplex'"):
        get_solver("simplex")


def _module_name(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_type_checking(node: ast.stmt) -> bool:
    return isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)


def _imports(body: list[ast.stmt], deferred: bool) -> Iterator[ast.Import | ast.ImportFrom]:
    """The import statements of ``body``: top-level ones (inside ``if``/``try`` too), and with
    ``deferred`` also those inside functions and classes; never those under ``TYPE_CHECKING``."""
    for node in body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        elif _is_type_checking(node):
            continue
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            if deferred:
                yield from _imports(node.body, deferred)
        else:  # if/try/with/for/match: their blocks run at import too
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.stmt):
                    yield from _imports([child], deferred)
                elif isinstance(child, ast.excepthandler | ast.match_case):
                    yield from _imports(child.body, deferred)


def import_graph(deferred: bool) -> nx.DiGraph:
    """Modules of ``src/hatp`` with an arc from each to every hatp module it imports."""
    files = {_module_name(p): p for p in (SRC / "hatp").rglob("*.py")}
    g = nx.DiGraph()
    g.add_nodes_from(files)
    for module, path in files.items():
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        for node in _imports(ast.parse(path.read_text()).body, deferred):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*anchor, base] if base else anchor)
                # `from pkg import name`: name is a submodule or something defined in pkg
                targets = [base, *(f"{base}.{a.name}" for a in node.names)]
            g.add_edges_from((module, t) for t in targets if t in files and t != module)
    return g


def test_the_import_graph_sees_the_modules_and_their_imports() -> None:
    g = import_graph(deferred=False)
    assert g.has_edge("hatp.planning.dag", "hatp.model.cell")
    assert g.has_edge("hatp.planning.problem", "hatp.common")
    assert not g.has_edge("hatp.planning.solvers.registry", "hatp.planning.solvers.cpsat")


@pytest.mark.parametrize("deferred", [False, True], ids=["top-level", "with-deferred"])
def test_no_import_circles(deferred: bool) -> None:
    # deferred imports count too: a lower module importing an upper one inside a function
    # is a circle all the same (recognition.data once loaded recognition.synthetic that way)
    cycles = list(nx.simple_cycles(import_graph(deferred)))
    assert cycles == []


def _layer(module: str) -> str:
    """``hatp.planning.dag`` -> ``planning``; the CLI modules (``hatp.cli_run``) -> ``cli``."""
    layer = module.split(".")[1] if "." in module else ""
    return "cli" if layer.startswith("cli") else layer


@pytest.mark.parametrize(
    ("layer", "forbidden"),
    [
        ("model", {"planning", "execution"}),
        ("planning", {"execution", "nodes", "web", "cli"}),
    ],
)
def test_lower_layers_import_nothing_from_upper_ones(layer: str, forbidden: set[str]) -> None:
    g = import_graph(deferred=True)
    wrong = sorted((a, b) for a, b in g.edges if _layer(a) == layer and _layer(b) in forbidden)
    assert wrong == []


def test_the_shared_vocabulary_imports_nothing_from_hatp() -> None:
    assert list(import_graph(deferred=True).successors("hatp.common")) == []
