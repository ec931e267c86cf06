"""A notebook's parameters, held to its parameters cell: known names only, the types of the defaults, the quick
profile applied where nothing was given.

Papermill injects ``-p`` values as a cell after the notebook's ``parameters`` cell and only warns about a name
the notebook does not have, so a misspelt ``-p gmae Breakout`` would render the default game; ``-p quick no``
arrives as the string ``"no"``, which is true. ``notebook_parameters`` reads the defaults from the notebook's
own parameters cell and checks the kernel's namespace against them before anything runs.
"""

from __future__ import annotations

import ast
import json
import operator
from pathlib import Path
from typing import Any

from barrel_lib.core.paths import REPO_ROOT

NOTEBOOKS_DIR = REPO_ROOT / "notebooks"
# what an IPython kernel's namespace holds besides the notebook's own names
KERNEL_NAMES = {"In", "Out", "exit", "quit", "get_ipython", "open", "PAPERMILL_INPUT_PATH", "PAPERMILL_OUTPUT_PATH"}
LIST_PARAMETERS_NOT_EMPTY = ("eps", "games", "regimes", "attacks", "readings", "actions", "steps", "restarts",
                             "batches", "measure_eps", "sources", "suite", "play_readings", "budgets", "seeds")

_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}


class ParameterError(ValueError):
    """A notebook parameter that is unknown, of the wrong type or in conflict with the quick profile."""


def _value(node: ast.AST) -> Any:
    """A parameters cell's right-hand side: literals, lists and arithmetic on numbers (``1/255``)."""
    if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
        return _OPS[type(node.op)](_value(node.left), _value(node.right))
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return -_value(node.operand)
    if isinstance(node, (ast.List, ast.Tuple)):
        return [_value(e) for e in node.elts]
    return ast.literal_eval(node)


def defaults(notebook: str, notebooks_dir: Path = NOTEBOOKS_DIR) -> dict[str, Any]:
    """The parameters and their defaults, as the notebook's cell tagged ``parameters`` assigns them."""
    nb = json.loads((Path(notebooks_dir) / f"{notebook}.ipynb").read_text())
    cell = next((c for c in nb["cells"] if "parameters" in c.get("metadata", {}).get("tags", [])), None)
    if cell is None:
        raise ParameterError(f"notebook {notebook} has no cell tagged 'parameters'")
    out: dict[str, Any] = {}
    for stmt in ast.parse("".join(cell["source"])).body:
        if isinstance(stmt, ast.Assign) and len(stmt.targets) == 1 and isinstance(stmt.targets[0], ast.Name):
            out[stmt.targets[0].id] = _value(stmt.value)
    return out


def _kind(value: Any) -> str:
    return "a list" if isinstance(value, list) else type(value).__name__


