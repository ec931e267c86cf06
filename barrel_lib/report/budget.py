"""Does it depend on the training budget? The measures the paper's claims stand on, along one training run.

The run is the registry's training line that keeps snapshots (``TRAINING``: MsPacman BAM-CNN-Adv., 10M steps, its
schedules annealed over 10M as the RL Zoo's): its snapshot agents (its state at 2M, 4M, 6M and 8M steps, exported as
a shipped agent is) and its end, beside its 2M twin (the same cell trained 2M steps with its schedules annealed over
2M: the agent every other page of the book uses). Each measure is computed by the cell its page computes it with
(same key, same cache), so the twin's points are those pages' numbers:

- the clean score with sampled and with argmax actions (Table 2's clean cells, ``Budget.episodes`` games);
- Table 3's successful attacks and Reversed-TOP-1 at eps 0.01 and 0.05 (each agent on its own clean play's states,
  as Table 3 takes them);
- the attention maps' contrast and mean |2M - 1| on clean states (the attention page's cells: every agent on the
  twin's states, so the maps are compared on the same screens);
- Figure 2's share of the perturbation kept after recovery (its page's cells, on the twin's states);
- at the run's end, Table 1's ratio: the recovered score under attack over the best attacked baseline trained to
  the same budget;
- recovery in play at eps ``PLAY_EPS`` (``play_along_run``): every point's game score under PGD without and with
  recovery, and their ratio (the recovery-in-play page's cells, so the twin's rows are that page's).

Every measure keeps its per-game (or per-state) values, so the change from the run's first point to its last has
an interval of its own (``change``); ``findings.budget_findings`` reads it against the paper's number.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np
import pandas as pd

from barrel_lib.analysis.beyond import PLAIN_READING, small_budget_scores
from barrel_lib.analysis.results import Status
from barrel_lib.analysis.tables import (NOT_COMPUTED, Budget, best_attacked_baseline, cell_decisions, defense_cell,
                                        missing_row, reward_cell, shipped, state_source, summary_table)
from barrel_lib.analysis.uncertainty import games_ci, games_diff_ci
from barrel_lib.core import paper
from barrel_lib.core.registry import REGIMES, TRAINING, Trained
from barrel_lib.method.decide import Setting
from barrel_lib.method.metrics import METRICS
from barrel_lib.report.figures import attention_cell, kept_cell, kept_frame
from barrel_lib.report.verdicts import CONTRAST, KEPT_BAR, POLARIZED
from barrel_lib.training.config import TrainConfig

RUN_SERIES = "the 10M run"  # the run's snapshots and its end
TWIN_SERIES = "its 2M twin"  # the same cell trained 2M steps (schedules annealed over 2M)
MAP_EPISODES, MAP_STATES = 10, 512  # the attention page's defaults: its cells serve the twin's points
KEPT_EPISODES, KEPT_STATES, KEPT_EPS = 2, 64, 0.1  # Figure 2's measure as its page computes it (the figure's eps)
TABLE3_EPS = (0.01, 0.05)
PLAY_EPS = 0.01  # recovery in play along the run: Table 3's smaller epsilon, where recovery restores decisions
EVERY_READING = "every reading"  # the reading of a play row whose agent is not trained yet (one row for all readings)


@dataclass(frozen=True)
class Point:
    """One agent along the run: its training steps, its shipped cell's name and the series it belongs to."""

    steps: int
    regime: str
    series: str


def run_config(game: str = "MsPacman", regime: str = "bam_adv") -> TrainConfig:
    """The registry's training line of ``game``/``regime`` that keeps snapshots: the run this chapter follows."""
    for entry in TRAINING:
        cfg = TrainConfig(**entry)
        if cfg.game == game and cfg.regime == regime and cfg.snapshots:
            return cfg
    raise ValueError(f"no training line of {game} {regime} keeps snapshots (registry.TRAINING); the budget chapter follows "
                     f"one: {', '.join(sorted({TrainConfig(**e).game + ' ' + TrainConfig(**e).regime for e in TRAINING if e.get('snapshots')}))}")


