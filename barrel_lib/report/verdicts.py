"""Every rule a claim of the paper is judged by, and the claims, computed from our tables and cells.

A claim is a quantity with a direction, judged on its 95% interval (bootstrap over evaluation games):
reproduced where the interval lies on the claimed side of its bar, contradicted where it lies on the other,
inconclusive where it spans the bar (``judge``; a claim of no cost: ``judge_no_cost``); not yet trained or
not computed where its agents or cells are missing. The claims page and every page's verdict lines
(``claim_line``) use the same rules; all of it is for one training seed.

The chapters beyond the paper judge no claim of the paper; what they found is said in ``findings``, read by
the rules here (a score ratio against 1: ``ratio_verdict``; two intervals against each other:
``compare_intervals``; the attack suite's ``SUITE_GAP``).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
import pandas as pd

from barrel_lib.core import paper
from barrel_lib.core.paper import REGIME_LABELS, METRIC_LABELS
from barrel_lib.core.registry import Trained
from barrel_lib.analysis.results import Status, Tables, computed_rows
from barrel_lib.analysis.uncertainty import Runs


def _fmt(x: float, d: int = 1) -> str:
    return "n/a" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{x:.{d}f}"


def paper_number(x: float) -> str:
    """A number of the paper's as it prints it (its tables give up to three decimals: 0.045, 34.627)."""
    return "n/a" if x is None or x != x else f"{round(float(x), 3):g}"


# ---------------------------------------------------------------- the rules every claim is judged by


class Verdict(str, Enum):
    """What the interval of a claim's quantity says of the claim."""

    REPRODUCED = "reproduced"  # the interval lies on the claimed side of the bar
    CONTRADICTED = "contradicted"  # it lies on the other side (a claim of no cost: the cost's interval excludes 0)
    INCONCLUSIVE = "inconclusive"  # it spans the bar
    NOT_TRAINED = "not yet trained"  # an agent the claim needs is not shipped
    NOT_COMPUTED = "not computed yet"  # its cells are not in the results folder


JUDGED = (Verdict.REPRODUCED, Verdict.CONTRADICTED, Verdict.INCONCLUSIVE)
# Bars that are ours, not the paper's (each declared on the readings page, with the value that flips its verdict)
NO_COST_MARGIN = 0.10  # "no drop of performance": a loss of at most 10% of the reference agent's clean mean
MOST = 50.0  # "switch the selected action in most cases": more than half of the states
KEEPS_DECISIONS = 90.0  # Figure 2's "retaining all necessary information": recovery keeps >= 90% of clean actions
KEPT_BAR = 0.75  # Figure 2's "a significant part" of the perturbation removed: at most 3/4 of it kept (median)
MARGINAL = 1.25  # our bar for "marginal" inference time: at most 1.25x a Nature-CNN forward pass
POLARIZED = 0.8  # "highly polarized" maps, read as values near 0 or 1: mean |2M - 1| above 0.8
CONTRAST = 0.5  # "very high contrast between high- and low-attention areas": top-10% minus bottom-10% mean of a map above 0.5
FEW_RESTORED = 5.0  # % of states: a Reversed-TOP-1 below it restores almost no decisions (a note, not a bar)
SUITE_GAP = 1.0  # points of actions changed by which the worst of the attack suite must exceed PGD-40 to count as stronger


def judge(low: float, high: float, bar: float = 0.0, side: str = "above") -> Verdict:
    """The verdict on a claim that a quantity lies ``side`` ("above" or "below") ``bar``, from its 95% interval.
    A degenerate interval at the bar (the quantity is the bar in every replicate: no gain measured exactly)
    contradicts a claim of a gain."""
    if low != low or high != high:
        return Verdict.INCONCLUSIVE
    if side == "below":
        low, high, bar = -high, -low, -bar
    if low > bar:
        return Verdict.REPRODUCED
    if high < bar or low == high == bar:
        return Verdict.CONTRADICTED
    return Verdict.INCONCLUSIVE


def judge_no_cost(low: float, high: float, margin: float) -> Verdict:
    """The verdict on a claim of no cost, from the interval of (with - without): contradicted where it excludes 0
    on the side of a loss, reproduced where it excludes a loss of more than ``margin``, inconclusive between."""
    if low != low or high != high:
        return Verdict.INCONCLUSIVE
    if high < 0:
        return Verdict.CONTRADICTED
    return Verdict.REPRODUCED if low >= -margin else Verdict.INCONCLUSIVE


def all_of(verdicts: list[Verdict], pending: Verdict | None = None) -> Verdict:
    """A claim over several settings ("in any case", "every agent"): contradicted if any is, reproduced if all are.
    ``pending``: the verdict of the settings not judged yet (their agent not trained, their cells not computed), where
    some are; one contradicting setting still decides the claim, but the settings judged cannot reproduce it."""
    if not verdicts:
        return pending or Verdict.NOT_TRAINED
    if Verdict.CONTRADICTED in verdicts:
        return Verdict.CONTRADICTED
    if pending is not None:
        return pending
    return Verdict.REPRODUCED if all(v == Verdict.REPRODUCED for v in verdicts) else Verdict.INCONCLUSIVE


def any_of(verdicts: list[Verdict], pending: Verdict | None = None) -> Verdict:
    """A claim that something can happen ("can improve"): reproduced if any setting shows it, contradicted if all
    contradict it. ``pending``: as in ``all_of``; one reproducing setting still decides the claim, but the settings
    judged cannot contradict it."""
    if not verdicts:
        return pending or Verdict.NOT_TRAINED
    if Verdict.REPRODUCED in verdicts:
        return Verdict.REPRODUCED
    if pending is not None:
        return pending
    return Verdict.CONTRADICTED if all(v == Verdict.CONTRADICTED for v in verdicts) else Verdict.INCONCLUSIVE


def games_needed(n: int, estimate: float, low: float, high: float, bar: float = 0.0) -> int | None:
    """About how many games an inconclusive interval would need to leave the bar at the observed effect: the
    interval's reach from the estimate toward the bar shrinks as 1/sqrt(games) until it no longer reaches the bar.
    The side toward the bar, not the half-width: a ratio's bootstrap interval is skewed, and its half-width can be
    shorter than the effect while the interval still holds the bar (it would then ask for fewer games than it has).
    None where the effect is 0 or not a number."""
    effect = abs(estimate - bar)
    reach = (high - estimate) if bar > estimate else (estimate - low)
    if not n or effect != effect or reach != reach or effect == 0:
        return None
    return int(np.ceil(n * (reach / effect) ** 2))


def in_interval(value: float, low: float, high: float) -> str:
    """Whether the paper's number lies in our interval: yes / no, or empty where either is missing."""
    if value is None or value != value or low != low or high != high:
        return ""
    return "yes" if low <= value <= high else "no"


def compare_intervals(a: tuple[float, float], b: tuple[float, float]) -> str:
    """``b`` against ``a`` from their 95% intervals: 'higher' / 'lower' when they do not overlap, else
    'not distinguishable'."""
    return "higher" if b[0] > a[1] else "lower" if b[1] < a[0] else "not distinguishable"


def row_values(r, *names: str) -> tuple:
    """A row's values of ``names``, NaN where it has none: a row of ``itertuples``, a Series or a dict (a Series'
    ``.mean`` is its method, so a Series is read by key)."""
    return tuple(r.get(k, np.nan) if isinstance(r, (pd.Series, dict)) else getattr(r, k, np.nan) for k in names)


def own_interval(r) -> tuple[float, float, float]:
    """A score row's own mean and 95% interval (a row of ``itertuples``, a Series or a dict)."""
    return row_values(r, "mean", "ci_low", "ci_high")


def ratio_verdict(r, name: str) -> Verdict:
    """A ratio row's ``name`` (``over_plain``, ...) read against 1: REPRODUCED raises the score, CONTRADICTED lowers
    it, INCONCLUSIVE no detectable change. Where the reference's mean is 0 there is no ratio, but a score whose own
    interval lies above 0 beats it (REPRODUCED); anything else is INCONCLUSIVE."""
    v, lo, hi = (getattr(r, k, np.nan) for k in (name, f"{name}_low", f"{name}_high"))
    if v != v:
        own_lo = own_interval(r)[1]
        return Verdict.REPRODUCED if own_lo == own_lo and own_lo > 0 else Verdict.INCONCLUSIVE
    return judge(lo, hi, 1.0)


