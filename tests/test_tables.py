"""The tables' one parameter object: validated once, and the cache keys it builds are the committed cells'."""

from pathlib import Path

import pytest

from barrel_lib.core.provenance import git_commit

from barrel_lib.method.decide import Setting
from barrel_lib.analysis.results import RESULTS_DIR
from barrel_lib.analysis.tables import ATTACKED_MAX_STEPS, Budget, check_parameters, defense_table, reward_table, shipped


@pytest.mark.parametrize("bad,match", [(dict(episodes=0), "episodes"), (dict(max_states=1.5), "max_states"),
                                       (dict(pgd_steps=True), "pgd_steps"), (dict(attacked_max_steps=-3), "attacked_max_steps")])
def test_a_bad_budget_stops_with_the_field_and_what_it_must_be(bad, match):
    with pytest.raises(ValueError, match=f"{match} must be a whole number of at least 1"):
        Budget(**bad)


def test_the_budget_caps_attacked_games_apart_and_keeps_all_states_when_asked():
    b = Budget(max_steps=100, attacked_max_steps=7, max_states=None)
    assert b.cap(Setting()) == 100 and b.cap(Setting(0.05)) == 7 and b.cap(Setting(recovery="mask")) == 100
    assert Budget().cap(Setting(0.1, "mask")) == ATTACKED_MAX_STEPS


def test_check_parameters_returns_the_budget_of_the_notebooks_parameters():
    b = check_parameters(game="MsPacman", eps=[0.1], episodes=3, pgd_steps=5, results_dir=None, cached_only=True)
    assert (b.episodes, b.pgd_steps, b.cached_only, b.max_states) == (3, 5, True, Budget().max_states)
    assert b.results_dir == RESULTS_DIR and check_parameters(results_dir="x").results_dir == Path("x")
    with pytest.raises(ValueError, match="max_states must be"):
        check_parameters(game="MsPacman", max_states=0)


def test_the_default_budget_finds_the_committed_cells():
    """The cells in data/results were computed before ``Budget`` existed: the keys must not have moved."""
    assert shipped("MsPacman", "bam_adv")
    cached = Budget(cached_only=True)
    t3 = defense_table("MsPacman", cached)
    assert (t3.status == "ours").all(), t3[t3.status != "ours"][["eps", "status"]]
    t2 = reward_table(["MsPacman"], cached, actions=["sampled"])
    assert (t2.status == "ours").all() and t2.regime.nunique() == 4


def test_random_play_is_one_cached_cell_per_game_and_cap(tmp_path):
    from barrel_lib.analysis.tables import random_cell

    b = Budget(episodes=2, attacked_max_steps=60, max_steps=40, results_dir=tmp_path)
    cell = random_cell("SpaceInvaders", b)
    assert cell["n_episodes"] == 2 and len(cell["scores"]) == 2 and cell["n_actions"] == 6
    assert max(cell["lengths"]) <= 60 and cell["key"]["policy"] == "uniform random"
    assert random_cell("SpaceInvaders", Budget(**{**b.__dict__, "cached_only": True})) == cell  # read back, not replayed
    assert random_cell("SpaceInvaders", Budget(**{**b.__dict__, "cached_only": True}), attacked=False) is None  # its own cap
    assert random_cell("SpaceInvaders", b, attacked=False)["max_steps"] == 40


def test_more_than_ten_games_are_played_in_blocks_and_reuse_the_first(tmp_path):
    """12 games are block 0 (the 10-game cell, seed 1000, its old file name) and block 1 (2 games from seed
    1010, a file of its own): the 10-game cell is not replayed, and the games of the two blocks differ."""
    import json

    from barrel_lib.analysis.tables import BLOCK, EVAL_SEED, game_blocks, random_cell

    assert game_blocks(30) == [(EVAL_SEED, BLOCK), (EVAL_SEED + 10, BLOCK), (EVAL_SEED + 20, BLOCK)]
    assert game_blocks(12) == [(EVAL_SEED, 10), (EVAL_SEED + 10, 2)] and game_blocks(3) == [(EVAL_SEED, 3)]
    b10 = Budget(episodes=10, attacked_max_steps=30, results_dir=tmp_path)
    ten = random_cell("SpaceInvaders", b10)
    folder = tmp_path / "cells" / "reward" / "SpaceInvaders"
    first = (folder / "random-30.json").read_text()
    twelve = random_cell("SpaceInvaders", Budget(**{**b10.__dict__, "episodes": 12}))
    assert (folder / "random-30.json").read_text() == first  # block 0 read back, not replayed
    more = json.loads((folder / "random-30-s1010.json").read_text())
    assert more["key"]["seed"] == 1010 and more["n_episodes"] == 2
    assert twelve["scores"] == ten["scores"] + more["scores"] and twelve["n_episodes"] == 12
    assert twelve["seed"] == [1000, 1010] and twelve["blocks"] == [ten["digest"], more["digest"]]
    assert abs(twelve["mean"] - sum(twelve["scores"]) / 12) < 1e-9
    (folder / "random-30-s1010.json").unlink()
    assert random_cell("SpaceInvaders", Budget(**{**b10.__dict__, "episodes": 12, "cached_only": True})) is None
    assert random_cell("SpaceInvaders", Budget(**{**b10.__dict__, "cached_only": True})) == ten


