"""Verdicts on the paper's claims, computed from our tables: each returns Markdown lines.

A verdict is "holds", "does not hold" or "pending" (the agents it needs are not trained yet), and says
which numbers decided it. Intervals are 95% bootstrap intervals over evaluation games; all of it is for
one training seed.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from barrel_lib import paper
from barrel_lib.paper import REGIME_LABELS, METRIC_LABELS


def _ours(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["status"].astype(str).str.startswith("ours")]


def _fmt(x: float, d: int = 1) -> str:
    return "n/a" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{x:.{d}f}"


# Table 2's "no drop of performance" (the paper's Inference paragraph): (1) the BAM layer, (2) adversarial
# training, each against the same network or regime without it
CLEAN_PAIRS = (("bam", "nature"), ("bam_adv", "nature_adv"), ("nature_adv", "nature"), ("bam_adv", "bam"))


def clean_pairs(g: pd.DataFrame) -> list[tuple[str, str, bool, pd.Series, pd.Series]]:
    """For each of ``CLEAN_PAIRS`` whose two default cells ``g`` (one game's computed rows, one kind of
    actions) holds: (with, without, holds, its row, the other's), where it holds unless the one with BAM or
    adversarial training is clearly worse (the top of its 95% interval below the other's bottom)."""
    clean = g[g.env == "default"].set_index("regime")
    return [(a, b, bool(clean.loc[a, "ci_high"] >= clean.loc[b, "ci_low"]), clean.loc[a], clean.loc[b])
            for a, b in CLEAN_PAIRS if a in clean.index and b in clean.index]


ADV_PAIRS = (("nature_adv", "nature"), ("bam_adv", "bam"))  # the paper: adversarial training "can improve" clean play


def clearly_better(g: pd.DataFrame, pairs=ADV_PAIRS) -> list[tuple[str, str, bool, pd.Series, pd.Series]]:
    """For each pair whose two default cells ``g`` holds: (with, without, better, its row, the other's),
    better when the bottom of the first's 95% interval lies above the top of the second's."""
    clean = g[g.env == "default"].set_index("regime")
    return [(a, b, bool(clean.loc[a, "ci_low"] > clean.loc[b, "ci_high"]), clean.loc[a], clean.loc[b])
            for a, b in pairs if a in clean.index and b in clean.index]


def reward_verdicts(df: pd.DataFrame, actions: str = "sampled") -> list[str]:
    """Table 2's claims: attacks hurt every regime; BAM and adversarial training cost nothing clean."""
    out = []
    ours = _ours(df)
    ours = ours[ours["actions"] == actions]
    for game, g in ours.groupby("game"):
        for regime, r in g.groupby("regime"):
            if set(r.env) != {"default", "attacked"}:  # one of the two cells is not computed yet
                out.append(f"- **{game} {REGIME_LABELS[regime]}: attacked play scores worse:** open, the "
                           f"{'attacked' if 'default' in set(r.env) else 'default'} cell ({actions} actions) is not computed yet.")
                continue
            d, a = r[r.env == "default"].iloc[0], r[r.env == "attacked"].iloc[0]
            holds = a["ci_high"] < d["ci_low"]
            out.append(f"- **{game} {REGIME_LABELS[regime]}: attacked play scores worse: "
                       f"{'holds' if holds else 'does not hold'}.** Default {_fmt(d['mean'])} "
                       f"[{_fmt(d['ci_low'])}, {_fmt(d['ci_high'])}], attacked {_fmt(a['mean'])} "
                       f"[{_fmt(a['ci_low'])}, {_fmt(a['ci_high'])}] ({actions} actions).")
        for better, base, holds, b, n in clean_pairs(g):
            out.append(f"- **{game}: {REGIME_LABELS[better]} does not lose clean performance against "
                       f"{REGIME_LABELS[base]}: {'holds' if holds else 'does not hold'}.** "
                       f"{_fmt(b['mean'])} [{_fmt(b['ci_low'])}, {_fmt(b['ci_high'])}] against "
                       f"{_fmt(n['mean'])} [{_fmt(n['ci_low'])}, {_fmt(n['ci_high'])}].")
        for adv, base, better, a, n in clearly_better(g):
            out.append(f"- **{game}: {REGIME_LABELS[adv]} scores better clean than {REGIME_LABELS[base]} (the paper: "
                       f"adversarial training \"can improve\" it): {'holds' if better else 'does not hold'}.** "
                       f"{_fmt(a['mean'])} [{_fmt(a['ci_low'])}, {_fmt(a['ci_high'])}] against "
                       f"{_fmt(n['mean'])} [{_fmt(n['ci_low'])}, {_fmt(n['ci_high'])}].")
    missing = df[df["status"] == "not trained yet"][["game", "regime"]].drop_duplicates()
    if len(missing):
        out.append(f"- **Pending:** {len(missing)} of {df[['game', 'regime']].drop_duplicates().shape[0]} agents are "
                   "not trained yet; their claims are open.")
    return out


def defense_verdicts(df: pd.DataFrame) -> list[str]:
    """Table 3's claims: attacks flip most actions even at small eps; recovery reverses some of them."""
    ours = _ours(df)
    if ours.empty and (df["status"] == "not computed yet").any():
        return ["- **Not computed yet:** `make book` computes these cells (the page was rendered with `cached_only`)."]
    if ours.empty:
        return [f"- **Pending:** {df['game'].iloc[0]} BAM-CNN-Adv. is not trained yet (`{df['command'].iloc[0]}`)."]
    out = []
    game = ours["game"].iloc[0]
    s = ours[ours.metric == "successful_attacks"].set_index("eps")
    t1 = ours[ours.metric == "reversed_top1"].set_index("eps")
    most = (s["ours"] > 50).all()
    out.append(f"- **{game}: attacks switch the action in most states at every epsilon: "
               f"{'holds' if most else 'does not hold'}.** Successful attacks: "
               + ", ".join(f"{_fmt(v)}% at {e:g}" for e, v in s["ours"].items()) + ".")
    for e in t1.index:
        no_recovery = 100 - s.loc[e, "ours"]  # what Reversed-TOP-1 is if recovery changes nothing
        helps = t1.loc[e, "ci_low"] > no_recovery
        out.append(f"- **eps {e:g}: recovery restores more clean actions than no recovery does: "
                   f"{'holds' if helps else 'does not hold'}.** Reversed-TOP-1 {_fmt(t1.loc[e, 'ours'])}% "
                   f"[{_fmt(t1.loc[e, 'ci_low'])}, {_fmt(t1.loc[e, 'ci_high'])}] against {_fmt(no_recovery)}% "
                   f"without recovery (the failed attacks); the paper reports {_fmt(t1.loc[e, 'paper'], 2)}%.")
    same = ours[ours.metric == "successful_attacks"].set_index("eps")["recovered_is_attacked"]
    out.append("- **What decides it:** the recovered action is the attacked action in "
               + ", ".join(f"{_fmt(v)}% of states at eps {e:g}" for e, v in same.items())
               + ". Where that share is near 100%, recovery changes no decision, whatever the attention map does "
               "to the activations (see the attention page for how polarized the maps are).")
    inside = ours[(ours.paper >= ours.ci_low) & (ours.paper <= ours.ci_high)]
    out.append(f"- **Agreement with the paper's numbers:** {len(inside)} of {len(ours)} of the paper's cells lie in "
               "our 95% interval.")
    return out


def summary_verdicts(df: pd.DataFrame) -> list[str]:
    """Table 1's claim: BAM-CNN-Adv. + recovery beats the best baseline under attack."""
    out = []
    for _, r in df.iterrows():
        if not str(r.get("status", "")).startswith("ours"):
            out.append(f"- **{r['game']} ({r['actions']} actions): {'pending' if r['status'] == 'not trained yet' else r['status']}**"
                       f" (`{r['command']}`).")
            continue
        holds = r["ratio_ci_low"] > 1
        out.append(f"- **{r['game']} ({r['actions']} actions): recovery beats the best baseline under attack: "
                   f"{'holds' if holds else 'does not hold'}.** {_fmt(r['recovery_mean'])} against "
                   f"{_fmt(r['baseline_mean'])} ({REGIME_LABELS[r['best_baseline']]}), ratio {_fmt(r['ratio'], 2)} "
                   f"[{_fmt(r['ratio_ci_low'], 2)}, {_fmt(r['ratio_ci_high'], 2)}]; the paper reports "
                   f"x{_fmt(r['paper_ratio'], 2)}. Baselines compared: {r['regimes_compared']} of 4."
                   + (f" {random_floor(r)}" if "random_mean" in r and not pd.isna(r["random_mean"]) else ""))
    return out


def random_floor_lines(df: pd.DataFrame, rand: pd.DataFrame, actions: str = "sampled", paper: bool = True) -> list[str]:
    """Table 2 against random play (``tables.random_table``): per game, which of our cells score clearly
    below it (the top of their interval under the bottom of random play's) and which of the paper's means
    lie below our random play's mean."""
    out = []
    ours = _ours(df)
    ours = ours[ours["actions"] == actions] if "actions" in ours else ours
    for _, r in _ours(rand).iterrows():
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
    ours = shares[shares.status == "ours"] if "status" in shares else shares.iloc[:0]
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
    ours = shares[shares.status == "ours"] if "status" in shares else shares.iloc[:0]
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
KEPT_BAR = 0.75  # Figure 2's "a significant part" of the perturbation removed: at most 3/4 of it kept (median)
MARGINAL = 1.25  # our bar for "marginal" inference time: at most 1.25x a Nature-CNN forward pass


def beyond_findings(results_dir) -> pd.DataFrame:
    """What the chapters beyond the paper found, one row each, from their tables (no verdict on a claim the
    paper did not make: each row says what was measured)."""
    from pathlib import Path

    r = Path(results_dir)
    read = lambda name: pd.read_csv(r / name) if (r / name).exists() else None
    rows = []
    a = read("beyond_adaptive_states.csv")
    if a is not None and "plain_fooled" in a:
        for (game, e), g in a[a.status == "ours"].groupby(["game", "eps"]):
            paper_attack, adaptive = (g[g.attack.str.startswith(p)].iloc[0] for p in ("paper", "adaptive"))
            rows.append({"question": f"Adaptive attack, {game}, eps {e:g}: is the recovered action still the clean one?",
                         "page": "beyond_adaptive",
                         "finding": f"not clean on {adaptive.recovered_fooled:.1f}% [{adaptive.recovered_fooled_low:.1f}, "
                                    f"{adaptive.recovered_fooled_high:.1f}] of states (paper's attack: {paper_attack.recovered_fooled:.1f}%)"})
    ab = read("beyond_ablation.csv")
    if ab is not None and "reading" in ab:
        clean = ab[(ab.status == "ours") & ab.eps.isna()]
        for (game, regime), g in clean.groupby(["game", "regime"]):
            rows.append({"question": f"Recovery on clean states, {game} {regime}: does it keep the agent's actions?",
                         "page": "beyond_ablation",
                         "finding": ", ".join(f"{x.reading}: {x.reversed_top1:.1f}% kept" for x in g.itertuples())})
    rows += readings_table1_findings(read("beyond_ablation_attacked_scores.csv"))
    for game in ("MsPacman", "Breakout", "SpaceInvaders"):
        sw = read(f"beyond_sweep_{game}.csv")
        if sw is None or "attack" not in sw:
            continue
        pgd = sw[(sw.status == "ours") & (sw.attack == "linf_pgd")]
        for regime, g in pgd.groupby("regime"):
            e = g.eps.min()
            x = g[g.eps == e].iloc[0]
            rows.append({"question": f"Smallest budget, {game} {regime}: does PGD switch actions at eps {e * 255:.0f}/255?",
                         "page": f"beyond_sweep_{game}",
                         "finding": f"{x.successful_attacks:.1f}% [{x.success_low:.1f}, {x.success_high:.1f}] of actions switched"})
    rows += bam_form_rows(read("beyond_bam_form_MsPacman.csv"))
    return pd.DataFrame(rows)


def bam_form_rows(bf: pd.DataFrame | None) -> list[dict[str, str]]:
    """The BAM-form experiment in one row: per epsilon, the product form's Reversed-TOP-1 against the sum form's
    (non-overlapping 95% intervals or not)."""
    from barrel_lib.beyond import compare_intervals

    if bf is None or "form" not in bf:
        return []
    ours = bf[(bf.status == "ours") & bf.eps.notna()]
    if set(ours.form) != {"sum", "product"}:
        return []
    parts = []
    for e, g in ours.groupby("eps"):
        s, p = (g[g.form == f].iloc[0] for f in ("sum", "product"))
        verdict = compare_intervals((s.reversed_top1_low, s.reversed_top1_high), (p.reversed_top1_low, p.reversed_top1_high))
        parts.append(f"eps {e:g}: {p.reversed_top1:.1f}% against {s.reversed_top1:.1f}% ({verdict})")
    return [{"question": f"BAM's gate, {ours.game.iloc[0]} BAM-CNN-Adv.: does the product form (BAM's code) recover "
                         "more than the sum (the BAM paper)?", "page": "beyond_bam_form",
             "finding": "Reversed-TOP-1 of the product form " + "; ".join(parts)}]


def readings_table1_findings(sc: pd.DataFrame | None) -> list[dict[str, str]]:
    """The ablation's "Table 1 under every reading", one finding per game, epsilon and way of acting: Table 1's
    ratio over the best attacked baseline under each reading, and under how many it is clearly above 1."""
    if sc is None or "over_baseline" not in sc:
        return []
    if "actions" not in sc:
        sc = sc.assign(actions="sampled")
    rows = []
    for (game, e, acts), g in sc[(sc.status == "ours") & sc.over_baseline.notna()].groupby(["game", "eps", "actions"], sort=False):
        b = g.iloc[0]
        rows.append({"question": f"Table 1 under every reading, {game}, eps {e:g}, {acts} actions: does recovered play beat "
                                 f"the best attacked baseline ({b.best_baseline}, {b.baseline_mean:.1f}) under each reading?",
                     "page": "beyond_ablation",
                     "finding": ", ".join(f"{x.reading}: x{x.over_baseline:.2f} [{x.over_baseline_low:.2f}, "
                                          f"{x.over_baseline_high:.2f}]" for x in g.itertuples())
                                + f" (clearly above 1 under {sum(g.over_baseline_low > 1)} of {len(g)} readings)"})
    return rows


def recovers_at(g: pd.DataFrame) -> list[float]:
    """The epsilons at which one agent's recovery (one reading's ablation rows) restores clearly more clean
    actions than no recovery: the bottom of Reversed-TOP-1's interval above 100 - % successful attacks."""
    att = g[g.eps.notna()]
    return [e for e, lo, s in zip(att.eps, att.reversed_top1_low, att.successful_attacks) if lo > 100 - s]


def maps_claims(ab: pd.DataFrame | None, reading: str = "mask") -> list[dict[str, str]]:
    """The Training paragraph: adversarial training "seems to be necessary to learn appropriate attention
    maps"; BAM-CNN's maps "were generally not suited to support the recovery". Per game with both BAM
    agents in the ablation: BAM-CNN-Adv.'s recovery clearly beats no recovery at some epsilon, BAM-CNN's at none
    (under ``reading``; partly if another reading recovers BAM-CNN's decisions)."""
    from barrel_lib.envs import GAMES

    out = []
    for game in GAMES:
        claim = {"claim": f"Training, {game}: only adversarial training gives attention maps that support recovery",
                 "page": "beyond_ablation"}
        g = ab[(ab.game == game) & (ab.reading == reading) & (ab.status == "ours")] if ab is not None and "reading" in ab else pd.DataFrame()
        if "regime" not in g or set(g.regime) != {"bam", "bam_adv"}:
            out.append({**claim, "status": "not yet trained", "evidence": "needs BAM-CNN and BAM-CNN-Adv. in the ablation"})
            continue
        adv, plain = recovers_at(g[g.regime == "bam_adv"]), recovers_at(g[g.regime == "bam"])
        fmt = lambda es: ", ".join(f"{e:g}" for e in es) or "none"  # noqa: E731
        others = ab[(ab.game == game) & (ab.reading != reading) & (ab.status == "ours") & (ab.regime == "bam")]
        also = [f"`{r}` at {fmt(recovers_at(x))}" for r, x in others.groupby("reading", sort=False) if recovers_at(x)]
        # holds under the default reading; partly where another reading of Algorithm 1 recovers BAM-CNN too
        status = ("partly" if also else "reproduced") if adv and not plain else "not reproduced"
        out.append({**claim, "status": status, "evidence": f"`{reading}` recovery clearly above no recovery at eps: "
                    f"BAM-CNN-Adv. {fmt(adv)}; BAM-CNN {fmt(plain)} (of {g.eps.nunique()} epsilons)"
                    + (f"; other readings recover BAM-CNN's decisions too: {', '.join(also)}" if also else "")})
    return out


FEW_RESTORED = 5.0  # % of states: a Reversed-TOP-1 below it restores almost no decisions


def scaling_claim(t1: pd.DataFrame | None, t3: dict[str, pd.DataFrame | None]) -> dict[str, str]:
    """The Results paragraph: Table 1's gains "scale with the success rate of the defense". Per pair of games
    with both numbers, Table 1's ratio (sampled actions) and Reversed-TOP-1 at Table 1's epsilon: the pair
    agrees when both order the two games alike, contradicts when both orders are clear (95% intervals
    apart) and opposite, else is undecided. The paper's own numbers are ordered alike for all three games."""
    from itertools import combinations

    eps = paper.TABLE2_EPSILON
    have: dict[str, tuple] = {}
    for game, t in t3.items():
        r1 = t1[(t1.game == game) & (t1.actions == "sampled")] if t1 is not None and "actions" in t1 else pd.DataFrame()
        r3 = t[(t.metric == "reversed_top1") & (t.eps == eps) & (t.status == "ours")] if t is not None and "status" in t else pd.DataFrame()
        if len(r1) and str(r1.status.iloc[0]).startswith("ours") and len(r3):
            a, b = r1.iloc[0], r3.iloc[0]
            have[game] = ((a.ratio, a.ratio_ci_low, a.ratio_ci_high), (b.ours, b.ci_low, b.ci_high))
    claim = {"claim": f"Results: Table 1's gain scales with the defense's success rate (Reversed-TOP-1 at eps {eps:g})",
             "page": "summary_table"}
    if len(have) < 2:
        return {**claim, "status": "not yet trained", "evidence": f"needs two games with Tables 1 and 3; have {len(have)}"}
    verdicts = []
    for g, h in combinations(sorted(have), 2):
        (rg, rh) = have[g][0], have[h][0]
        (dg, dh) = have[g][1], have[h][1]
        agree = np.sign(rg[0] - rh[0]) == np.sign(dg[0] - dh[0])
        clear = (rg[1] > rh[2] or rh[1] > rg[2]) and (dg[1] > dh[2] or dh[1] > dg[2])
        verdicts.append((g, h, "agrees" if agree else "contradicts" if clear else "undecided"))
    status = ("not reproduced" if any(v == "contradicts" for *_, v in verdicts) else
              "reproduced" if len(have) == len(t3) and all(v == "agrees" for *_, v in verdicts) else "partly")
    ev = "; ".join(f"{g}: x{_fmt(have[g][0][0], 2)}, {_fmt(have[g][1][0])}%" for g in sorted(have)) + " (ratio, Reversed-TOP-1); " + \
        ", ".join(f"{g} vs {h} {v}" for g, h, v in verdicts)
    if max(d[1][0] for d in have.values()) < FEW_RESTORED:
        ev += (f"; every Reversed-TOP-1 is under {FEW_RESTORED:g}%: recovery restores almost no argmax decision at this "
               "epsilon, so the order alone says little about why the scores differ")
    return {**claim, "status": status, "evidence": ev}


def table1_status(row) -> tuple[str, str]:
    """Table 1's verdict on one game's row, and its evidence: reproduced when the ratio's 95% interval lies
    above 1 (an interval that includes 1 shows no gain). A best baseline that scored 0 in every game leaves
    no ratio: then not reproduced if the recovered agent scored 0 in every game too (it beats nothing), and
    undetermined if it scored more."""
    baselines = f"{int(row.regimes_compared)} of 4 baselines"
    if not np.isfinite(row.ratio):
        if row.recovery_mean == 0:
            return "not reproduced", (f"the recovered agent and the best baseline scored 0 in every game (no ratio) vs "
                                      f"paper x{row.paper_ratio:.2f}; {baselines}")
        return "undetermined (the baseline scored 0)", (f"recovered {row.recovery_mean:.1f} against a best baseline of 0 "
                                                        f"(no ratio) vs paper x{row.paper_ratio:.2f}; {baselines}")
    status = "reproduced" if row.ratio_ci_low > 1 else "not reproduced"
    return status, (f"ratio {row.ratio:.2f} [{row.ratio_ci_low:.2f}, {row.ratio_ci_high:.2f}] vs paper "
                    f"x{row.paper_ratio:.2f}; {baselines}")


def table1_readings(status: str, ev: str, scores: pd.DataFrame | None, game: str, reading: str) -> tuple[str, str]:
    """Table 1's verdict (under ``reading``) against the other readings of Algorithm 1 in the ablation's
    attacked games: a reproduced claim that another reading does not reproduce is partly."""
    if scores is None or "over_baseline" not in scores:
        return status, ev
    g = scores[(scores.game == game) & (scores.status == "ours") & scores.over_baseline.notna() & (scores.reading != reading)
               & ((scores.actions == "sampled") if "actions" in scores else True)]  # sampled actions carry Table 1's verdict
    if not len(g):
        return status, ev
    fails = g[g.over_baseline_low <= 1]
    ev += "; other readings: " + ", ".join(f"`{x.reading}` x{x.over_baseline:.2f} [{x.over_baseline_low:.2f}, "
                                           f"{x.over_baseline_high:.2f}]" for x in g.itertuples())
    if status == "reproduced" and len(fails):
        status = "partly"
        ev += f" (not reproduced under {', '.join(f'`{x}`' for x in fails.reading)})"
    return status, ev


def inference_claim(cost: pd.DataFrame) -> dict[str, str]:
    """"BAM and recovery add only marginal inference time", at the smallest batch (1: one agent acting), on
    every CPU in ``cost`` (``beyond.inference_by_cpu``'s table, or one ``inference_cost`` table): reproduced if the slowest
    reading of recovery is within ``MARGINAL`` of Nature-CNN on every CPU, not reproduced if on none, partly
    otherwise."""
    cost = cost if "cpu" in cost else cost.assign(cpu="this CPU")
    parts, within = [], []
    for cpu, c in cost.groupby("cpu", sort=True):
        b = c[c.batch == c.batch.min()].set_index("model")
        worst = b.loc[[m for m in b.index if "recovery" in m], "ratio_to_nature"].max()
        within.append(worst <= MARGINAL)
        parts.append(f"{cpu}: BAM-CNN {b.loc['BAM-CNN', 'ratio_to_nature']:.2f}x, + recovery up to {worst:.2f}x")
    status = "reproduced" if all(within) else "not reproduced" if not any(within) else "partly"
    return {"claim": "Discussion: BAM and recovery add only marginal inference time", "page": "beyond_inference",
            "status": status,
            "evidence": f"batch {int(cost.batch.min())}, Nature-CNN = 1: {'; '.join(parts)} (our bar for marginal: {MARGINAL}x; "
                        f"within it on {sum(within)} of {len(within)} CPUs); parameters +1,993"}


def claims(results_dir) -> pd.DataFrame:
    """The paper's claims, each marked reproduced / partly / not reproduced / not yet trained from the
    tables the pages wrote to ``results_dir`` (95% intervals over games, one training seed)."""
    from pathlib import Path

    from barrel_lib.envs import GAMES

    r = Path(results_dir)
    read = lambda name: pd.read_csv(r / name) if (r / name).exists() else None
    rows = []
    t1 = read("table1_summary.csv")
    t1_json = r / "table1_summary.json"  # the reading Table 1 was computed under (its page's `variant`)
    t1_reading = json.loads(t1_json.read_text()).get("parameters", {}).get("variant", "mask") if t1_json.exists() else "mask"
    readings_scores = read("beyond_ablation_attacked_scores.csv")
    for game in GAMES:
        for actions in ("sampled", "argmax"):
            sel = t1[(t1.game == game) & (t1.actions == actions)] if t1 is not None and "actions" in t1 else None
            row = sel.iloc[0] if sel is not None and len(sel) else None
            if row is None and actions == "argmax":
                continue
            if row is not None and row.get("status") == "not computed yet":
                status, ev = "not computed yet", "run `make book`"
            elif row is None or not str(row.get("status", "")).startswith("ours"):
                status, ev = "not yet trained", "BAM-CNN-Adv. not shipped"
            else:
                status, ev = table1_status(row)
                if "of 4" in str(row.status) and status == "reproduced":
                    status = "partly"
                if "random_mean" in row and not pd.isna(row.random_mean):
                    ev += (f"; recovered play {against_random(row.recovery_over_random_low, row.recovery_over_random_high)}"
                           f" (x{row.recovery_over_random:.2f} of its {row.random_mean:.1f})")
                if actions == "sampled":
                    status, ev = table1_readings(status, ev, readings_scores, game, t1_reading)
            label = "" if actions == "sampled" else " (argmax actions: the control, does recovery change decisions?)"
            rows.append({"claim": f"Table 1, {game}: BAM-CNN-Adv. + recovery beats the best baseline under attack{label}",
                         "page": "summary_table", "status": status, "evidence": ev})
    t2 = read("table2_reward.csv")
    for game in GAMES:
        g = t2[(t2.game == game) & (t2.status == "ours") & (t2.actions == "sampled")] if t2 is not None else pd.DataFrame()
        n = g.regime.nunique() if len(g) else 0
        if n == 0:
            status, ev = "not yet trained", "no agent shipped"
        else:
            worse = [r_ for r_, x in g.groupby("regime")
                     if x[x.env == "attacked"].ci_high.iloc[0] < x[x.env == "default"].ci_low.iloc[0]]
            status = "not reproduced" if len(worse) < n else "reproduced" if n == 4 else "partly"
            ev = f"attacked clearly worse for {len(worse)} of {n} shipped regimes (of 4)"
        rows.append({"claim": f"Table 2, {game}: every agent scores noticeably worse under attack",
                     "page": "reward_table", "status": status, "evidence": ev})
        pairs = clean_pairs(g) if len(g) else []
        kept = [f"{a} vs {b}" for a, b, holds, *_ in pairs if holds]
        lost = [f"{a} vs {b}" for a, b, holds, *_ in pairs if not holds]
        status = ("not yet trained" if not pairs else "not reproduced" if lost else
                  "reproduced" if len(pairs) == len(CLEAN_PAIRS) else "partly")
        ev = (f"{len(kept)} of {len(pairs)} comparable pairs (of {len(CLEAN_PAIRS)}) not clearly worse clean"
              + (f"; clearly worse: {', '.join(lost)}" if lost else "")) if pairs else \
            "needs an agent with and one without BAM or adversarial training"
        rows.append({"claim": f"Table 2, {game}: neither the BAM layer nor adversarial training lowers clean performance",
                     "page": "reward_table", "status": status, "evidence": ev})
        better = clearly_better(g) if len(g) else []
        ref = paper.table2().set_index(["game", "regime", "env"])["mean"]
        said = ", ".join(f"{a} {ref[(game, a, 'default')]:.1f} vs {b} {ref[(game, b, 'default')]:.1f}" for a, b in ADV_PAIRS)
        status = ("not yet trained" if not better else "reproduced" if any(x[2] for x in better) else "not reproduced")
        ev = ("needs an agent with and one without adversarial training" if not better else
              "; ".join(f"{a} {_fmt(x['mean'])} [{_fmt(x.ci_low)}, {_fmt(x.ci_high)}] vs {b} {_fmt(y['mean'])} "
                        f"[{_fmt(y.ci_low)}, {_fmt(y.ci_high)}]: {'clearly better' if ok else 'not clearly better'}"
                        for a, b, ok, x, y in better) + f" ({len(better)} of {len(ADV_PAIRS)} pairs)") + f"; the paper: {said}"
        rows.append({"claim": f"Table 2, {game}: adversarial training can improve clean performance",
                     "page": "reward_table", "status": status, "evidence": ev})
    for game in GAMES:
        t3 = read(f"table3_defense_{game}.csv")
        ours = t3[t3.status == "ours"] if t3 is not None and "status" in t3 else pd.DataFrame()
        if ours.empty:
            computed = t3 is not None and (t3.status == "not computed yet").any()
            rows += [{"claim": f"Table 3, {game}: {c}", "page": f"defense_{game}",
                      "status": "not computed yet" if computed else "not yet trained",
                      "evidence": "run `make book`" if computed else "BAM-CNN-Adv. not shipped"} for c in TABLE3_CLAIMS]
            continue
        s = ours[ours.metric == "successful_attacks"].set_index("eps")
        t1_ = ours[ours.metric == "reversed_top1"].set_index("eps")
        most = int((s.ours > 50).sum())
        rows.append({"claim": f"Table 3, {game}: {TABLE3_CLAIMS[0]}", "page": f"defense_{game}",
                     "status": "reproduced" if most == len(s) else "partly" if most else "not reproduced",
                     "evidence": f"success > 50% at {most} of {len(s)} epsilons"})
        helps = [e for e in t1_.index if t1_.loc[e, "ci_low"] > 100 - s.loc[e, "ours"]]
        rows.append({"claim": f"Table 3, {game}: {TABLE3_CLAIMS[1]}", "page": f"defense_{game}",
                     "status": "reproduced" if len(helps) == len(t1_) else "partly" if helps else "not reproduced",
                     "evidence": f"Reversed-TOP-1 clearly above no recovery at eps {', '.join(f'{e:g}' for e in helps) or 'none'}"
                                 f" of {len(t1_)}"})
    rows.append(scaling_claim(t1, {g: read(f"table3_defense_{g}.csv") for g in GAMES}))
    rows += maps_claims(read("beyond_ablation.csv"))
    for game in GAMES:
        f2 = read(f"figure2_perturbation_{game}.csv")
        if f2 is None or f2.empty:
            continue
        x = f2[f2.figure].iloc[0] if "figure" in f2 else f2.iloc[0]
        rows.append({"claim": f"Figure 2, {game}: recovery removes a significant part of the perturbation",
                     "page": f"qualitative_{game}", "status": "reproduced" if x.kept_median < KEPT_BAR else "not reproduced",
                     "evidence": f"median share of the relative perturbation kept {x.kept_median:.3f} at eps {x.eps:g} "
                                 f"(`{x.variant}`, {int(x.n_states)} states; our bar {KEPT_BAR:g})"})
    cost = read("beyond_inference_by_cpu.csv")
    if cost is None:  # a results folder from before the per-CPU table: its one CPU
        cost = read("beyond_inference_cost.csv")
    if cost is not None and len(cost):
        rows.append(inference_claim(cost))
    for game in GAMES:
        a = read(f"attention_{game}.csv")
        if a is None or a.empty:
            continue
        final = a[(a.states == "clean") & a.get("snapshot", pd.Series(index=a.index, dtype=object)).isna()]
        for _, x in final.iterrows():
            rows.append({"claim": f"Attention, {game} {x.regime}: the maps are highly polarized", "page": f"attention_{game}",
                         "status": "reproduced" if x.polarization > 0.8 else "not reproduced",
                         "evidence": f"polarization {x.polarization:.3f} (1 = binary; our bar 0.8)"})
    return pd.DataFrame(rows)