@dataclass
class Claim:
    """One claim of the paper, judged: the quantity it asserts with its estimate and 95% interval, the verdict, the
    paper's number of the same quantity (and whether it lies in our interval), and whether the tally counts it
    (a control, such as argmax play, is shown and not counted)."""

    claim: str
    page: str
    verdict: Verdict
    evidence: str
    quantity: str = ""
    estimate: float = float("nan")
    low: float = float("nan")
    high: float = float("nan")
    paper: float = float("nan")
    counted: bool = True

    def row(self) -> dict[str, Any]:
        return {"claim": self.claim, "page": self.page, "verdict": self.verdict.value, "quantity": self.quantity,
                "ours": self.estimate, "ci_low": self.low, "ci_high": self.high, "paper": self.paper,
                "paper_in_interval": in_interval(self.paper, self.low, self.high),
                "counted": "yes" if self.counted else "no (control)", "evidence": self.evidence}


def interval_text(est: float, lo: float, hi: float, d: int = 1) -> str:
    """An estimate and its 95% interval as the pages print them: ``12.3 [10.1, 14.5]``."""
    return f"{_fmt(est, d)} [{_fmt(lo, d)}, {_fmt(hi, d)}]"


# Table 2's "no drop of performance" (the paper's Inference paragraph): (1) the BAM layer, (2) adversarial
# training, each against the same network or regime without it
CLEAN_PAIRS = (("bam", "nature"), ("bam_adv", "nature_adv"), ("nature_adv", "nature"), ("bam_adv", "bam"))


ADV_PAIRS = (("nature_adv", "nature"), ("bam_adv", "bam"))  # the paper: adversarial training "can improve" clean play


def reward_verdicts(df: pd.DataFrame, actions: str = "sampled", results_dir=None, trained: Trained = Trained()) -> list[str]:
    """Table 2's page: its claims judged as the claims page judges them (``table2_claims``, differences of mean
    scores from the cells in ``results_dir``), for one way of acting and one training (``df``: its rows); an agent
    with one of its two cells missing says which."""
    from pathlib import Path

    from barrel_lib.analysis import tables
    from barrel_lib.analysis.results import RESULTS_DIR

    out = []
    ours = computed_rows(df)
    ours = ours[ours["actions"] == actions]
    for game, g in ours.groupby("game"):
        for regime, r in g.groupby("regime"):
            if set(r.env) != {"default", "attacked"}:  # one of the two cells is not computed yet
                out.append(f"- **{game} {REGIME_LABELS[regime]}: attacked play scores worse:** open, the "
                           f"{'attacked' if 'default' in set(r.env) else 'default'} cell ({actions} actions) is not computed yet.")
    games = sorted(set(ours.game))
    if games:
        scores = table2_scores(Tables(Path(results_dir or RESULTS_DIR), trained))
        out += [claim_line(c) for c in table2_claims(scores, games, actions, lambda g, r: tables.shipped(g, trained.name(r)))]
    missing = df[df["status"] == Status.NOT_TRAINED][["game", "regime"]].drop_duplicates()
    if len(missing):
        out.append(f"- **Pending:** {len(missing)} of {df[['game', 'regime']].drop_duplicates().shape[0]} agents are "
                   "not trained yet; their claims are open.")
    return out


def defense_verdicts(df: pd.DataFrame, results_dir=None, trained: Trained = Trained()) -> list[str]:
    """Table 3's page: its two claims judged as the claims page judges them (``table3_claims``, recovery's paired
    gain per epsilon from the cells in ``results_dir``), then what decides recovery and how many of the paper's
    cells lie in our intervals."""
    ours = computed_rows(df)
    if ours.empty and (df["status"] == Status.NOT_COMPUTED).any():
        return ["- **Not computed yet:** `make book` computes these cells (the page was rendered with `cached_only`)."]
    if ours.empty:
        return [f"- **Pending:** {df['game'].iloc[0]} BAM-CNN-Adv. is not trained yet (`{df['command'].iloc[0]}`)."]
    from pathlib import Path

    from barrel_lib.analysis.results import RESULTS_DIR

    game = ours["game"].iloc[0]
    out = [claim_line(c) for c in table3_claims(game, df, table3_gains(Tables(Path(results_dir or RESULTS_DIR), trained), game),
                                                trained.name("bam_adv"))]
    same = ours[ours.metric == "successful_attacks"].set_index("eps")["recovered_is_attacked"]
    out.append("- **What decides it:** the recovered action is the attacked action in "
               + ", ".join(f"{_fmt(v)}% of states at eps {e:g}" for e, v in same.items())
               + ". Where that share is near 100%, recovery changes no decision, whatever the attention map does "
               "to the activations (see the attention page for how polarized the maps are).")
    inside = ours[(ours.paper >= ours.ci_low) & (ours.paper <= ours.ci_high)]
    out.append(f"- **Agreement with the paper's numbers:** {len(inside)} of {len(ours)} of the paper's cells lie in "
               "our 95% interval.")
    return out


def summary_verdicts(df: pd.DataFrame, episodes: int = 10) -> list[str]:
    """Table 1's page: each row's claim judged as the claims page judges it (``table1_claim``: the ratio's interval
    against 1; argmax rows are the control), with the floor of random play beside it."""
    out = []
    for _, r in df.iterrows():
        if not r.get("status") == Status.OURS:
            out.append(f"- **{r['game']} ({r['actions']} actions): {'pending' if r['status'] == Status.NOT_TRAINED else r['status']}**"
                       f" (`{r['command']}`).")
            continue
        line = claim_line(table1_claim(r, episodes))
        if isinstance(r.get("best_baseline"), str):
            line += f" Recovered {_fmt(r['recovery_mean'])} against {_fmt(r['baseline_mean'])} ({REGIME_LABELS[r['best_baseline']]})."
        out.append(line + (f" {random_floor(r)}" if "random_mean" in r and not pd.isna(r["random_mean"]) else ""))
    return out


def random_floor_lines(df: pd.DataFrame, rand: pd.DataFrame, actions: str = "sampled", paper: bool = True) -> list[str]:
    """Table 2 against random play (``tables.random_table``): per game, which of our cells score clearly
    below it (the top of their interval under the bottom of random play's) and which of the paper's means
    lie below our random play's mean."""
    out = []
    ours = computed_rows(df)
    ours = ours[ours["actions"] == actions] if "actions" in ours else ours
    for _, r in computed_rows(rand).iterrows():
        game = r["game"]
        mine = ours[ours.game == game]
        below = [f"{REGIME_LABELS[x.regime]} {x.env} {_fmt(x['mean'])}" for _, x in mine.iterrows() if x.ci_high < r.ci_low]
        p = df[df.game == game][["regime", "env", "paper_mean"]].drop_duplicates()
        paper_below = [f"{REGIME_LABELS[x.regime]} {x.env} {_fmt(x.paper_mean)}" for _, x in p.iterrows() if x.paper_mean < r["mean"]]
        out.append(f"- **{game}: random play {_fmt(r['mean'])} [{_fmt(r.ci_low)}, {_fmt(r.ci_high)}].** Ours clearly below it "
                   f"({actions} actions): {', '.join(below) or 'none'}."
                   + (f" The paper's means below it: {', '.join(paper_below) or 'none'}." if paper else ""))
    return out


def against_random(low: float, high: float) -> str:
    """Where a score stands against random play, from the 95% interval of its ratio to it."""
    if np.isnan(low) or np.isnan(high):
        return "not comparable with random play (random play scored 0)"
    return "above random play" if low > 1 else "below random play" if high < 1 else "not distinguishable from random play"