def test_the_committed_ten_game_cells_are_block_zero():
    """The shipped 10-game reward cells keep their keys under the block layout (nothing of them recomputes)."""
    from barrel_lib.method.decide import Setting
    from barrel_lib.analysis.tables import reward_cell

    cell = reward_cell("Breakout", "bam_adv", Setting(0.05), "sampled", Budget(cached_only=True))
    assert cell is not None and cell["n_episodes"] == 10 and cell["key"]["seed"] == 1000


def test_table1_reads_each_row_against_random_play():
    import numpy as np
    import pandas as pd

    from barrel_lib.analysis.tables import random_columns
    from barrel_lib.report.verdicts import against_random, summary_verdicts

    rand = {"mean": 100.0, "std": 10.0, "scores": [90.0, 110.0, 95.0, 105.0]}
    cols = random_columns([300.0, 310.0, 290.0, 305.0], [10.0, 12.0, 8.0, 11.0], rand)
    assert cols["recovery_over_random"] > 2 and cols["recovery_over_random_low"] > 1
    assert cols["baseline_over_random_high"] < 1
    assert against_random(cols["recovery_over_random_low"], cols["recovery_over_random_high"]) == "above random play"
    assert against_random(0.8, 1.3) == "not distinguishable from random play" and against_random(0.1, 0.2) == "below random play"
    assert "random play scored 0" in against_random(np.nan, np.nan)
    row = {"game": "SpaceInvaders", "actions": "sampled", "status": "ours", "best_baseline": "bam_adv",
           "recovery_mean": 303.0, "baseline_mean": 10.0, "ratio": 30.0, "ratio_ci_low": 25.0, "ratio_ci_high": 35.0,
           "paper_ratio": 1.02, "paper_recovery": 170.0, "paper_baseline": 166.5, "regimes_compared": 1, **cols}
    line = summary_verdicts(pd.DataFrame([row]))[0]
    assert "Random play in the same games scores 100.0" in line and "x1.70 and x1.67 of our random play" in line
    zero = {**row, **random_columns([3.0, 1.0], [0.0, 1.0], {"mean": 0.0, "std": 0.0, "scores": [0.0, 0.0]})}
    line = summary_verdicts(pd.DataFrame([zero]))[0]  # random play that scored nothing (short quick games)
    assert "not comparable with random play" in line and "xn/a and xn/a of our random play" in line


def test_action_shares_count_each_decision_over_the_same_states(tmp_path):
    from barrel_lib.method.envs import action_meanings
    from barrel_lib.analysis.tables import action_shares, shares_wide

    b = Budget(episodes=1, max_states=16, pgd_steps=2, results_dir=tmp_path)
    df = action_shares("MsPacman", b, eps=(0.1,))
    names = action_meanings("MsPacman")
    assert len(names) == 9 and names[0] == "NOOP"
    sums = df.groupby("decision").share.sum()
    assert set(sums.index) == {"clean", "attacked", "recovered"} and ((sums - 100).abs() < 1e-9).all()
    wide = shares_wide(df)
    assert list(wide.decision) == ["clean (every eps)", "attacked", "recovered"] and list(wide.columns[2:]) == names


def test_dropped_actions_tell_the_attack_from_the_recovery():
    import pandas as pd

    from barrel_lib.report.verdicts import dropped_actions

    def shares(eps, rows):
        return [{"eps": eps, "decision": d, "action": a, "share": s, "status": "ours"}
                for a, per in rows.items() for d, s in zip(("clean", "attacked", "recovered"), per)]

    df = pd.DataFrame(shares(0.01, {"FIRE": (30, 25, 0), "LEFT": (70, 75, 100)})
                      + shares(0.5, {"FIRE": (30, 0, 0), "LEFT": (70, 100, 100)}))
    lines = dropped_actions(df)
    assert lines[0].startswith("- **eps 0.01: recovery takes away** FIRE (30.0% clean, 25.0% attacked, 0.0% recovered)")
    assert "eps 0.5: the attack already took away** FIRE" in lines[1] and len(lines) == 2
    kept = pd.DataFrame(shares(0.01, {"FIRE": (30, 25, 20), "LEFT": (70, 75, 80)}))
    assert dropped_actions(kept)[0].startswith("- No action the clean agent takes")
    assert dropped_actions(pd.DataFrame([{"eps": 0.1, "status": "not trained yet"}])) == []