def coerce(name: str, value: Any, default: Any) -> Any:
    """``value`` as the type of ``default``, or a ``ParameterError`` that names the parameter and the fix. A
    number where the default is a list becomes a list of one; an int where a float is expected is a float;
    ``None`` (no folder given) stands where the default is ``None``."""
    if isinstance(value, tuple):
        value = list(value)
    if default is None:
        if value is not None and not isinstance(value, str):
            raise ParameterError(f"parameter {name} must be a path (text) or None, got {value!r}")
        return value
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ParameterError(f"parameter {name} must be True or False, got {value!r}: pass -p {name} True or "
                                 f"-p {name} False (papermill reads those as booleans; {value!r} is not one)")
        return value
    if isinstance(default, list):
        if not isinstance(value, list):
            value = [value]  # -p eps 0.2: the list of one epsilon
        if not value and name in LIST_PARAMETERS_NOT_EMPTY:
            raise ParameterError(f"parameter {name} is an empty list: give at least one value (default {default})")
        kinds = {type(v) for v in default}
        if kinds <= {int, float} and kinds:
            bad = [v for v in value if isinstance(v, bool) or not isinstance(v, (int, float))]
            if bad:
                raise ParameterError(f"parameter {name} takes numbers, got {bad!r} in {value!r}")
            return [float(v) for v in value] if float in kinds else value
        if kinds == {str}:
            bad = [v for v in value if not isinstance(v, str)]
            if bad:
                raise ParameterError(f"parameter {name} takes names (text), got {bad!r} in {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"parameter {name} must be a number, got {value!r}")
        return float(value)
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(f"parameter {name} must be a whole number, got {value!r}")
        return value
    if isinstance(default, str) and isinstance(value, list) and len(value) == 1 and isinstance(value[0], str):
        return value[0]
    if not isinstance(value, type(default)):
        raise ParameterError(f"parameter {name} must be {_kind(default)} like its default {default!r}, got {value!r}")
    return value


def notebook_parameters(notebook: str, namespace: dict[str, Any], notebooks_dir: Path = NOTEBOOKS_DIR) -> dict[str, Any]:
    """Check a notebook's namespace (its ``globals()`` right after the parameters) against its parameters cell and
    return the values to set: every parameter coerced to its default's type, and, with ``quick``, the quick
    profile's tiny values (``registry.NOTEBOOKS``) and a temporary results folder. Raises ``ParameterError`` for a name
    the notebook does not have (a misspelling papermill only warns about), a value of the wrong type, and a
    parameter given explicitly that the quick profile would replace."""
    from barrel_lib.core.registry import quick_profile

    known = defaults(notebook, notebooks_dir)
    unknown = sorted(k for k, v in namespace.items() if not k.startswith("_") and k not in known and k not in KERNEL_NAMES
                     and not callable(v) and type(v).__name__ != "module")
    if unknown:
        raise ParameterError(f"notebook {notebook} has no parameter {', '.join(unknown)}; its parameters: "
                             f"{', '.join(known)}")
    values = {name: coerce(name, namespace.get(name, default), default) for name, default in known.items()}
    if values.get("quick"):
        profile = quick_profile(notebook, values.get("results_dir"))
        clash = [f"{k}={values[k]!r}" for k, v in profile.items()
                 if k in known and k != "results_dir" and values[k] != known[k] and values[k] != v]
        if clash:
            raise ParameterError(f"the quick profile of {notebook} sets {', '.join(f'{k}={v!r}' for k, v in profile.items() if k != 'results_dir')}"
                                 f"; you also gave {', '.join(clash)}: leave those out, or run without -p quick True")
        values.update({k: coerce(k, v, known[k]) if k in known else v for k, v in profile.items()})
        print(f"quick profile: {', '.join(f'{k}={v!r}' for k, v in profile.items())}")
    return values


def checks(values: dict[str, Any]) -> dict[str, Any]:
    """What ``tables.check_parameters`` checks of a notebook's parameters: every name it knows as it is, every
    epsilon (``eps`` and each ``*_eps``), every game (``game``, ``games``, ``*_games``) and every actions choice
    (``actions``, ``*_actions``) gathered under one name."""
    from barrel_lib.analysis.tables import BUDGET_FIELDS

    def flat(names):
        return [x for k in names for x in (values[k] if isinstance(values[k], list) else [values[k]])]

    def named(suffix, kind):  # ``suffix`` or ``*_suffix`` parameters whose values are of ``kind`` (n_actions is a count)
        return [k for k in values if (k == suffix or k.endswith("_" + suffix))
                and all(isinstance(x, kind) and not isinstance(x, bool) for x in (values[k] if isinstance(values[k], list) else [values[k]]))]

    out = {k: v for k, v in values.items() if k in BUDGET_FIELDS or k in CHECKED_AS_IS}
    eps, games, actions = named("eps", (int, float)), named("games", str), named("actions", str)
    if eps:
        out["eps"] = flat(eps)
    if games:
        out["games"] = list(dict.fromkeys(flat(games)))
    if actions:
        out["actions"] = flat(actions)
    return out


# the names check_parameters reads as they are (the Budget fields besides)
CHECKED_AS_IS = ("game", "variant", "n_states", "regimes", "attacks", "readings", "steps", "restarts", "batches",
                 "sources")


def setup(notebook: str, namespace: dict[str, Any], notebooks_dir: Path = NOTEBOOKS_DIR):
    """The one call a notebook opens with, after its parameters cell: the parameters checked against that cell
    and typed (``notebook_parameters``: unknown names, wrong types; with ``quick``, the quick profile's values,
    printed on the page), every whole-number parameter held to at least 1, set in the notebook's namespace (a
    ``-p`` value shows in papermill's injected cell), then validated against the agents
    (``tables.check_parameters``: games, epsilons, readings, the shipped checkpoints); returns the ``Budget``."""
    from barrel_lib.analysis.tables import check_parameters

    known = defaults(notebook, notebooks_dir)
    values = notebook_parameters(notebook, namespace, notebooks_dir)
    for name, v in values.items():
        if isinstance(v, int) and not isinstance(v, bool) and v < 1 and known[name] is not None:
            raise ParameterError(f"parameter {name} must be a whole number of at least 1, got {v!r}")
    namespace.update(values)
    return check_parameters(**checks(values))