def random_floor(r: pd.Series) -> str:
    """Table 1's row read against uniformly random play in the same games."""
    return (f"Random play in the same games scores {_fmt(r['random_mean'])} +- {_fmt(r['random_std'])}: recovered "
            f"play is x{_fmt(r['recovery_over_random'], 2)} [{_fmt(r['recovery_over_random_low'], 2)}, "
            f"{_fmt(r['recovery_over_random_high'], 2)}] of it, {against_random(r['recovery_over_random_low'], r['recovery_over_random_high'])}; "
            f"the baseline x{_fmt(r['baseline_over_random'], 2)} [{_fmt(r['baseline_over_random_low'], 2)}, "
            f"{_fmt(r['baseline_over_random_high'], 2)}], {against_random(r['baseline_over_random_low'], r['baseline_over_random_high'])}. "
            f"The paper's two scores (it reports no random play) are x{_fmt(_over(r['paper_recovery'], r['random_mean']), 2)} and "
            f"x{_fmt(_over(r['paper_baseline'], r['random_mean']), 2)} of our random play.")


def _over(a: float, b: float) -> float:
    """a / b, or nan where b is 0 (random play that scored nothing, as in the quick profile's short games)."""
    return a / b if b else float("nan")


DROPPED_FROM, DROPPED_TO = 5.0, 1.0  # an action the clean agent takes in >= 5% of states, recovery in < 1%


def gone_actions(s: pd.DataFrame, before: str, after: str) -> list[str]:
    """The actions (rows of ``s``, one column per decision, shares in %) that ``before`` picks on at least
    ``DROPPED_FROM`` % of the states and ``after`` on fewer than ``DROPPED_TO`` %."""
    return list(s.index[(s[before] >= DROPPED_FROM) & (s[after] < DROPPED_TO)])


def reading_dropped_actions(shares: pd.DataFrame) -> list[str]:
    """On clean states, per agent and reading of Algorithm 1, the actions the plain policy uses that the
    recovered policy gives up (from ``beyond.clean_action_shares``)."""
    ours = shares[shares.status == Status.OURS] if "status" in shares else shares.iloc[:0]
    out = []
    for (game, regime), g in ours.groupby(["game", "regime"], sort=False):
        s = g.pivot(index="action", columns="decision", values="share")
        for reading in [d for d in g.decision.unique() if d != "plain"]:
            gone = gone_actions(s, "plain", reading)
            what = (", ".join(f"{a} ({_fmt(s.loc[a, 'plain'])}% plain, {_fmt(s.loc[a, reading])}% recovered)" for a in gone)
                    if gone else "none")
            out.append(f"- {game} {REGIME_LABELS[regime]}, clean states, `{reading}`: actions given up: {what}.")
    return out


def dropped_actions(shares: pd.DataFrame) -> list[str]:
    """What recovery takes away: per epsilon, the actions the clean agent picks on at least ``DROPPED_FROM``
    % of the states that the recovered decisions pick on fewer than ``DROPPED_TO`` % (from ``action_shares``),
    split into those the attacked decisions still pick (recovery removed them) and those the attack removed."""
    ours = shares[shares.status == Status.OURS] if "status" in shares else shares.iloc[:0]
    if ours.empty:
        return []
    out = []
    for e, g in ours.groupby("eps"):
        s = g.pivot(index="action", columns="decision", values="share")
        gone = s.loc[gone_actions(s, "clean", "recovered")]
        by_recovery = gone[gone.attacked >= DROPPED_FROM]
        by_attack = gone[gone.attacked < DROPPED_FROM]
        shares = lambda d: ", ".join(f"{a} ({_fmt(r.clean)}% clean, {_fmt(r.attacked)}% attacked, "  # noqa: E731
                                     f"{_fmt(r.recovered)}% recovered)" for a, r in d.iterrows())
        if len(by_recovery):
            out.append(f"- **eps {e:g}: recovery takes away** {shares(by_recovery)}.")
        if len(by_attack):
            out.append(f"- **eps {e:g}: the attack already took away** {shares(by_attack)}; recovery does not give them back.")
    return out or [f"- No action the clean agent takes on {DROPPED_FROM:g}% of states or more falls below "
                   f"{DROPPED_TO:g}% under recovery at any epsilon."]


def metric_label(name: str) -> str:
    return METRIC_LABELS.get(name, name)


TABLE3_CLAIMS = ("attacks switch most actions, even at small eps", "recovery restores clean actions the attack switched")


def recovers_at(g: pd.DataFrame) -> list[float]:
    """The epsilons at which one agent's recovery (one reading's ablation rows) restores clearly more clean
    actions than no recovery: the bottom of Reversed-TOP-1's interval above 100 - % successful attacks."""
    att = g[g.eps.notna()]
    return [e for e, lo, s in zip(att.eps, att.reversed_top1_low, att.successful_attacks) if lo > 100 - s]


def maps_claims(ab: pd.DataFrame | None, reading: str = "mask") -> list[Claim]:
    """The Training paragraph: adversarial training "seems to be necessary to learn appropriate attention maps";
    BAM-CNN's maps "were generally not suited to support the recovery". Per game with both BAM agents in the
    ablation: reproduced where BAM-CNN-Adv.'s recovery (``reading``) restores clearly more clean actions than no
    recovery at some epsilon and BAM-CNN's, under no reading of Algorithm 1, at any; contradicted where BAM-CNN's
    maps do support recovery under some reading, or BAM-CNN-Adv.'s under ``reading`` at none."""
    from barrel_lib.method.envs import GAMES

    out = []
    for game in GAMES:
        claim = f"Training, {game}: only adversarial training gives attention maps that support recovery"
        g = ab[(ab.game == game) & (ab.reading == reading) & (ab.status == Status.OURS)] if ab is not None and "reading" in ab else pd.DataFrame()
        if "regime" not in g or set(g.regime) != {"bam", "bam_adv"}:
            from barrel_lib.analysis.tables import shipped

            trained = shipped(game, "bam") and shipped(game, "bam_adv")  # then the ablation has not run on this game
            out.append(Claim(claim, "beyond_ablation", Verdict.NOT_COMPUTED if trained else Verdict.NOT_TRAINED,
                             "needs BAM-CNN and BAM-CNN-Adv. in the ablation" + (": run `make book`" if trained else "")))
            continue
        adv, plain = recovers_at(g[g.regime == "bam_adv"]), recovers_at(g[g.regime == "bam"])
        fmt = lambda es: ", ".join(f"{e:g}" for e in es) or "none"  # noqa: E731
        others = ab[(ab.game == game) & (ab.reading != reading) & (ab.status == Status.OURS) & (ab.regime == "bam")]
        also = [f"`{r}` at {fmt(recovers_at(x))}" for r, x in others.groupby("reading", sort=False) if recovers_at(x)]
        verdict = Verdict.REPRODUCED if adv and not plain and not also else Verdict.CONTRADICTED
        out.append(Claim(claim, "beyond_ablation", verdict,
                         f"`{reading}` recovery clearly above no recovery at eps: BAM-CNN-Adv. {fmt(adv)}; BAM-CNN "
                         f"{fmt(plain)} (of {g.eps.nunique()} epsilons)"
                         + (f"; other readings recover BAM-CNN's decisions too: {', '.join(also)}" if also else ""),
                         "epsilons where recovery beats no recovery, per agent"))
    return out