def points(game: str = "MsPacman", regime: str = "bam_adv") -> list[Point]:
    """The twin, then the run's snapshots and its end, in steps."""
    cfg = run_config(game, regime)
    twin = TrainConfig(game=cfg.game, arch=cfg.arch, adversarial=cfg.adversarial, seed=cfg.seed)
    return [Point(twin.timesteps, twin.name, TWIN_SERIES),
            *(Point(s, cfg.snapshot_checkpoint(s).stem, RUN_SERIES) for s in cfg.snapshots),
            Point(cfg.timesteps, cfg.name, RUN_SERIES)]


def page_agents(game: str = "MsPacman", regime: str = "bam_adv") -> list[str]:
    """Every agent the chapter reads: the twin, the run's snapshots and end, and Table 1's baselines at the run's budget."""
    cfg = run_config(game, regime)
    suffix = cfg.name[len(cfg.regime):]
    return list(dict.fromkeys([p.regime for p in points(game, regime)] + [f"{r}{suffix}" for r in REGIMES]))


@dataclass(frozen=True)
class Sample:
    """A measure's raw values on one agent: per game (a score) or per state (a flag, a map's contrast), with the
    game each came from; ``statistic`` makes the measure of them, and the interval resamples games."""

    values: np.ndarray
    groups: np.ndarray
    statistic: Callable[[np.ndarray], float] = np.mean

    @property
    def estimate(self) -> float:
        return float(self.statistic(self.values))

    def interval(self) -> tuple[float, float]:
        return games_ci(self.values, self.groups, self.statistic)


def change(first: Sample, last: Sample) -> tuple[float, float, float]:
    """``last``'s measure minus ``first``'s with its 95% interval (the games of each agent resampled apart: two
    agents' games are not pairs)."""
    lo, hi = games_diff_ci(last.values, last.groups, first.values, first.groups, last.statistic)
    return last.estimate - first.estimate, lo, hi


@dataclass(frozen=True)
class Measure:
    """One line of the chapter: its label, the unit of its axis, the paper's number (None: the paper gives
    none, and ``bar`` is ours, declared on the readings page, with ``claimed`` the side of it the paper's words
    put the measure on) and how its ``Sample`` comes from one agent (None: not computed yet, a cached-only render)."""

    name: str
    unit: str
    sample: Callable[[str, str, Budget, dict[str, Any]], Sample | None]
    paper: float | None = None
    bar: float | None = None
    claimed: str | None = None
    digits: int = 1  # decimals the page shows it with


def _score(actions: str):
    def sample(game: str, regime: str, budget: Budget, _: dict[str, Any]) -> Sample | None:
        cell = reward_cell(game, regime, Setting(), actions, budget)
        return None if cell is None else Sample(np.asarray(cell["scores"], float), np.arange(len(cell["scores"])))
    return sample


def _table3(metric: str, eps: float):
    def sample(game: str, regime: str, budget: Budget, shared: dict[str, Any]) -> Sample | None:
        states_budget = shared["state_budget"]
        states = shared.setdefault(("states", regime), state_source(game, regime, states_budget))
        cell = defense_cell(game, eps, states_budget, "mask", regime, states)
        if cell is None:
            return None
        return Sample(100.0 * METRICS[metric](cell_decisions(cell)).astype(float), np.asarray(cell["game"]))
    return sample


def _attention(key: str, statistic):
    def sample(game: str, regime: str, budget: Budget, shared: dict[str, Any]) -> Sample | None:
        episodes, n = shared["maps"]
        cell = attention_cell(game, regime, None, episodes, n, _twin_states(game, shared, "attention"),
                              budget.results_dir, state_regime=shared["twin"], cached_only=budget.cached_only)
        return None if cell is None else Sample(np.asarray(cell[key], float), np.asarray(cell["game"]), statistic)
    return sample


def _kept(game: str, regime: str, budget: Budget, shared: dict[str, Any]) -> Sample | None:
    cell = kept_cell(game, KEPT_EPS, "mask", shared["kept"][1], budget.results_dir, _twin_states(game, shared, "kept"),
                     regime=regime, cached_only=budget.cached_only)
    if cell is None:
        return None
    kept = kept_frame(cell).kept.to_numpy()
    return Sample(kept, np.arange(len(kept)), np.median)  # one game's states are few (64 of 2 games): states resampled