def test_table2_names_the_cells_below_random_play_ours_and_the_papers():
    import pandas as pd

    from barrel_lib.report.verdicts import random_floor_lines

    rand = pd.DataFrame([{"game": "SpaceInvaders", "mean": 170.0, "ci_low": 120.0, "ci_high": 220.0, "status": "ours"}])
    df = pd.DataFrame([{"game": "SpaceInvaders", "regime": "bam_adv", "env": env, "actions": "sampled", "mean": m,
                        "ci_low": m - 10, "ci_high": m + 10, "paper_mean": p, "status": "ours"}
                       for env, m, p in (("default", 400.0, 734.5), ("attacked", 20.0, 42.0))])
    line = random_floor_lines(df, rand)[0]
    assert "Ours clearly below it (sampled actions): BAM-CNN-Adv. attacked 20.0." in line
    assert line.endswith("The paper's means below it: BAM-CNN-Adv. attacked 42.0.")
    assert "paper" not in random_floor_lines(df.assign(mean=125.0, ci_high=135.0), rand, paper=False)[0]
    assert "below it (sampled actions): none." in random_floor_lines(df.assign(ci_high=125.0), rand)[0]


def test_a_state_cell_recomputed_is_the_same_cell_and_readings_cells_hold_entropies(tmp_path):
    import numpy as np

    from barrel_lib.analysis.tables import state_cell

    b = Budget(episodes=1, max_states=8, pgd_steps=3, results_dir=tmp_path)
    setting = Setting(0.05, "mask", 3)
    first = state_cell("MsPacman", "bam_adv", setting, b, readings=("mask", "literal"))
    for p in tmp_path.rglob("*.json"):
        p.unlink()
    torch_noise = __import__("torch").rand(5)  # the global generator moved on: the cell must not depend on it
    again = state_cell("MsPacman", "bam_adv", setting, b, readings=("mask", "literal"))
    assert again["attacked"] == first["attacked"] and again["linf"] == first["linf"] and len(torch_noise) == 5
    h, u = np.asarray(first["entropy_recovered_by/literal"]), np.log(9)
    assert len(h) == 8 and (h >= 0).all() and (h <= u + 1e-6).all() and (np.asarray(first["entropy_plain"]) <= u + 1e-6).all()


def test_table1s_evidence_gives_every_other_reading_with_its_verdict():
    import pandas as pd

    from barrel_lib.report.verdicts import table1_readings

    row = lambda reading, r, lo, hi: {"game": "MsPacman", "reading": reading, "status": "ours", "over_baseline": r,  # noqa: E731
                                      "over_baseline_low": lo, "over_baseline_high": hi}
    scores = pd.DataFrame([{"game": "MsPacman", "reading": "none (plain policy)", "status": "ours", "over_baseline": float("nan")},
                           row("mask", 1.48, 1.15, 1.87), row("mask-skip", 1.87, 1.38, 2.47), row("literal", 1.09, 0.78, 1.52)])
    assert table1_readings("ratio 1.48", scores, "MsPacman", "mask") == (
        "ratio 1.48; other readings: `mask-skip` x1.87 [1.38, 2.47] (reproduced), `literal` x1.09 [0.78, 1.52] (inconclusive)")
    assert table1_readings("r", scores, "Breakout", "mask") == "r" and table1_readings("r", None, "MsPacman", "mask") == "r"