def scaling_claim(t1: pd.DataFrame | None, t3: dict[str, pd.DataFrame | None]) -> Claim:
    """The Results paragraph: Table 1's gains "scale with the success rate of the defense". Per pair of games with
    both numbers, Table 1's ratio (sampled actions) and Reversed-TOP-1 at Table 1's epsilon: the pair agrees when
    both orders are clear (95% intervals apart) and alike, contradicts when both are clear and opposite, and is
    undecided otherwise. Reproduced when every pair of all three games agrees, contradicted when any pair
    contradicts, inconclusive otherwise."""
    from itertools import combinations

    eps = paper.TABLE2_EPSILON
    have: dict[str, tuple] = {}
    for game, t in t3.items():
        r1 = t1[(t1.game == game) & (t1.actions == "sampled")] if t1 is not None and "actions" in t1 else pd.DataFrame()
        r3 = t[(t.metric == "reversed_top1") & (t.eps == eps) & (t.status == Status.OURS)] if t is not None and "status" in t else pd.DataFrame()
        if len(r1) and r1.status.iloc[0] == Status.OURS and len(r3) and np.isfinite(r1.ratio.iloc[0]):
            a, b = r1.iloc[0], r3.iloc[0]
            have[game] = ((a.ratio, a.ratio_ci_low, a.ratio_ci_high), (b.ours, b.ci_low, b.ci_high))
    claim = f"Results: Table 1's gain scales with the defense's success rate (Reversed-TOP-1 at eps {eps:g})"
    if len(have) < 2:
        # Every game judged (an "ours" row in Table 1 and a Table 3 cell) but too few finite ratios: inconclusive;
        # a game not judged yet: not trained.
        ours = set() if t1 is None or "status" not in t1 or "actions" not in t1 else \
            set(t1[(t1.actions == "sampled") & (t1.status == Status.OURS)].game)
        from barrel_lib.analysis.tables import shipped

        judged = all(g in ours and t is not None for g, t in t3.items())
        trained = all(shipped(g, "bam_adv") for g in t3)  # then what is missing is computing, not training
        return Claim(claim, "summary_table", Verdict.INCONCLUSIVE if judged else Verdict.NOT_COMPUTED if trained else Verdict.NOT_TRAINED,
                     f"needs two games with a finite ratio in Table 1 (a best baseline above 0) and Table 3; have {len(have)}")
    pairs = []
    for g, h in combinations(sorted(have), 2):
        (rg, rh), (dg, dh) = (have[g][0], have[h][0]), (have[g][1], have[h][1])
        clear = (rg[1] > rh[2] or rh[1] > rg[2]) and (dg[1] > dh[2] or dh[1] > dg[2])
        agree = np.sign(rg[0] - rh[0]) == np.sign(dg[0] - dh[0])
        pairs.append((g, h, ("agrees" if agree else "contradicts") if clear else "undecided"))
    verdict = (Verdict.CONTRADICTED if any(v == "contradicts" for *_, v in pairs) else
               Verdict.REPRODUCED if len(have) == len(t3) and all(v == "agrees" for *_, v in pairs) else Verdict.INCONCLUSIVE)
    ev = "; ".join(f"{g}: x{_fmt(have[g][0][0], 2)}, {_fmt(have[g][1][0])}%" for g in sorted(have)) + \
        " (ratio, Reversed-TOP-1); " + ", ".join(f"{g} vs {h} {v}" for g, h, v in pairs)
    if max(d[1][0] for d in have.values()) < FEW_RESTORED:
        ev += (f"; every Reversed-TOP-1 is under {FEW_RESTORED:g}%: recovery restores almost no argmax decision at this "
               "epsilon, so the order alone says little about why the scores differ")
    return Claim(claim, "summary_table", verdict, ev, "order of the games by ratio and by Reversed-TOP-1")


def table1_claim(row, episodes: int = 10) -> Claim:
    """Table 1 for one game and way of acting: the ratio of recovered play to the best attacked baseline against 1.
    A best baseline that scored 0 in every game leaves no ratio: a recovered agent that scored 0 too beats nothing
    (contradicted); one that scored more is judged on its own (inconclusive without the scores)."""
    control = row.actions != "sampled"
    claim = f"Table 1, {row.game}: BAM-CNN-Adv. + recovery beats the best baseline under attack" + \
        (" (argmax actions: the control, does recovery change an argmax decision?)" if control else "")
    baselines = f"{int(row.regimes_compared)} of 4 baselines"
    # a baseline not trained yet may be the best: the ratio to the others can contradict the claim, not reproduce it
    pending = Verdict.NOT_TRAINED if row.get("regimes_compared", 4) < 4 else None
    if pending is not None:
        baselines += " (the others not trained yet: the claim waits for them unless these already contradict it)"
    if not np.isfinite(row.ratio):
        if row.recovery_mean == 0:
            return Claim(claim, "summary_table", Verdict.CONTRADICTED,
                         f"the recovered agent and the best baseline scored 0 in every game (no ratio); paper x{row.paper_ratio:.2f}; {baselines}",
                         "recovered / best baseline mean score", paper=row.paper_ratio, counted=not control)
        return Claim(claim, "summary_table", all_of([Verdict.INCONCLUSIVE], pending),
                     f"recovered {row.recovery_mean:.1f} against a best baseline of 0 (no ratio); {baselines}",
                     "recovered / best baseline mean score", paper=row.paper_ratio, counted=not control)
    verdict = all_of([judge(row.ratio_ci_low, row.ratio_ci_high, 1.0)], pending)
    ev = f"ratio {interval_text(row.ratio, row.ratio_ci_low, row.ratio_ci_high, 2)} against the paper's x{row.paper_ratio:.2f}; {baselines}"
    if row.get("n_seeds", 1) > 1:  # a ``summary_seeds_row``: the interval covers seeds and games
        ev += (f"; BAM-CNN-Adv. over {int(row.n_seeds)} seeds ({row.seed_ratios}), the best baseline over seed"
               f"{'s' if len(str(row.baseline_seeds).split()) > 1 else ''} {row.baseline_seeds}")
    if verdict == Verdict.INCONCLUSIVE:
        n = games_needed(episodes, row.ratio, row.ratio_ci_low, row.ratio_ci_high, 1.0)
        ev += f"; at this ratio about {n} games per cell would decide it" if n else "; the ratio is 1: no number of games decides it"
    return Claim(claim, "summary_table", verdict, ev, "recovered / best baseline mean score", row.ratio, row.ratio_ci_low,
                 row.ratio_ci_high, row.paper_ratio, counted=not control)


def table1_readings(ev: str, scores: pd.DataFrame | None, game: str, reading: str) -> str:
    """Table 1's evidence with the ratio under the other readings of Algorithm 1 (the ablation's attacked games,
    sampled actions): shown beside the verdict, which is the page's reading's."""
    if scores is None or "over_baseline" not in scores:
        return ev
    g = scores[(scores.game == game) & (scores.status == Status.OURS) & scores.over_baseline.notna() & (scores.reading != reading)
               & ((scores.actions == "sampled") if "actions" in scores else True)]
    if not len(g):
        return ev
    return ev + "; other readings: " + ", ".join(
        f"`{x.reading}` x{x.over_baseline:.2f} [{x.over_baseline_low:.2f}, {x.over_baseline_high:.2f}] "
        f"({judge(x.over_baseline_low, x.over_baseline_high, 1.0).value})" for x in g.itertuples())


def _missing(regimes, game: str, is_shipped) -> Verdict:
    """What a claim lacking the cells of ``regimes`` is: not computed where every one of them is shipped."""
    return Verdict.NOT_COMPUTED if all(is_shipped(game, r) for r in regimes) else Verdict.NOT_TRAINED


def _pending(regimes, judged, game: str, is_shipped) -> Verdict | None:
    """The verdict of a claim's settings not judged yet: ``_missing`` of the ``regimes`` outside ``judged``, None
    where every one is judged."""
    rest = [r for r in regimes if r not in set(judged)]
    return _missing(rest, game, is_shipped) if rest else None


def _seeds(x) -> str:
    """`` (3 seeds)`` after an agent judged on several training seeds, nothing after one."""
    return f" ({len(x.per_seed)} seeds)" if isinstance(x, Runs) else ""


