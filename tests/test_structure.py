"""The package's layers (issue 39): four wings over a core, each importing only downward, and no import circle.

core (paths, provenance, machine, the paper's numbers, the registry) < method (the paper's method: envs, models,
attacks, recovery, decide, metrics, evaluation) < training < analysis (cells, tables, beyond) < report (verdicts,
figures, the book); the commands (``python -m barrel_lib.train``, ``.grid``, ``.book``) sit on top.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent / "barrel_lib"
RANK = {"core": 0, "method": 1, "training": 2, "analysis": 3, "report": 4}
COMMAND = 5  # modules directly under barrel_lib/


def module_name(path: Path) -> str:
    return ".".join(("barrel_lib",) + path.relative_to(ROOT).with_suffix("").parts)


def rank(module: str) -> int:
    parts = module.split(".")
    return RANK.get(parts[1], COMMAND) if len(parts) > 1 else COMMAND


def imports(path: Path, top_level_only: bool) -> set[str]:
    """The package modules a file imports (``from barrel_lib.x.y import``, ``import barrel_lib.x.y``, ``from
    barrel_lib.x import y`` where y is a module); imports under ``if TYPE_CHECKING:`` are left out."""
    tree = ast.parse(path.read_text())
    typing_only = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
                   for n in ast.walk(node)}
    out = set()
    for n in ast.walk(tree):
        if id(n) in typing_only or (top_level_only and n not in tree.body):
            continue
        if isinstance(n, ast.ImportFrom) and n.module and n.module.split(".")[0] == "barrel_lib":
            for a in n.names:
                sub = f"{n.module}.{a.name}"
                out.add(sub if (ROOT.parent / (sub.replace(".", "/") + ".py")).exists() else n.module)
        elif isinstance(n, ast.Import):
            out |= {a.name for a in n.names if a.name.split(".")[0] == "barrel_lib"}
    return {m for m in out if m.count(".") >= 1 and not m.endswith("__init__")}


MODULES = {module_name(p): p for p in sorted(ROOT.rglob("*.py")) if p.name != "__init__.py"}


def test_every_module_lies_in_a_wing_or_is_a_command():
    loose = [m for m in MODULES if rank(m) == COMMAND]
    assert sorted(loose) == ["barrel_lib.book", "barrel_lib.grid", "barrel_lib.train"], loose
    assert {m.split(".")[1] for m in MODULES if rank(m) < COMMAND} == set(RANK)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_module_imports_from_a_higher_wing(module):
    """Lazy imports inside functions count too: a wing never reaches up, even at run time."""
    up = sorted(m for m in imports(MODULES[module], top_level_only=False) if rank(m) > rank(module))
    assert not up, f"{module} (wing {rank(module)}) imports from higher wings: {up}"


def test_the_package_imports_have_no_circle():
    graph = {m: imports(p, top_level_only=True) for m, p in MODULES.items()}
    state: dict[str, int] = {}

    def visit(m, trail):
        if state.get(m) == 1:
            raise AssertionError("import circle: " + " -> ".join(trail + [m]))
        if state.get(m) == 2 or m not in graph:
            return
        state[m] = 1
        for n in sorted(graph[m]):
            visit(n, trail + [m])
        state[m] = 2

    for m in sorted(graph):
        visit(m, [])


def test_the_checks_see_an_upward_import(tmp_path):
    """The rank check itself: a method module importing the report would be caught."""
    bad = tmp_path / "x.py"
    bad.write_text("def f():\n    from barrel_lib.report.verdicts import claims\n")
    assert {m for m in imports(bad, top_level_only=False) if rank(m) > rank("barrel_lib.method.models")} == {"barrel_lib.report.verdicts"}