def test_table1s_verdict_without_a_ratio_says_whether_the_recovered_agent_scored_anything():
    import pandas as pd

    from barrel_lib.report.verdicts import Verdict, table1_claim

    row = lambda **kw: pd.Series({"game": "Breakout", "actions": "sampled", "regimes_compared": 4, "paper_ratio": 4.2,  # noqa: E731
                                  "ratio_ci_low": float("nan"), "ratio_ci_high": float("nan"), **kw})
    c = table1_claim(row(ratio=float("nan"), recovery_mean=0.0))  # 0 / 0: beats nothing (a zero baseline)
    assert c.verdict == Verdict.CONTRADICTED and "scored 0 in every game" in c.evidence and "nan" not in c.evidence
    assert table1_claim(row(ratio=float("inf"), recovery_mean=3.5)).verdict == Verdict.INCONCLUSIVE
    assert table1_claim(row(ratio=1.5, ratio_ci_low=1.1, ratio_ci_high=2.0, recovery_mean=9.0)).verdict == Verdict.REPRODUCED
    c = table1_claim(row(ratio=1.4, ratio_ci_low=0.95, ratio_ci_high=1.95, recovery_mean=9.0))
    assert c.verdict == Verdict.INCONCLUSIVE and c.row()["paper_in_interval"] == "no" and "about" in c.evidence
    assert table1_claim(row(ratio=0.5, ratio_ci_low=0.3, ratio_ci_high=0.8, recovery_mean=9.0)).verdict == Verdict.CONTRADICTED
    assert not table1_claim(row(actions="argmax", ratio=1.5, ratio_ci_low=1.1, ratio_ci_high=2.0, recovery_mean=9.0)).counted


def test_table1s_claim_against_some_of_the_baselines_can_be_contradicted_not_reproduced():
    """With one of the four baselines trained (the 10M column today), a ratio clearly above 1 says nothing of the
    best baseline (another may score more); one clearly below 1 already loses to it."""
    import pandas as pd

    from barrel_lib.report.verdicts import Verdict, table1_claim

    row = lambda **kw: pd.Series({"game": "MsPacman", "actions": "sampled", "regimes_compared": 1, "paper_ratio": 1.36,  # noqa: E731
                                  "recovery_mean": 500.0, **kw})
    above = table1_claim(row(ratio=1.5, ratio_ci_low=1.1, ratio_ci_high=2.0))
    assert above.verdict == Verdict.NOT_TRAINED and "1 of 4 baselines (the others not trained yet" in above.evidence
    assert table1_claim(row(ratio=0.5, ratio_ci_low=0.3, ratio_ci_high=0.8)).verdict == Verdict.CONTRADICTED
    assert table1_claim(row(ratio=0.9, ratio_ci_low=0.7, ratio_ci_high=1.2)).verdict == Verdict.NOT_TRAINED
    assert table1_claim(row(ratio=1.5, ratio_ci_low=1.1, ratio_ci_high=2.0, regimes_compared=4)).verdict == Verdict.REPRODUCED

# Replaying an agent's state games takes 20-40 s here, and the agents with state cells grow with the queue: each
# game's test replays REPLAYED_REGIMES of them, drawn anew per commit (seeded by its hash, so a failure comes back
# on that commit); BARREL_REPLAY_ALL=1 replays every one.
REPLAYED_REGIMES = 2


def replayed_regimes(regimes: list[str], seed: str) -> list[str]:
    from sampling import replayed

    return replayed(regimes, REPLAYED_REGIMES, seed)


def test_the_replayed_regimes_change_with_the_commit_and_cover_all_over_commits():
    regimes = ["bam", "bam_adv", "nature", "nature_adv", "bam_adv-bamproduct"]
    draws = {tuple(replayed_regimes(regimes, f"commit {i}")) for i in range(30)}
    assert all(len(d) == REPLAYED_REGIMES for d in draws) and set().union(*draws) == set(regimes)


def _state_cell_games() -> list[str]:
    return sorted(p.name for p in (RESULTS_DIR / "cells" / "defense").glob("*") if p.is_dir())