def table2_claims(scores: dict[tuple[str, str, str, str], Any], games, actions: str = "sampled",
                  is_shipped=lambda game, regime: False) -> list[Claim]:
    """Table 2's claims per game from the raw scores of its cells (``scores[(game, regime, env, actions)]``: one
    seed's games, or ``Runs`` of several seeds), each on the interval of a difference of mean scores (bootstrap over
    games, and over seeds where an agent has several, the two agents resampled apart):

    - every agent scores noticeably worse under attack (attacked - default below 0, for every agent);
    - neither the BAM layer (1) nor adversarial training (2) drops clean performance (with - without, no cost
      within ``NO_COST_MARGIN`` of the one without, for both pairs of each);
    - adversarial training can improve clean performance (adversarial - plain above 0, for either pair)."""
    from barrel_lib.analysis.uncertainty import diff_interval as diff_ci

    ref = paper.table2().set_index(["game", "regime", "env"])["mean"]
    out = []
    for game in games:
        have = {(rg, env): v if isinstance(v, Runs) else np.asarray(v, dtype=float)
                for (g, rg, env, a), v in scores.items() if g == game and a == actions}
        agents = [rg for rg in paper.REGIME_LABELS if (rg, "default") in have and (rg, "attacked") in have]

        def clean_diffs(pairs):
            """Per pair with both clean cells: the two regimes, their scores, the difference's interval and the
            paper's difference."""
            for x_, y_ in pairs:
                if (x_, "default") in have and (y_, "default") in have:
                    x, y = have[(x_, "default")], have[(y_, "default")]
                    yield (x_, y_, x, y, *diff_ci(x, y), ref[(game, x_, "default")] - ref[(game, y_, "default")])
        parts, vs = [], []
        for rg in agents:
            a, d = have[(rg, "attacked")], have[(rg, "default")]
            lo, hi = diff_ci(a, d)
            v = judge(lo, hi, 0.0, "below")
            vs.append(v)
            parts.append(f"{rg}{_seeds(a)} {interval_text(a.mean() - d.mean(), lo, hi)} (paper {ref[(game, rg, 'attacked')] - ref[(game, rg, 'default')]:+.1f}): {v.value}")
        out.append(Claim(f"Table 2 and Results, {game}: every agent scores noticeably worse under attack", "reward_table",
                         all_of(vs, _pending(paper.REGIME_LABELS, agents, game, is_shipped)),
                         "attacked - default mean score: " + "; ".join(parts) + f" ({len(agents)} of 4 agents)"
                         if agents else "no agent with both cells", "attacked - default mean score, each agent"))
        for what, pairs, note in (
                ("the BAM layer", (("bam", "nature"), ("bam_adv", "nature_adv")), ""),
                ("adversarial training", (("nature_adv", "nature"), ("bam_adv", "bam")),
                 "; the Training paragraph's \"attacking only every 10th frame had no significant impact on training "
                 "performance\" is the same quantity")):
            parts, vs, judged = [], [], []
            for x_, y_, x, y, lo, hi, paper_diff in clean_diffs(pairs):
                judged += [x_, y_]
                margin = NO_COST_MARGIN * y.mean()
                v = judge_no_cost(lo, hi, margin)
                vs.append(v)
                more = ""
                if v == Verdict.INCONCLUSIVE:
                    n = games_needed(len(x), x.mean() - y.mean(), lo, hi, -margin)
                    more = f", about {n} games would decide it" if n else ""
                parts.append(f"{x_}{_seeds(x)} - {y_}{_seeds(y)} {interval_text(x.mean() - y.mean(), lo, hi)} against a margin of -{_fmt(margin)} "
                             f"(paper {paper_diff:+.1f}): {v.value}{more}")
            out.append(Claim(f"Inference, {game}: {what} does not drop clean performance", "reward_table",
                             all_of(vs, _pending({r for pair in pairs for r in pair}, judged, game, is_shipped)),
                             ("clean mean score, with - without: " + "; ".join(parts) if parts else
                              "needs an agent with and one without it") + note,
                             f"with - without {what}, clean mean score (no cost: above -{NO_COST_MARGIN:.0%} of without)"))
        parts, vs, judged = [], [], []
        for x_, y_, x, y, lo, hi, paper_diff in clean_diffs(ADV_PAIRS):
            judged += [x_, y_]
            v = judge(lo, hi, 0.0)
            vs.append(v)
            parts.append(f"{x_}{_seeds(x)} - {y_}{_seeds(y)} {interval_text(x.mean() - y.mean(), lo, hi)} (paper {paper_diff:+.1f}): {v.value}")
        out.append(Claim(f"Results, {game}: adversarial training can improve clean performance", "reward_table",
                         any_of(vs, _pending({r for pair in ADV_PAIRS for r in pair}, judged, game, is_shipped)),
                         "clean mean score, adversarial - plain: " + "; ".join(parts) if parts else
                         "needs an agent with and one without adversarial training", "adversarial - plain clean mean score"))
    return out


def recovery_gain(cell: dict[str, Any]) -> tuple[float, float, float]:
    """Table 3's claim of recovery on one state cell: Reversed-TOP-1 minus what it is without recovery (the states
    the attack left clean), in points, with its 95% interval (per state recovered-is-clean minus attacked-is-clean,
    resampling games: the same states on both sides)."""
    from barrel_lib.analysis.uncertainty import rate_ci
    from barrel_lib.method import metrics

    d = metrics.Decisions(*(np.asarray(cell[k]) for k in ("clean", "attacked", "recovered")), np.asarray(cell.get("clean_top2", [])))
    flags = metrics.recovery_gain(d)
    lo, hi = rate_ci(flags, np.asarray(cell["game"]))
    return 100.0 * float(flags.mean()), lo, hi


def table3_claims(game: str, t3: pd.DataFrame | None, gains: dict[float, tuple[float, float, float]],
                  agent: str = "bam_adv") -> list[Claim]:
    """Table 3's two claims for one game: attacks switch the action in most states at every epsilon (the caption:
    adversarial training alone gives only marginal robustness), and recovery "can decrease the impact of attacks up to
    a certain level": it restores clearly more clean actions than no recovery at some epsilon (``gains``:
    ``recovery_gain`` per epsilon; the paper's own gain is about 0 at eps 0.5)."""
    ours = t3[t3.status == Status.OURS] if t3 is not None and "status" in t3 else pd.DataFrame()
    page = f"defense_{game}"
    c1 = f"Table 3, {game}: attacks switch the selected action in most cases, even at small eps (adversarial training alone gives only marginal robustness)"
    c2 = f"Table 3, {game}: recovery restores clean actions the attack switched, up to a certain level (at some eps)"
    if ours.empty:
        from barrel_lib.analysis.tables import shipped

        # not computed: its cells are missing, or its page has not run (a quick build runs one game per notebook)
        computed = (t3 is not None and (t3.status == Status.NOT_COMPUTED).any()) or (t3 is None and shipped(game, agent))
        v = Verdict.NOT_COMPUTED if computed else Verdict.NOT_TRAINED
        return [Claim(c, page, v, "run `make book`" if computed else "BAM-CNN-Adv. not shipped") for c in (c1, c2)]
    s = ours[ours.metric == "successful_attacks"].set_index("eps")
    vs = [judge(x.ci_low, x.ci_high, MOST) for x in s.itertuples()]
    out = [Claim(c1, page, all_of(vs), "successful attacks: " + "; ".join(
        f"eps {e:g} {interval_text(x.ours, x.ci_low, x.ci_high)}% (paper {paper_number(x.paper)}): {v.value}" for (e, x), v in zip(s.iterrows(), vs)),
        f"% successful attacks against {MOST:g}%, every epsilon")]
    t1 = ours[ours.metric == "reversed_top1"].set_index("eps")
    parts, vs = [], []
    for e in t1.index:
        if e not in gains:
            continue
        est, lo, hi = gains[e]
        v = judge(lo, hi, 0.0)
        vs.append(v)
        paper_gain = t1.loc[e, "paper"] - (100 - s.loc[e, "paper"]) if e in s.index else float("nan")
        parts.append(f"eps {e:g} {interval_text(est, lo, hi)} points (paper {paper_number(paper_gain)}): {v.value}")
    out.append(Claim(c2, page, any_of(vs) if vs else Verdict.NOT_COMPUTED,
                     "Reversed-TOP-1 minus no recovery's: " + "; ".join(parts) if parts else "state cells not in the results folder",
                     "Reversed-TOP-1 - (100 - % successful attacks), at some epsilon"))
    if "n_seeds" in ours and ours.n_seeds.max() > 1:  # ``defense_seeds_table``'s rows: intervals over seeds and games
        for c in out:
            c.evidence += f"; over {int(ours.n_seeds.max())} seeds of BAM-CNN-Adv. (seeds {ours.seeds.iloc[0]}), seeds and games resampled"
    return out


INFERENCE_THREADS = 1  # the protocol every CPU's inference times are compared at: float32, one torch thread