def _twin_states(game: str, shared: dict[str, Any], what: str):
    """The twin's clean states the attention and Figure 2 cells are computed on (collected once, if a cell is missing)."""
    from barrel_lib.analysis.tables import defense_states

    episodes, n = shared["maps" if what == "attention" else "kept"]
    if (what, "states") not in shared:
        memo: dict[str, Any] = {}
        shared[(what, "states")] = lambda: memo.setdefault("s", defense_states(game, episodes, n, regime=shared["twin"]))
    return shared[(what, "states")]


def measures(game: str, regime: str = "bam_adv") -> list[Measure]:
    """The chapter's measures of ``game``'s ``regime``, with the paper's numbers for it."""
    t2 = paper.table2().set_index(["game", "regime", "env"])["mean"]
    t3 = paper.table3().set_index(["game", "metric", "eps"])["value"]
    clean = float(t2.get((game, regime, "default"), np.nan))
    out = [Measure("clean score, sampled actions", "mean game score", _score("sampled"), clean),
           Measure("clean score, argmax actions", "mean game score", _score("argmax"), clean)]
    for metric in ("successful_attacks", "reversed_top1"):
        for e in TABLE3_EPS:
            out.append(Measure(f"{paper.METRIC_LABELS[metric].lstrip('% ')} at eps {e:g}", "% of states", _table3(metric, e),
                               float(t3.get((game, metric, e), np.nan))))
    out += [Measure("attention contrast of clean maps (median)", "top - bottom 10% of a map", _attention("contrast_per_state", np.median),
                    bar=CONTRAST, claimed="above", digits=3),
            Measure("mean |2M - 1| of clean maps", "mean over states", _attention("polarization_per_state", np.mean),
                    bar=POLARIZED, claimed="above", digits=3),
            Measure(f"Figure 2: share of the perturbation kept at eps {KEPT_EPS:g} (median)", "after / before recovery", _kept,
                    bar=KEPT_BAR, claimed="below", digits=3)]
    return out


def budget_samples(game: str = "MsPacman", budget: Budget = Budget(episodes=30), state_budget: Budget | None = None,
                   regime: str = "bam_adv", which: list[str] | None = None, maps: tuple[int, int] = (MAP_EPISODES, MAP_STATES),
                   kept_states: int = KEPT_STATES) -> tuple[pd.DataFrame, dict[tuple[str, str], Sample]]:
    """Every measure (``which``: by name, default all) at every point of the run and its twin: one row each
    (the measure with its 95% interval, the paper's number or our bar; a point not trained yet or not computed
    says so), and the samples by ``(measure, agent)`` for ``budget_changes``. ``budget``: the score cells';
    ``state_budget``: Table 3's state cells' (default: Table 3's page's, 2000 states of 10 games, ``budget``'s
    cache, attack and cached_only); ``maps``: the clean games and states of the twin the attention maps are measured
    on (the attention page's), ``kept_states``: the states of two games Figure 2's measure takes (its page's)."""
    pts = points(game, regime)
    if state_budget is None:
        state_budget = replace(budget, episodes=Budget.episodes, max_states=Budget.max_states)
    shared: dict[str, Any] = {"twin": pts[0].regime, "state_budget": state_budget, "maps": tuple(maps),
                              "kept": (KEPT_EPISODES, kept_states)}
    rows, samples = [], {}
    for m in measures(game, regime):
        if which is not None and m.name not in which:
            continue
        for p in pts:
            base = {"game": game, "measure": m.name, "unit": m.unit, "steps": p.steps, "agent": p.regime, "series": p.series,
                    "run": p.series == RUN_SERIES, "paper": m.paper, "our_bar": m.bar, "claimed": m.claimed,
                    "digits": m.digits}
            if not shipped(game, p.regime):
                rows.append({**base, **missing_row(game, p.regime)})
                continue
            if p.series == TWIN_SERIES and not shipped(game, pts[0].regime):
                continue
            s = m.sample(game, p.regime, budget, shared)
            if s is None:
                rows.append({**base, **NOT_COMPUTED})
                continue
            lo, hi = s.interval()
            samples[(m.name, p.regime)] = s
            rows.append({**base, "value": s.estimate, "ci_low": lo, "ci_high": hi, "n": len(s.values),
                         "n_games": len(np.unique(s.groups)), "status": Status.OURS})
    return pd.DataFrame(rows), samples