@pytest.mark.parametrize("game", _state_cell_games())
def test_committed_state_cells_hold_the_states_that_todays_code_plays(game):
    """A state cell's cache key names the agent, the setting and the state budget, not the code that played
    the games: cells computed from another play (MsPacman's Table 3 once was) would be served as if current.
    Replays the clean games of a sample of the agents (``replayed_regimes``) once and checks every committed cell of it (by its key's regime: a cell
    name's prefix may be another agent's, ``bam_adv-bamproduct``), at each state count, holds the same states
    (the game each belongs to) and the same clean actions on them."""
    import json

    from barrel_lib.training.checkpoints import load_model
    from barrel_lib.method.decide import decide
    from barrel_lib.analysis.tables import agent_key, defense_states, thinned

    cells = [{**json.loads(p.read_text()), "file": p.name} for p in sorted((RESULTS_DIR / "cells" / "defense" / game).glob("*.json"))]
    stale, regimes = [], replayed_regimes(sorted({c["key"]["regime"] for c in cells}), git_commit())
    cells = [c for c in cells if c["key"]["regime"] in regimes]
    for regime in regimes:
        mine = [c for c in cells if c["key"]["regime"] == regime]
        (episodes,) = {c["key"]["episodes"] for c in mine}
        states, games = defense_states(game, episodes, None, regime)
        policy, _ = load_model(game, regime)
        agent = agent_key(game, regime)
        for m in sorted({c["key"]["max_states"] for c in mine}):
            pick = thinned(len(states), m)
            clean = decide(policy, states[pick], Setting()).clean.argmax(1).numpy().tolist()
            for c in (c for c in mine if c["key"]["max_states"] == m):
                if {k: c["key"].get(k) for k in agent} != agent or c["game"] != games[pick].tolist() or c["clean"] != clean:
                    stale.append(f"{c['file']} (computed {c['provenance']['date'][:10]} on {c['provenance']['cpu']})")
    assert regimes and not stale, (
        f"{len(stale)} of {len(cells)} committed {game} state cells ({', '.join(regimes)}) do not hold the states "
        f"today's code plays: {', '.join(stale[:5])}. Delete them and rebuild their pages "
        f"(python -m barrel_lib.book --game {game} --no-html) to recompute them.")


def test_precompute_games_fills_every_game_cell_tables_1_and_2_read(tmp_path):
    """After ``precompute_games``, Tables 1 and 2 and the random floor render from the cache alone (cached-only:
    a missing cell would be a row "not computed yet")."""
    from dataclasses import replace

    from barrel_lib.analysis.tables import precompute_games, random_table, summary_table

    b = Budget(episodes=1, max_steps=30, attacked_max_steps=20, pgd_steps=2, results_dir=tmp_path)
    said = []
    precompute_games(["Breakout"], b, actions=["argmax"], log=said.append)
    assert said == ["Breakout: random play", "Breakout: Table 2, argmax", "Breakout: Table 1, argmax"]
    cached = replace(b, cached_only=True)
    for table in (reward_table(["Breakout"], cached, actions=["argmax"]), summary_table(["Breakout"], cached, actions="argmax"),
                  random_table(["Breakout"], cached)):
        assert (table.status == "ours").all(), table
    assert (reward_table(["Breakout"], cached, actions=["sampled"]).status == "not computed yet").all()
    from barrel_lib.analysis.tables import missing_games

    assert missing_games(["Breakout"], b, actions=["argmax"]) == {"Breakout": 0}
    shipped = reward_table(["Breakout"], cached, actions=["sampled"])
    assert missing_games(["Breakout"], b, actions=["sampled"]) == {"Breakout": len(shipped) + 1}  # Table 2's rows and Table 1's


def test_blocks_join_and_a_block_from_before_lengths_were_recorded_leaves_the_lengths_out():
    from barrel_lib.analysis.tables import join_blocks

    def block(seed, scores, lengths=True):
        return {"key": {"seed": seed, "episodes": len(scores)}, "scores": scores, "n_episodes": len(scores), "digest": str(seed),
                "provenance": {}, "truncated": 1, **({"lengths": [100] * len(scores)} if lengths else {})}

    both = join_blocks([block(1000, [1.0, 3.0]), block(1010, [5.0, 7.0])])
    assert both["scores"] == [1.0, 3.0, 5.0, 7.0] and both["mean"] == 4.0 and both["lengths"] == [100] * 4
    assert both["truncated"] == 2 and both["key"]["seed"] == [1000, 1010] and both["blocks"] == ["1000", "1010"]
    old = join_blocks([block(1000, [1.0, 3.0], lengths=False), block(1010, [5.0, 7.0])])
    assert old["n_episodes"] == 4 and "lengths" not in old
    assert join_blocks([block(1000, [1.0]), None]) is None


def test_tables_1_and_2_are_committed_at_their_notebooks_default_of_30_games():
    """Issue 36: Tables 1 and 2 play 30 games a cell by default; the committed tables are computed so, every row."""
    import pandas as pd

    from barrel_lib.analysis.results import Status, Tables
    from barrel_lib.report.params import defaults

    t = Tables(RESULTS_DIR)
    for notebook, table in (("reward_table", "table2"), ("summary_table", "table1")):
        assert defaults(notebook)["episodes"] == 30
        assert t.parameters(table)["episodes"] == 30, f"{table} was computed at another count: re-render {notebook}"
    t2 = pd.read_csv(RESULTS_DIR / "table2_reward.csv")
    ours = t2[t2.status == Status.OURS.value]
    assert len(ours) and (ours.n == 30).all()