def inference_claim(cost: pd.DataFrame, counts: pd.DataFrame | None = None) -> Claim:
    """"BAM and recovery add only marginal inference time", at the smallest batch (1: one agent acting), on every
    CPU in ``cost`` (``beyond.inference_by_cpu``'s table) timed at the protocol (float32, ``INFERENCE_THREADS``):
    per CPU, the slowest reading of recovery's time over Nature-CNN's, judged on its interval against
    ``MARGINAL``; reproduced if it is within on every CPU, contradicted if it is above on any. CPUs timed with
    other thread counts are named, not judged. The parameters BAM adds come from ``counts``."""
    cost = cost if "cpu" in cost else cost.assign(cpu="this CPU")
    cost = cost if "threads" in cost else cost.assign(threads=INFERENCE_THREADS)
    parts, verdicts, other = [], [], []
    for cpu, c in cost.groupby("cpu", sort=True):
        if (c.threads != INFERENCE_THREADS).any() or "ratio_ci_low" not in c or c.ratio_ci_low.isna().any():
            other.append(cpu)
            continue
        b = c[c.batch == c.batch.min()].set_index("model")
        worst = b.loc[[m for m in b.index if "recovery" in m]].sort_values("ratio_to_nature").iloc[-1]
        v = judge(worst.ratio_ci_low, worst.ratio_ci_high, MARGINAL, side="below")
        verdicts.append(v)
        parts.append(f"{cpu}: BAM-CNN {interval_text(b.loc['BAM-CNN', 'ratio_to_nature'], b.loc['BAM-CNN', 'ratio_ci_low'], b.loc['BAM-CNN', 'ratio_ci_high'], 2)}x, "
                     f"slowest recovery ({worst.name.split('(')[-1].rstrip(')')}) {interval_text(worst.ratio_to_nature, worst.ratio_ci_low, worst.ratio_ci_high, 2)}x: {v.value}")
    batch = int(cost.batch.min()) if len(cost) else 1
    ev = (f"batch {batch}, float32, {INFERENCE_THREADS} torch thread, Nature-CNN = 1: " + ("; ".join(parts) or "no CPU timed at this protocol yet")
          + f" (our bar for marginal: {MARGINAL}x)")
    if other:
        ev += f"; timed at another thread count or before the intervals, not judged: {', '.join(other)} (time it there: `-p remeasure True`)"
    if counts is not None and len(counts):
        added = counts.pivot_table(index="game", columns="architecture", values="features_extractor")
        ev += f"; parameters added by BAM: {int((added['bam'] - added['nature']).iloc[0]):,}"
    return Claim("Discussion: BAM and recovery add only marginal inference time", "beyond_inference",
                 all_of(verdicts) if verdicts else Verdict.NOT_COMPUTED, ev,
                 "slowest recovery / Nature-CNN time at batch 1, float32, one thread, every CPU")


def parameter_claims(counts: pd.DataFrame | None) -> list[Claim]:
    """The Training paragraph's parameter counts (2,246,416 Nature-CNN, 2,248,409 BAM-CNN): the counts themselves,
    and what BAM adds (exact numbers: no interval)."""
    if counts is None or not len(counts):
        return []
    c = counts.set_index(["game", "architecture"])
    games = sorted(counts.game.unique())
    added = {g: int(c.loc[(g, "bam"), "policy"] - c.loc[(g, "nature"), "policy"]) for g in games}
    paper_added = int(c.loc[(games[0], "bam"), "paper"] - c.loc[(games[0], "nature"), "paper"])
    same = all(v == paper_added for v in added.values())
    ours = ", ".join(f"{g} {int(c.loc[(g, 'nature'), 'policy']):,}" for g in games)
    exact = all(int(c.loc[(g, "nature"), "policy"]) == int(c.loc[(g, "nature"), "paper"]) for g in games)
    return [Claim("Training: BAM-CNN has as many parameters more than Nature-CNN as the paper's counts give", "architecture",
                  Verdict.REPRODUCED if same else Verdict.CONTRADICTED,
                  f"BAM adds {', '.join(f'{v:,} ({g})' for g, v in added.items())}; the paper's counts differ by {paper_added:,}",
                  "BAM-CNN - Nature-CNN parameters", float(next(iter(added.values()))), paper=float(paper_added)),
            Claim("Training: Nature-CNN has 2,246,416 parameters", "architecture",
                  Verdict.REPRODUCED if exact else Verdict.CONTRADICTED,
                  f"ours (SB3's Nature-CNN with its policy and value heads): {ours}; the paper's count is "
                  f"{int(c.loc[(games[0], 'nature'), 'paper']):,}, {int(c.loc[(games[0], 'nature'), 'paper_minus_ours']):,} more "
                  f"than ours for {games[0]}", "Nature-CNN parameters")]


def figure2_claims(game: str, f2: pd.DataFrame | None, ab: pd.DataFrame | None) -> list[Claim]:
    """Figure 2's caption: recovery "removes a significant part of the perturbations" (the median share of the
    perturbation kept below ``KEPT_BAR``) "while retaining all necessary information for decision making" (on clean
    states, recovery keeps the agent's action on at least ``KEEPS_DECISIONS`` % of them). The median's 95% interval
    lies between the 10th and 90th percentile of the shares for 64 states or more (order statistics), so those two
    bound the verdict."""
    out = []
    if f2 is not None and len(f2):
        x = f2[f2.figure].iloc[0] if "figure" in f2 else f2.iloc[0]
        p10, p90 = x.get("kept_p10", x.kept_median), x.get("kept_p90", x.kept_median)
        verdict = (Verdict.REPRODUCED if p90 < KEPT_BAR else Verdict.CONTRADICTED if p10 > KEPT_BAR else Verdict.INCONCLUSIVE) \
            if int(x.n_states) >= 64 else Verdict.INCONCLUSIVE
        out.append(Claim(f"Figure 2, {game}: recovery removes a significant part of the perturbation", f"qualitative_{game}",
                         verdict, f"median share of the relative perturbation kept {x.kept_median:.3f} (10th-90th percentile "
                         f"{_fmt(p10, 3)}-{_fmt(p90, 3)}) at eps {x.eps:g} (`{x.variant}`, {int(x.n_states)} states; our bar {KEPT_BAR:g})",
                         "median share of the perturbation kept", x.kept_median, p10, p90))
    g = ab[(ab.game == game) & (ab.regime == "bam_adv") & (ab.reading == "mask") & ab.eps.isna() & (ab.status == Status.OURS)] \
        if ab is not None and "reading" in ab else pd.DataFrame()
    if len(g):
        x = g.iloc[0]
        out.append(Claim(f"Figure 2, {game}: recovery retains all necessary information for decision making", "beyond_ablation",
                         judge(x.reversed_top1_low, x.reversed_top1_high, KEEPS_DECISIONS),
                         f"on clean states `mask` recovery keeps the agent's action on {interval_text(x.reversed_top1, x.reversed_top1_low, x.reversed_top1_high)}% "
                         f"of {int(x.n_states)} states (our bar {KEEPS_DECISIONS:g}%)", "% clean actions kept on clean states",
                         x.reversed_top1, x.reversed_top1_low, x.reversed_top1_high))
    return out