def with_text(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with each point's measure and the paper's number (or our bar) as the page shows them, to the measure's
    own decimals (a score to one, a map's contrast to three): ``shown`` and ``reference``."""
    if "value" not in df:
        return df.assign(shown=None, reference=None)

    def shown(r) -> str | None:
        if r.value != r.value:
            return None
        d = int(r.digits)
        return f"{r.value:,.{d}f} [{r.ci_low:,.{d}f}, {r.ci_high:,.{d}f}]"

    def reference(r) -> str:
        if r.paper == r.paper and r.paper is not None:
            return f"paper {r.paper:g}"
        return f"our bar {r.our_bar:g} ({r.claimed})" if r.our_bar == r.our_bar and r.our_bar is not None else ""

    return df.assign(shown=[shown(r) for r in df.itertuples()], reference=[reference(r) for r in df.itertuples()])


def budget_changes(df: pd.DataFrame, samples: dict[tuple[str, str], Sample]) -> pd.DataFrame:
    """Per measure, its change along the run from the first computed point to the last (with its interval), and
    the twin against the run's point at the same steps: what the budget's schedules change at equal steps."""
    rows = []
    ours = df[df.get("status") == Status.OURS] if "status" in df else df.iloc[0:0]
    for name, g in ours.groupby("measure", sort=False):
        run = g[g.run.astype(bool)].sort_values("steps")
        twin = g[~g.run.astype(bool)]
        base = {"measure": name, **{k: g[k].iloc[0] for k in ("paper", "our_bar", "claimed", "digits")}}
        if len(run) >= 2:
            a, b = run.iloc[0], run.iloc[-1]
            d, lo, hi = change(samples[(name, a.agent)], samples[(name, b.agent)])
            rows.append({**base, "comparison": "along the run", "from_steps": a.steps, "to_steps": b.steps, "first": a.value,
                         "last": b.value, "change": d, "change_low": lo, "change_high": hi})
        if len(twin) and len(run):
            same = run[run.steps == twin.steps.iloc[0]]
            if len(same):
                a, b = twin.iloc[0], same.iloc[0]
                d, lo, hi = change(samples[(name, a.agent)], samples[(name, b.agent)])
                rows.append({**base, "comparison": "the run at the twin's steps, minus the twin", "from_steps": a.steps,
                             "to_steps": b.steps, "first": a.value, "last": b.value, "change": d, "change_low": lo,
                             "change_high": hi})
    return pd.DataFrame(rows)


def table1_at_budget(game: str = "MsPacman", budget: Budget = Budget(episodes=30), regime: str = "bam_adv",
                     eps: float = paper.TABLE2_EPSILON, actions: str = "sampled") -> pd.DataFrame:
    """Table 1 at the run's budget (``tables.summary_table`` at the run's training): each of the game's four regimes
    trained to that budget under attack (a regime not trained yet is a row saying so), then the run's final agent
    with ``mask`` recovery and its ratio over the best of them."""
    cfg = run_config(game, regime)
    trained = Trained(cfg.timesteps, cfg.seed)
    _, attacked = best_attacked_baseline(game, budget, eps, actions, trained)
    rows = []
    for r in REGIMES:
        name = trained.name(r)
        base = {"game": game, "agent": name, "setting": "attacked"}
        cell = attacked.get(r)
        rows.append({**base, **missing_row(game, name)} if not shipped(game, name) else {**base, **NOT_COMPUTED} if cell is None
                    else {**base, "value": float(np.mean(cell["scores"])), "status": Status.OURS})
    s = summary_table([game], budget, eps, "mask", actions, trained).iloc[0]
    if s.status == Status.OURS:
        rows.append({"game": game, "agent": cfg.name, "setting": "attacked, mask recovery", "value": s.recovery_mean,
                     "best_baseline": trained.name(s.best_baseline), "ratio": s.ratio, "ratio_low": s.ratio_ci_low,
                     "ratio_high": s.ratio_ci_high, "paper_ratio": s.paper_ratio, "baselines": int(s.regimes_compared),
                     "status": Status.OURS})
    elif shipped(game, cfg.name):
        rows.append({"game": game, "agent": cfg.name, "setting": "attacked, mask recovery", **NOT_COMPUTED})
    return pd.DataFrame(rows)


def play_along_run(game: str = "MsPacman", budget: Budget = Budget(episodes=30), regime: str = "bam_adv",
                   eps: float = PLAY_EPS, readings=("mask",), actions: str = "sampled") -> pd.DataFrame:
    """Recovery in play at every point of the run and its twin: each agent's games with every step attacked by
    L-inf PGD at ``eps``, plain and with each reading, and the recovered score over the plain one with its 95%
    interval (``beyond.small_budget_scores`` with that agent and no other: the same cells as the recovery-in-play
    page, so the twin's rows are its numbers), first the same games with no attack, plain and recovered (eps None:
    recovery's cost where there is nothing to recover). A point not trained yet is a row saying so."""
    frames = []
    for p in points(game, regime):
        base = {"steps": p.steps, "series": p.series, "run": p.series == RUN_SERIES}
        if not shipped(game, p.regime):
            frames.append(pd.DataFrame([{"game": game, "regime": p.regime, "eps": eps, "actions": actions,
                                         "reading": EVERY_READING, **base, **missing_row(game, p.regime)}]))
            continue
        df = small_budget_scores(game, budget, [eps], readings, actions, None, agent=p.regime, baseline=None, random=False)
        frames.append(df.assign(**base))
    return pd.concat(frames, ignore_index=True)


def play_points(play: pd.DataFrame) -> pd.DataFrame:
    """``play_along_run``'s recovered rows as points of the chapter's figure: per reading, the recovered score over
    the plain one at each point, with its interval, against 1 (no gain) as our bar."""
    from barrel_lib.analysis.results import eps_label

    rec = play[play.reading.notna() & ~play.reading.isin([PLAIN_READING, EVERY_READING]) & play.eps.notna()] \
        if "reading" in play else play.iloc[0:0]  # attacked rows: the clean ones are recovery's cost, not its gain
    rows = []
    for r in rec.to_dict("records"):
        ok = r.get("status") == Status.OURS and pd.notna(r.get("over_plain"))
        rows.append({"game": r["game"], "measure": f"in play at eps {eps_label(r['eps'])}: {r['reading']} over plain",
                     "unit": "recovered score / plain score", "steps": r["steps"], "agent": r["regime"], "series": r["series"],
                     "run": r["run"], "paper": None, "our_bar": 1.0, "claimed": "above", "digits": 2,
                     **({"value": r["over_plain"], "ci_low": r["over_plain_low"], "ci_high": r["over_plain_high"],
                         "status": Status.OURS} if ok else {"status": r.get("status", Status.NOT_COMPUTED)})})
    return pd.DataFrame(rows)


def main(argv: list[str] | None = None) -> pd.DataFrame:
    """``python -m barrel_lib.report.budget``: the chapter's measures at every point of the run (``budget_samples``,
    the notebook's own call with the defaults of its parameters cell), computing the cells the cache lacks, without
    the page and its games in play. A newly exported snapshot gets its state and clean cells this way; the page is
    then rendered from the cache (``python -m barrel_lib.book --only beyond_budget``)."""
    import argparse

    from barrel_lib.report.params import setup

    ap = argparse.ArgumentParser(prog="python -m barrel_lib.report.budget", description=main.__doc__.split("\n\n")[0])
    ap.add_argument("--measure", action="append", metavar="NAME",
                    help="only this measure, by its name on the page (repeat for several; default every one)")
    ap.add_argument("--cached-only", action="store_true", help="compute nothing: show what data/results holds")
    a = ap.parse_args(argv)
    ns: dict[str, Any] = {"cached_only": a.cached_only}
    budget = setup("budget", ns)  # the parameters cell's defaults, checked as the notebook checks them
    names = [m.name for m in measures(ns["game"], ns["regime"])]
    unknown = [n for n in a.measure or [] if n not in names]
    if unknown:
        ap.error(f"--measure {', '.join(map(repr, unknown))}: no such measure; the chapter's measures: "
                 + "; ".join(map(repr, names)))
    state_budget = replace(budget, episodes=ns["state_episodes"], max_states=ns["max_states"])
    df, _ = budget_samples(ns["game"], budget, state_budget, ns["regime"], which=a.measure,
                           maps=(ns["map_episodes"], ns["map_states"]), kept_states=ns["kept_states"])
    return with_text(df)


if __name__ == "__main__":
    from barrel_lib.report import budget as chapter  # the package's module, not this __main__ copy

    shown = chapter.main()
    print(shown[[c for c in ("measure", "agent", "steps", "shown", "reference", "status") if c in shown]].to_string())
