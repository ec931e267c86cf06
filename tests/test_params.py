"""Notebook parameters are held to the notebook's parameters cell: known names, the defaults' types, the quick
profile only where nothing was given (issue 37)."""

import json

import pytest

from barrel_lib.report import book
from barrel_lib.report.params import ParameterError, coerce, defaults, notebook_parameters
from barrel_lib.core.registry import NOTEBOOKS

QUICK = {n: nb.quick for n, nb in NOTEBOOKS.items()}


def test_the_defaults_are_read_from_the_parameters_cell_arithmetic_included():
    d = defaults("attack_sweep")
    assert d["game"] == "MsPacman" and d["eps"][:2] == [1 / 255, 3 / 255] and d["quick"] is False
    assert d["results_dir"] is None


@pytest.mark.parametrize("value", ["no", "False", 0, 1, None])
def test_a_boolean_parameter_takes_only_a_boolean_and_says_how_to_pass_one(value):
    with pytest.raises(ParameterError, match=r"must be True or False.*-p quick True or -p quick False"):
        coerce("quick", value, False)


def test_a_scalar_epsilon_is_a_list_of_one_and_an_empty_list_is_refused():
    assert coerce("eps", 0.2, [0.01, 0.05]) == [0.2]
    assert coerce("eps", [1, 0.5], [0.01]) == [1.0, 0.5]
    with pytest.raises(ParameterError, match="eps is an empty list"):
        coerce("eps", [], [0.01, 0.05])
    with pytest.raises(ParameterError, match="takes numbers"):
        coerce("eps", ["x"], [0.01])


def test_numbers_and_names_keep_their_types():
    assert coerce("eps", 1, 0.05) == 1.0 and isinstance(coerce("eps", 1, 0.05), float)
    with pytest.raises(ParameterError, match="whole number"):
        coerce("episodes", 2.5, 10)
    with pytest.raises(ParameterError, match="whole number"):
        coerce("episodes", True, 10)
    with pytest.raises(ParameterError, match="must be str"):
        coerce("game", 3, "MsPacman")


def namespace(notebook, **given):
    return {**defaults(notebook), **given, "In": [], "get_ipython": print, "_i1": ""}


def test_a_misspelt_parameter_is_refused_with_the_notebooks_parameters():
    with pytest.raises(ParameterError, match=r"defense_table has no parameter gmae; its parameters: game, eps"):
        notebook_parameters("defense_table", namespace("defense_table", gmae="Breakout"))


def test_the_quick_profile_fills_what_was_not_given_and_refuses_what_it_would_replace(tmp_path):
    values = notebook_parameters("defense_table", namespace("defense_table", quick=True, results_dir=str(tmp_path)))
    assert {k: values[k] for k in QUICK["defense_table"]} == QUICK["defense_table"] and values["results_dir"] == str(tmp_path)
    with pytest.raises(ParameterError, match=r"you also gave episodes=5: leave those out"):
        notebook_parameters("defense_table", namespace("defense_table", quick=True, episodes=5))
    assert notebook_parameters("defense_table", namespace("defense_table", episodes=5))["episodes"] == 5


@pytest.mark.parametrize("params,match", [({"gmae": "Breakout"}, "has no parameter gmae"),
                                          ({"quick": "no"}, "must be True or False")])
def test_a_notebook_stops_in_its_first_cell_on_a_bad_parameter(tmp_path, params, match):
    page = tmp_path / "pages" / "architecture.ipynb"
    err = book.execute("architecture", page, {**params, "results_dir": str(tmp_path / "r")})
    assert err is not None and match in err and not page.exists()


def test_the_design_cards_command_with_stdin_a_pipe_leaves_the_source_notebook_unchanged(tmp_path):
    """``papermill notebooks/defense_table.ipynb OUT.ipynb -p game MsPacman`` as a CI step runs it, stdin a pipe
    (here carrying another notebook, as ``cat x |`` would): the output path keeps papermill off the source."""
    import subprocess
    import sys
    from pathlib import Path

    from barrel_lib.core.paths import REPO_ROOT

    source = REPO_ROOT / "notebooks" / "defense_table.ipynb"
    before = source.read_bytes()
    papermill = Path(sys.executable).with_name("papermill")
    out = subprocess.run([str(papermill), str(source), str(tmp_path / "OUT.ipynb"), "-p", "game", "MsPacman",
                          "-p", "cached_only", "True", "-p", "results_dir", str(tmp_path / "r")],
                         input=(REPO_ROOT / "notebooks" / "architecture.ipynb").read_bytes(), cwd=REPO_ROOT,
                         capture_output=True, timeout=600)
    assert out.returncode == 0, out.stderr.decode()[-2000:]
    assert source.read_bytes() == before
    executed = json.loads((tmp_path / "OUT.ipynb").read_text())
    injected = next(c for c in executed["cells"] if "injected-parameters" in c["metadata"].get("tags", []))
    assert 'game = "MsPacman"' in "".join(injected["source"]) and "Table 3" in (tmp_path / "OUT.ipynb").read_text()


def test_setup_is_the_one_opening_call_it_sets_checks_and_says_what_the_quick_profile_set(tmp_path, capsys):
    from barrel_lib.analysis.tables import Budget
    from barrel_lib.report.params import setup

    ns = namespace("defense_table", game="Breakout", quick=True, results_dir=str(tmp_path))
    budget = setup("defense_table", ns)
    said = capsys.readouterr().out
    assert isinstance(budget, Budget) and budget.episodes == QUICK["defense_table"]["episodes"] == ns["episodes"]
    assert budget.results_dir == tmp_path and ns["game"] == "Breakout"
    assert said.startswith("quick profile:") and f"episodes={ns['episodes']}" in said


@pytest.mark.parametrize("notebook, given, match", [
    ("adaptive_attack", {"score_eps": 2.0}, "epsilon"),  # a *_eps parameter is an epsilon too
    ("recovery_ablation", {"attacked_games": ["Pong"]}, "Pong"),  # so is a *_games one a game
    ("recovery_ablation", {"attacked_actions": ["greedy"]}, "greedy"),
    ("inference_cost", {"threads": 0}, "threads must be a whole number of at least 1"),
    ("qualitative", {"n_measure": 0}, "n_measure must be a whole number of at least 1"),
    ("architecture", {"n_actions": 0}, "n_actions must be a whole number of at least 1"),
])
def test_setup_checks_every_epsilon_game_actions_and_count_of_a_notebook(notebook, given, match):
    from barrel_lib.report.params import setup

    with pytest.raises(ValueError, match=match):
        setup(notebook, namespace(notebook, **given))


def test_setup_reads_a_count_named_like_a_choice_as_a_count():
    """``n_actions`` ends as ``attacked_actions`` does, but it is a number of actions, not a choice of them."""
    from barrel_lib.analysis.tables import Budget
    from barrel_lib.report.params import checks, setup

    assert "actions" not in checks({"n_actions": 9}) and isinstance(setup("architecture", namespace("architecture")), Budget)