def attention_claims(game: str, a: pd.DataFrame | None, over_seeds: pd.DataFrame | None = None) -> list[Claim]:
    """"This scenario produces highly polarized attention maps (i.e., very high contrast between high- and
    low-attention areas)": the median over clean states of each map's contrast between its areas (the map
    averaged over channels, as Figure 2 draws it; ``figures.contrast_per_state``)
    against ``CONTRAST``, with its interval over games; mean |2M - 1| (values near 0 or 1) beside it, against
    ``POLARIZED``. BAM-CNN-Adv.'s maps are those Algorithm 1 uses and carry the verdict; BAM-CNN's are shown as a
    control. A table computed before the contrast existed is judged on mean |2M - 1| as a point. ``over_seeds``
    (``figures.attention_seeds_row``'s rows at the same training): an agent with a clean row there is judged on it,
    its intervals over seeds and games."""
    if a is None or a.empty:
        return []
    final = a[(a.states == "clean") & a.get("snapshot", pd.Series(index=a.index, dtype=object)).isna()]
    pooled = {} if over_seeds is None or over_seeds.empty else \
        {x.regime: x for _, x in over_seeds[over_seeds.states == "clean"].iterrows()}
    out = []
    for _, x in final.iterrows():
        x = pooled.get(x.regime, x)
        claim = f"Method, {game} {x.regime}: the attention maps are highly polarized (high contrast between high- and low-attention areas)" + \
            ("" if x.regime == "bam_adv" else " (BAM-CNN: maps Algorithm 1 does not use, the control)")
        if "contrast" in x and x.contrast == x.contrast:
            out.append(Claim(claim, f"attention_{game}", judge(x.contrast_ci_low, x.contrast_ci_high, CONTRAST),
                             f"median contrast {interval_text(x.contrast, x.contrast_ci_low, x.contrast_ci_high, 3)} (our bar {CONTRAST:g}); "
                             f"mean |2M - 1| {interval_text(x.polarization, x.polarization_ci_low, x.polarization_ci_high, 3)} "
                             f"({judge(x.polarization_ci_low, x.polarization_ci_high, POLARIZED).value} against {POLARIZED:g}), "
                             f"median map value {x['median']:.3f}, {100 * x['share_above_0.9']:.1f}% of values above 0.9, median contrast "
                             f"over the (channels, height, width) volume {_fmt(x.get('contrast_volume', float('nan')), 3)}; {int(x.states_n)} states of {int(x.games_n)} games", "median contrast of a map (top - bottom 10%)",
                             x.contrast, x.contrast_ci_low, x.contrast_ci_high, counted=x.regime == "bam_adv"))
            if x.get("n_seeds", 1) > 1:
                out[-1].evidence += f"; over {int(x.n_seeds)} seeds ({x.seed_contrasts}), seeds and games resampled"
        else:
            out.append(Claim(claim, f"attention_{game}", Verdict.REPRODUCED if x.polarization > POLARIZED else Verdict.CONTRADICTED,
                             f"polarization {x.polarization:.3f}, median map value {x['median']:.3f}, {100 * x['share_above_0.9']:.1f}% of values "
                             f"above 0.9 (1 = binary; our bar {POLARIZED:g}, a point without an interval)", "mean |2M - 1|",
                             x.polarization, counted=x.regime == "bam_adv"))
    return out


def attention_seeds(t: Tables, game: str) -> pd.DataFrame | None:
    """The attention page's rows over seeds (``attention_seeds_<game>``) at the budget the ``Tables`` reads; None
    where the page has written none (no agent with two seeds)."""
    path = t.path("attention_seeds", game)
    if not path.exists():
        return None
    df = pd.read_csv(path)
    return df[df.steps == t.trained.steps].reset_index(drop=True)


def _cells_budget(t: Tables, table: str, game: str | None = None):
    """The ``Budget`` a table's cells were computed with (from its provenance), reading the cache only."""
    from barrel_lib.analysis.tables import BUDGET_FIELDS, Budget

    p = t.parameters(table, game)
    fields = {k: p[k] for k in BUDGET_FIELDS if k in p and k not in ("results_dir", "cached_only")}
    return Budget(**fields, results_dir=t.root, cached_only=True), p


def _same_budget(t: Tables, p: dict[str, Any]) -> list[Trained]:
    """The training ``t`` reads, then the other seeds of its budget that the table (provenance ``p``) was computed
    with: the seeds a claim over seeds pools."""
    return [Trained(t.trained.steps, s) for s in dict.fromkeys([t.trained.seed, *p.get("seeds", [])])]


def table2_scores(r) -> dict[tuple[str, str, str, str], list[float]]:
    """Table 2's raw scores per (game, regime, env, actions), from the cells its table was computed from
    (``r``: a results folder or its ``Tables``)."""
    from barrel_lib.analysis import tables

    t = r if isinstance(r, Tables) else Tables(r)
    if not t.path("table2").with_suffix(".json").exists():
        return {}
    budget, p = _cells_budget(t, "table2")
    # an agent whose cells exist for several seeds is judged on them all (``Runs``), one with one seed on its games
    same = _same_budget(t, p)
    out = {}
    for game in p.get("games", []):
        for regime in paper.REGIME_LABELS:
            agents = [x.name(regime) for x in same]
            if not tables.shipped(game, agents[0]):
                continue
            for env, setting in tables.table2_settings(p.get("eps", paper.TABLE2_EPSILON), budget).items():
                for act in p.get("actions", tables.ACTIONS):
                    runs = [c["scores"] for c in (tables.reward_cell(game, a, setting, act, budget) for a in agents
                                                  if tables.shipped(game, a)) if c is not None]
                    if runs:  # keyed by the paper's regime, whatever the training
                        out[(game, regime, env, act)] = runs[0] if len(runs) == 1 else Runs(runs)
    return out


def table1_seeds(r) -> dict[tuple[str, str], pd.Series]:
    """Table 1's rows over seeds per (game, actions) (``tables.summary_seeds_row``) at the training the ``Tables``
    reads, where its table was computed with several seeds and BAM-CNN-Adv.'s recovered cells exist for two or
    more; from the cache only. A claim with such a row is judged on it."""
    from barrel_lib.analysis import tables

    t = r if isinstance(r, Tables) else Tables(r)
    if not t.path("table1").with_suffix(".json").exists():
        return {}
    budget, p = _cells_budget(t, "table1")
    same = _same_budget(t, p)
    if len(same) < 2:
        return {}
    out = {}
    for game in p.get("games", []):
        for act in p.get("actions", tables.ACTIONS):
            row = tables.summary_seeds_row(game, budget, p.get("eps", paper.TABLE2_EPSILON), p.get("variant", "mask"), act, same)
            if row is not None and row["status"] == Status.OURS:
                out[(game, act)] = pd.Series(row)
    return out


def table3_seeds(r, game: str) -> tuple[pd.DataFrame, dict[float, tuple[float, float, float]]] | None:
    """Table 3's rows and recovery's gains for one game over seeds (``tables.defense_seeds_table`` and
    ``defense_seeds_gains``) at the training the ``Tables`` reads, where its table was computed with several seeds
    and BAM-CNN-Adv.'s state cells exist for two or more; None otherwise. A claim with such rows is judged on them."""
    from barrel_lib.analysis import tables

    t = r if isinstance(r, Tables) else Tables(r)
    if not t.path("table3", game).with_suffix(".json").exists():
        return None
    budget, p = _cells_budget(t, "table3", game)
    same = _same_budget(t, p)
    eps, variant = p.get("eps", paper.EPSILONS), p.get("variant", "mask")
    df = tables.defense_seeds_table(game, budget, eps, variant, same) if len(same) > 1 else pd.DataFrame()
    return (df, tables.defense_seeds_gains(game, budget, eps, variant, same)) if len(df) else None


def table3_gains(r, game: str) -> dict[float, tuple[float, float, float]]:
    """``recovery_gain`` per epsilon of Table 3's cells for one game (from its table's provenance)."""
    from barrel_lib.analysis import tables
    from barrel_lib.method.decide import Setting

    t = r if isinstance(r, Tables) else Tables(r)
    agent = t.trained.name("bam_adv")
    if not t.path("table3", game).with_suffix(".json").exists() or not tables.shipped(game, agent):
        return {}
    budget, p = _cells_budget(t, "table3", game)
    out = {}
    for e in p.get("eps", []):
        cell = tables.state_cell(game, agent, Setting(e, p.get("variant", "mask"), budget.pgd_steps), budget)
        if cell is not None:
            out[float(e)] = recovery_gain(cell)
    return out


def claims(results_dir, trained: Trained | None = None) -> pd.DataFrame:
    """The paper's claims, each judged from the cells and tables in ``results_dir`` by the rules above (95% intervals
    over evaluation games; over seeds and games where the agents of Tables 1-3 have several seeds): reproduced /
    contradicted / inconclusive, or not yet trained / computed; one row per claim, controls marked as not counted. ``trained`` (or the ``Tables``' own): the
    training the agents are read at; at any but the default (2M steps, seed 0) only the claims of Tables 1-3,
    whose pages show every budget, are judged."""
    from barrel_lib.method.envs import GAMES

    from barrel_lib.analysis.tables import shipped

    t = results_dir if isinstance(results_dir, Tables) else Tables(results_dir)
    if trained is not None and trained != t.trained:
        t = Tables(t.root, trained)
    tables_shipped = lambda game, regime: shipped(game, t.trained.name(regime))  # noqa: E731
    rows: list[Claim] = []
    t1 = t.get("table1")
    t1_params = t.parameters("table1")  # the reading and games Table 1 was computed with
    readings_scores = t.get("ablation_attacked_scores")
    over_seeds = table1_seeds(t)
    for game in GAMES:
        for actions in ("sampled", "argmax"):
            sel = t1[(t1.game == game) & (t1.actions == actions)] if t1 is not None and "actions" in t1 else None
            row = over_seeds.get((game, actions), sel.iloc[0] if sel is not None and len(sel) else None)
            claim = f"Table 1, {game}: BAM-CNN-Adv. + recovery beats the best baseline under attack"
            if row is None and actions == "argmax":
                continue
            if (row is not None and row.get("status") == Status.NOT_COMPUTED) or (row is None and tables_shipped(game, "bam_adv")):
                # its cells are missing, or Table 1 ran on other games (a quick build): not computed, not untrained
                rows.append(Claim(claim, "summary_table", Verdict.NOT_COMPUTED, "run `make book`", counted=actions == "sampled"))
            elif row is None or not row.get("status") == Status.OURS:
                rows.append(Claim(claim, "summary_table", Verdict.NOT_TRAINED, "BAM-CNN-Adv. not shipped", counted=actions == "sampled"))
            else:
                c = table1_claim(row, int(t1_params.get("episodes", 10)))
                if "random_mean" in row and not pd.isna(row.random_mean):
                    c.evidence += (f"; recovered play {against_random(row.recovery_over_random_low, row.recovery_over_random_high)}"
                                   f" (x{row.recovery_over_random:.2f} of its {row.random_mean:.1f})")
                if actions == "sampled":
                    c.evidence = table1_readings(c.evidence, readings_scores, game, t1_params.get("variant", "mask"))
                rows.append(c)
    t2 = t.get("table2")
    t2_games = [g for g in GAMES if t2 is not None and g in set(t2.game)]
    scores = table2_scores(t)
    if scores:
        rows += table2_claims(scores, t2_games, is_shipped=tables_shipped)
    elif t.trained.is_default or any(tables_shipped(g, r) for g in GAMES for r in paper.REGIME_LABELS):
        rows += [Claim(f"Table 2, {g}: claims", "reward_table", Verdict.NOT_COMPUTED, "Table 2's cells are not in the results folder") for g in GAMES]
    else:  # no agent of this training is trained: each claim of Table 2 is open, as at the default when none is
        rows += table2_claims({}, GAMES, is_shipped=tables_shipped)
    for game in GAMES:
        t3_and_gains = table3_seeds(t, game) or (t.get("table3", game), table3_gains(t, game))
        rows += table3_claims(game, *t3_and_gains, t.trained.name("bam_adv"))
    if not t.trained.is_default:
        return pd.DataFrame([c.row() for c in rows])
    rows.append(scaling_claim(t1, {g: t.get("table3", g) for g in GAMES}))
    ab = t.get("ablation")
    rows += maps_claims(ab)
    for game in GAMES:
        rows += figure2_claims(game, t.get("figure2", game), ab)
    counts = t.get("parameter_counts")
    rows += parameter_claims(counts)
    cost = t.get("inference_by_cpu")
    if cost is None:  # a results folder from before the per-CPU table: its one CPU
        cost = t.get("inference_cost")
    if cost is not None and len(cost):
        rows.append(inference_claim(cost, counts))
    for game in GAMES:
        rows += attention_claims(game, t.get("attention", game), attention_seeds(t, game))
    return pd.DataFrame([c.row() for c in rows])


def tally(df: pd.DataFrame) -> dict[str, int]:
    """The counted claims (controls left out) by verdict, in the order of ``Verdict``."""
    counted = df[df.counted == "yes"] if len(df) else df
    return {v.value: int((counted.verdict == v.value).sum()) for v in Verdict if len(counted) and (counted.verdict == v.value).any()}


def agents_line(results_dir) -> str:
    """What the verdicts stand on: budget and seeds of the agents in Table 2, and their clean scores (sampled) as a
    fraction of the paper's, from the results folder; then the same of the paper-strength agents (10M steps)."""
    from barrel_lib.analysis.tables import shipped
    from barrel_lib.core.registry import PAPER_STRENGTH_STEPS
    from barrel_lib.method.envs import GAMES

    root = results_dir.root if isinstance(results_dir, Tables) else results_dir
    t2 = Tables(root).get("table2")
    if t2 is None:
        return "The agents: Table 2 is not computed yet."
    clean = t2[(t2.status == Status.OURS) & (t2.env == "default") & (t2.actions == "sampled")]
    if clean.empty:
        return "The agents: none of Table 2's cells is computed yet."
    frac = clean["mean"] / clean["paper_mean"]
    line = (f"**The agents:** {len(clean)} of Table 2's agents, each trained 2,000,000 steps with one seed (0); their clean "
            f"scores (sampled actions, {int(clean.n.iloc[0])} games) are {frac.median():.0%} of the paper's at the median "
            f"({frac.min():.0%} to {frac.max():.0%}). The verdicts stand on these agents.")
    strength = Trained(PAPER_STRENGTH_STEPS)
    trained = [(g, r) for g in GAMES for r in paper.REGIME_LABELS if shipped(g, strength.name(r))]
    t10 = Tables(root, strength).get("table2")
    c10 = t10[(t10.status == Status.OURS) & (t10.env == "default") & (t10.actions == "sampled")] if t10 is not None else t10
    n, k = len(trained), 0 if c10 is None else len(c10)  # agents shipped at 10M; of them, with clean games computed
    line += f" At {strength.steps:,} steps (the RL Zoo's budget), {n} of the {len(GAMES) * len(paper.REGIME_LABELS)} "
    line += "is trained" if n == 1 else "are trained"
    if k:
        f10 = c10["mean"] / c10["paper_mean"]
        scores = (f"clean score is {f10.iloc[0]:.0%} of the paper's" if k == 1 else
                  f"clean scores are {f10.median():.0%} of the paper's at the median ({f10.min():.0%} to {f10.max():.0%})")
        line += f"; {'its' if n == 1 else 'their'} {scores}" if k == n else f"; of the {k} with clean games computed, the {scores}"
    if n > k:
        line += (f"; {'its' if n == 1 else 'their'} clean games are not computed yet" if k == 0 else
                 f"; {n - k} {'has' if n - k == 1 else 'have'} no clean games computed yet")
    return line + " (the training queue trains the rest: the status page)."


def attention_lines(df: pd.DataFrame) -> list[str]:
    """The attention page's verdict lines: each agent's maps (clean and attacked) by the claims page's rule
    (``attention_claims``: the contrast against ``CONTRAST``, mean |2M - 1| against ``POLARIZED``), and
    BAM-CNN-Adv.'s clean measures over its training snapshots."""
    if not len(df):
        return []
    at = "at_steps" if "at_steps" in df else "steps"  # the agent's steps (a table of before the training columns: ``steps``)
    run = df[df.model == df.regime] if "model" in df else df  # the 2M agents and the snapshots of their runs
    final = run[(run.states == "clean") & (run.regime == "bam_adv")].sort_values(at)
    lines = []
    for _, r in df[df.snapshot.isna() if "snapshot" in df else slice(None)].iterrows():
        c = judge(r["contrast_ci_low"], r["contrast_ci_high"], CONTRAST)
        p = judge(r["polarization_ci_low"], r["polarization_ci_high"], POLARIZED)
        lines.append(f"- **{r.get('model', r['regime'])} ({r['states']}): high contrast between high- and low-attention areas (median "
                     f"contrast > {CONTRAST:g}, our bar): {c.value}.** Median contrast "
                     f"{interval_text(r['contrast'], r['contrast_ci_low'], r['contrast_ci_high'], 3)}; mean |2M - 1| "
                     f"{interval_text(r['polarization'], r['polarization_ci_low'], r['polarization_ci_high'], 3)} ({p.value} against "
                     f"{POLARIZED:g}); {_fmt(100 * r['share_below_0.1'])}% of values below 0.1, "
                     f"{_fmt(100 * r['share_above_0.9'])}% above 0.9.")
    if len(final) > 1:
        lines.append("- **Over training (bam_adv, clean), median contrast:** " + ", ".join(
            f"{int(s):,} steps {_fmt(c, 3)}" for s, c in zip(final[at], final.contrast)) + ".")
    return lines


def claim_line(c: Claim) -> str:
    """One claim as a page's verdict line, worded as the claims page judges it."""
    return f"- **{c.claim}: {c.verdict.value}.** {c.evidence}."
