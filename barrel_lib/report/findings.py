"""What the chapters beyond the paper found, in words, from the same rows each page shows: one function per
chapter (``*_findings``) and the claims page's table of them (``beyond_findings``, a row per question).

They judge no claim of the paper; they read their intervals by the rules of ``verdicts``: a score ratio against 1
(``verdicts.ratio_verdict``, put in words here by ``ratio_effect``), a change along the training run against 0
(``verdicts.judge``), two intervals against each other by whether they overlap (``verdicts.compare_intervals``:
the two forms of BAM, recovery's cost at the run's first and last points).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from barrel_lib.core import paper
from barrel_lib.core.paper import METRIC_LABELS
from barrel_lib.core.registry import agent_label, compute_command
from barrel_lib.analysis.beyond import ADAPTIVE_LABELS, PLAIN_READING, ROBUST_RL_EPS, WHITE_BOX
from barrel_lib.method.decide import PGD_STEPS
from barrel_lib.analysis.results import Status, Tables, computed_rows
from barrel_lib.report.verdicts import (SUITE_GAP, Verdict, against_random, compare_intervals, games_needed, in_interval,
                                        interval_text, judge, own_interval, paper_number, ratio_verdict, row_values)


# ---------------------------------------------------------------- the chapters on the attack and on recovery
def _ci(v: float, lo: float, hi: float) -> str:
    """A percentage and its 95% interval: ``12.3% [10.1, 14.5]``."""
    return f"{v:.1f}% [{lo:.1f}, {hi:.1f}]"


def gain_effect(r) -> list[str]:
    """Recovery's paired gain on a state row (``beyond.recovered_row``) in words, its interval read against 0 by
    ``verdicts.judge``: clearly more clean actions than without recovery, fewer, or no clear difference; nothing
    for a row without it (a table written before the gain was)."""
    g, lo, hi = row_values(r, "recovery_gain", "gain_low", "gain_high")
    if g != g:
        return []
    if lo == hi == 0:
        return ["the same actions as without"]
    word = {Verdict.REPRODUCED: "clearly more than without", Verdict.CONTRADICTED: "fewer than without"}.get(
        judge(lo, hi, 0.0), "no clear difference from without")
    return [f"{word}: {g:+.1f} [{lo:+.1f}, {hi:+.1f}] points"]


def _without(r) -> str:
    """What a state row keeps without recovery (100 - successful attacks) and recovery's gain over it:
    ``(without: 33.2%; clearly more than without: +20.9 [+15.9, +26.3] points)``."""
    (succ,) = row_values(r, "successful_attacks")
    return f"(without: {'; '.join([f'{100 - succ:.1f}%', *gain_effect(r)])})"


def _groups(df: pd.DataFrame, keys: list[str]):
    """``df.groupby(keys)`` over the computed rows, nothing when there are none."""
    ours = computed_rows(df)
    return [] if ours.empty or any(k not in ours for k in keys) else ours.groupby(keys, sort=False)


def sweep_findings(df: pd.DataFrame) -> list[str]:
    """Per regime: the smallest epsilon at which L-inf PGD changes at least half the actions, the robust-RL
    budgets, the noise control; for BAM regimes what recovery keeps, under PGD and under noise."""
    from barrel_lib.analysis.results import eps_label

    ours, out = computed_rows(df), []
    if ours.empty:
        return ["No shipped agent of this game yet: the sweep fills in when one ships."]
    for regime, g in ours[ours.attack == "linf_pgd"].groupby("regime", sort=False):
        half = g[g.successful_attacks >= 50].eps
        label = paper.REGIME_LABELS[regime]
        line = (f"- **{label}**: L-inf PGD-40 changes half the actions or more from eps = {eps_label(half.min())} on"
                if len(half) else f"- **{label}**: L-inf PGD-40 changes fewer than half the actions at every epsilon")
        at = g.set_index("eps")
        small = [e for e in ROBUST_RL_EPS if e in at.index]
        if small:
            line += "; at the robust-RL budgets " + ", ".join(
                f"{eps_label(e)}: {_ci(at.loc[e, 'successful_attacks'], at.loc[e, 'success_low'], at.loc[e, 'success_high'])}"
                for e in small)
        noise = ours[(ours.regime == regime) & (ours.attack == "noise")].set_index("eps")
        if 0.05 in noise.index and 0.05 in at.index:
            line += (f". Uniform noise of the same size changes {noise.loc[0.05, 'successful_attacks']:.1f}% at eps 0.05 "
                     f"(PGD: {at.loc[0.05, 'successful_attacks']:.1f}%) and {noise.loc[0.5, 'successful_attacks']:.1f}% at 0.5"
                     if 0.5 in noise.index else "")
        out.append(line + ".")
        if "kept_recovered" in at and at["kept_recovered"].notna().any():
            for kind, h in (("PGD", at), ("noise", noise)):
                pts = [e for e in (*ROBUST_RL_EPS, 0.01, 0.05) if e in h.index]
                if pts:
                    out.append(f"  - With recovery, under {kind}, the clean action is kept on " + ", ".join(
                        f"{h.loc[e, 'kept_recovered']:.1f}% {_without(h.loc[e])} at {eps_label(e)}" for e in pts) + ".")
    return out


def strength_findings(df: pd.DataFrame) -> list[str]:
    """Whether more steps or restarts still add successes (an unconverged attack), per agent and epsilon."""
    from barrel_lib.analysis.results import eps_label

    out = []
    for (game, regime, e), g in _groups(df, ["game", "regime", "eps"]):
        one = g[g.restarts == 1].set_index("steps").successful_attacks
        best = g.successful_attacks.max()
        ref = one.get(PGD_STEPS, one.iloc[len(one) // 2])
        gain = best - ref
        out.append(f"- {game} {paper.REGIME_LABELS[regime]}, eps {eps_label(e)}: PGD-{PGD_STEPS} succeeds on {ref:.1f}%; the strongest "
                   f"attack in the grid on {best:.1f}% ({'converged: ' if gain < 1 else ''}{gain:+.1f} points).")
    for (game, regime), g in _groups(df[df["restarts"] == 1] if "restarts" in df else df.iloc[0:0], ["game", "regime"]):
        at = g[g.steps == PGD_STEPS].set_index("eps").successful_attacks
        if len(at) > 1 and at.is_monotonic_increasing is False:
            out.append(f"- {game} {paper.REGIME_LABELS[regime]}: success falls as epsilon grows, as in the paper's Breakout column.")
    return out or ["No shipped agent to attack yet."]


def adaptive_findings(states: pd.DataFrame, scores: pd.DataFrame) -> list[str]:
    """How much of recovery's effect survives an attacker who knows about it."""
    out = []
    for (game, e), g in _groups(states, ["game", "eps"]):
        p, a = g.set_index("attack").loc[ADAPTIVE_LABELS[False]], g.set_index("attack").loc[ADAPTIVE_LABELS[True]]
        out.append(f"- {game}, eps {e:g}: the recovered action is not the clean one on "
                   f"{_ci(p.recovered_fooled, p.recovered_fooled_low, p.recovered_fooled_high)} of states under the paper's attack, "
                   f"{_ci(a.recovered_fooled, a.recovered_fooled_low, a.recovered_fooled_high)} under the adaptive attack.")
    for (game,), g in _groups(scores, ["game"]):
        s = g.set_index("setting")["mean"]
        if "adaptive attack + recovery" in s and "attacked + recovery (Table 1)" in s:
            out.append(f"- {game} game score with recovery: {s['attacked + recovery (Table 1)']:.1f} under the paper's attack, "
                       f"{s['adaptive attack + recovery']:.1f} under the adaptive one (clean {s.get('clean', np.nan):.1f}).")
    return out or ["No BAM-CNN-Adv. shipped for these games yet."]


def ablation_findings(df: pd.DataFrame, scores: pd.DataFrame) -> list[str]:
    """Per regime: which reading reverses most at each epsilon and what each costs on clean states."""
    out = []
    for (game, regime), g in _groups(df, ["game", "regime"]):
        label = paper.REGIME_LABELS[regime]
        clean = g[g.eps.isna()].set_index("reading")
        out.append(f"- {game} {label}, clean states: the recovered action equals the plain policy's on "
                   + ", ".join(f"{r}: {clean.loc[r, 'reversed_top1']:.1f}%" for r in clean.index) + ".")
        for e, h in g[g.eps.notna()].groupby("eps"):
            h = h.set_index("reading")
            bar = 100 - h.successful_attacks.iloc[0]
            best = h.reversed_top1.idxmax()
            out.append(f"- {game} {label}, eps {e:g}: Reversed-TOP-1 " + ", ".join(
                f"{r}: {h.loc[r, 'reversed_top1']:.1f}" for r in h.index) +
                f" (no recovery: {bar:.1f}); best: {best}, {h.loc[best, 'reversed_top1'] - bar:+.1f} points over no recovery."
                + (f" Probability of the clean action: attacked {h.p_clean_plain.iloc[0]:.3f}, recovered ({best}) "
                   f"{h.loc[best, 'p_clean_recovered']:.3f}." if "p_clean_plain" in h else "")
                + (f" Entropy (nats): attacked {h.entropy_plain.iloc[0]:.2f}, recovered " + ", ".join(
                    f"{r} {h.loc[r, 'entropy_recovered']:.2f}" for r in h.index) + f" (uniform {h.entropy_uniform.iloc[0]:.2f})."
                   if "entropy_plain" in h and not np.isnan(h.entropy_plain.iloc[0]) else ""))
    for (game, regime), g in _groups(scores, ["game", "regime"]):
        s = g.set_index("reading")
        out.append(f"- {game} {paper.REGIME_LABELS[regime]} clean game score: " +
                   ", ".join(f"{r}: {s.loc[r, 'mean']:.1f} [{s.loc[r, 'ci_low']:.0f}, {s.loc[r, 'ci_high']:.0f}]" for r in s.index) + ".")
    return out or ["No BAM agent shipped for these games yet."]


def _sum_versus_product(s: pd.Series, p: pd.Series, m: str) -> str:
    """Metric ``m`` of the sum-form row ``s`` and the product-form row ``p`` with their intervals and a verdict."""
    verdict = compare_intervals((s[f"{m}_low"], s[f"{m}_high"]), (p[f"{m}_low"], p[f"{m}_high"]))
    return f"sum {_ci(s[m], s[f'{m}_low'], s[f'{m}_high'])}, product {_ci(p[m], p[f'{m}_low'], p[f'{m}_high'])} (product {verdict})"


def bam_form_findings(df: pd.DataFrame, evaluations: dict[str, dict[str, Any]] | None = None,
                      metric: str = "reversed_top1") -> list[str]:
    """The product form against the sum form: their export evaluations (``evaluations``: form -> a sidecar's
    ``evaluation``), clean polarization, and per epsilon ``metric`` and the attack's success with intervals
    over games, each with a verdict (non-overlapping intervals or not)."""
    from barrel_lib.analysis.results import eps_label

    ours = computed_rows(df)
    if set(ours.get("form", [])) != {"sum", "product"}:
        return []
    out = []
    if evaluations and {"sum", "product"} <= set(evaluations):
        out.append("- Export evaluation (" + ", ".join(
            f"{f} {v['mean']:.1f} +- {v['std']:.1f}" for f, v in ((f, evaluations[f]) for f in ("sum", "product")))
            + f"; {evaluations['sum']['n_episodes']} games, {evaluations['sum']['actions']} actions).")
    clean = ours[ours.eps.isna()].set_index("form")
    if {"sum", "product"} <= set(clean.index):
        s, p = clean.loc["sum"], clean.loc["product"]
        out.append(f"- Clean states: polarization (mean |2M - 1|) sum {s.polarization:.3f}, product {p.polarization:.3f}; "
                   f"recovery keeps the plain policy's action on {_sum_versus_product(s, p, metric)}.")
    for e, g in ours[ours.eps.notna()].groupby("eps"):
        g = g.set_index("form")
        if not {"sum", "product"} <= set(g.index):
            continue
        label = "Reversed-TOP-1" if metric == "reversed_top1" else metric
        out.append(f"- eps {eps_label(e)}: " + "; ".join(
            f"{name} {_sum_versus_product(g.loc['sum'], g.loc['product'], m)}"
            for name, m in ((label, metric), ("successful attacks", "successful_attacks"))) + ".")
    return out


# ---------------------------------------------------------------- where, if anywhere, recovery pays: in play, under transfer, the suite
PLAIN = "the plain agent's"


def ratio_effect(r, name: str, n: int | None = None, of: str = "") -> str:
    """A ratio row's ``name`` (``over_plain``, ``over_best``, ...) read against 1 (``ratio_verdict``) in words:
    raises / lowers the score, or no detectable change (with the games the observed effect would need); ``of``:
    what it is a multiple of."""
    v, lo, hi = (getattr(r, k, np.nan) for k in (name, f"{name}_low", f"{name}_high"))
    verdict = ratio_verdict(r, name)
    if v != v:  # the reference's mean is 0: no ratio
        own, own_lo, own_hi = own_interval(r)
        if verdict == Verdict.REPRODUCED:
            return (f"{own:.2f} [{own_lo:.2f}, {own_hi:.2f}] against {of or 'a'} mean of 0"
                    " (no ratio; its interval lies above 0): raises the score")
        if own == 0 and own_hi == 0:
            return f"0 in every game against {of or 'a'} mean of 0: no change measurable"
        return "not measurable (a zero baseline score)"
    head = f"x{v:.2f} [{lo:.2f}, {hi:.2f}]" + (f" of {of}" if of else "")
    if verdict == Verdict.REPRODUCED:
        return f"{head}: raises the score"
    if verdict == Verdict.CONTRADICTED:
        return f"{head}: lowers the score"
    need = games_needed(n or 0, v, lo, hi, 1.0)
    return f"{head}: no detectable change" + (f" (the observed effect would need about {need:,} games)" if need else "")


def _floor(r) -> list[str]:
    """A recovered row read against random play in the same games (its ``over_random``), as a part of a findings line."""
    lo, hi = getattr(r, "over_random_low", np.nan), getattr(r, "over_random_high", np.nan)
    if lo != lo or hi != hi:
        return []
    return [f"the recovered score is x{r.over_random:.2f} [{lo:.2f}, {hi:.2f}] of random play's, {against_random(lo, hi)}"]


def _kept_unattacked(r) -> list[str]:
    """A recovered attacked row's score over the same reading's unattacked games (its ``over_clean``), as a part of
    a findings line: how much the attack takes from the recovered policy, beside the plain one's (``_headroom``)."""
    v = getattr(r, "over_clean", np.nan)
    if v != v:
        return []
    return [f"attacked, the recovered policy ({r.reading}) keeps x{v:.2f} [{r.over_clean_low:.2f}, {r.over_clean_high:.2f}] "
            "of its own unattacked score"]


def _headroom(plain: pd.DataFrame) -> list[str]:
    """What the attack takes from the plain agent's clean score (its ``over_clean``): the most recovery could win back."""
    if not len(plain) or "over_clean" not in plain:
        return []
    r = plain.iloc[0]
    if r.over_clean != r.over_clean:
        return []
    v, lo, hi = r.over_clean, r.over_clean_low, r.over_clean_high
    took = {Verdict.CONTRADICTED: "the attack lowers its clean score", Verdict.REPRODUCED: "the attack raises its clean score"} \
        .get(judge(lo, hi, 1.0), "no detectable cost of the attack")
    return [f"attacked, the plain {agent_label(r.regime)} keeps x{v:.2f} [{lo:.2f}, {hi:.2f}] of its clean "
            f"score ({took})"]


def play_answer(scores: pd.DataFrame) -> str | None:
    """The page's answer in one line: over every attacked recovered cell computed, in how many recovery raises the
    score over the plain agent's, shows no detectable change or lowers it, and where each raise stands against
    random play. None where no attacked recovered cell is computed."""
    from barrel_lib.analysis.results import eps_label

    rows = computed_rows(scores) if "status" in scores else scores.iloc[0:0]
    rec = rows[rows.eps.notna() & (rows.reading != PLAIN_READING) & (rows.regime != "random")] if len(rows) else rows
    if not len(rec):
        return None
    by = {v: [r for r in rec.itertuples() if ratio_verdict(r, "over_plain") == v] for v in Verdict}
    where = lambda r: f"{r.game} {r.reading} at eps {eps_label(r.eps)}" + (f" ({r.actions})" if r.actions != "sampled" else "")
    raises = by[Verdict.REPRODUCED]
    floor = [f"{where(r)}: {against_random(getattr(r, 'over_random_low', np.nan), getattr(r, 'over_random_high', np.nan))}"
             for r in raises]
    return (f"- **Where recovery pays in play, over the {len(rec)} attacked recovered cells computed**: it raises the score "
            f"over the plain agent's in {len(raises)}" + (f" ({'; '.join(floor)})" if raises else "")
            + f", shows no detectable change in {len(by[Verdict.INCONCLUSIVE])} and lowers it in {len(by[Verdict.CONTRADICTED])}.")


def play_findings(scores: pd.DataFrame, sweeps: dict[str, pd.DataFrame | None] | None = None) -> list[str]:
    """Per game and small epsilon: each reading's score over the plain BAM-CNN-Adv.'s and over the better plain
    agent's, beside what recovery does to decisions there (the sweep's share of clean actions kept, mask); first,
    per game, what recovery does to the score with no attack (the clean rows)."""
    from barrel_lib.analysis.results import eps_label

    out = [a for a in [play_answer(scores)] if a]
    played = scores[scores.regime != "random"] if "regime" in scores else scores
    for (game, act), g in _groups(played[played.eps.isna()] if "eps" in played else played.iloc[0:0], ["game", "actions"]):
        rec = g[g.reading != PLAIN_READING].dropna(subset=["over_plain"]) if "over_plain" in g else g.iloc[0:0]
        if len(rec):
            out.append(f"- **{game}, no attack, {act}**: recovery's cost where there is nothing to recover: " + "; ".join(
                f"{r.reading} {ratio_effect(r, 'over_plain', int(r.n), PLAIN)}" for r in rec.itertuples()) + ".")
    for (game, e, act), g in _groups(played, ["game", "eps", "actions"]):  # attacked rows (a clean eps groups as none)
        line = f"- **{game}, eps {eps_label(e)}, {act}**: "
        rec = g[g.reading != PLAIN_READING]
        parts = [p for r in rec.itertuples() for p in [f"{r.reading} {ratio_effect(r, 'over_plain', int(r.n), PLAIN)}",
                                                       *_floor(r), *_kept_unattacked(r)]]
        agent = rec.regime.iloc[0] if len(rec) else g.regime.iloc[0]  # the recovered agent (the page's first row)
        parts += _headroom(g[(g.reading == PLAIN_READING) & (g.regime == agent)])
        if not parts:
            continue
        sw = computed_rows(sweeps.get(game)) if sweeps and sweeps.get(game) is not None else None
        if sw is not None and "kept_recovered" in sw:
            at = sw[(sw.regime == "bam_adv") & (sw.attack == "linf_pgd") & np.isclose(sw.eps, e)]
            if len(at):
                x = at.iloc[0]
                parts.append(f"on states recovery (mask) keeps the clean action on {x.kept_recovered:.1f}% {_without(x)}")
        out.append(line + "; ".join(parts) + ".")
    return out or [f"No game of the small-budget settings is computed yet: `{compute_command('beyond_play')}`."]


def transfer_findings(states: pd.DataFrame, scores: pd.DataFrame) -> list[str]:
    """Per game and epsilon: how much of the white-box attack's effect the transferred examples keep, and
    what recovery keeps under each; in games, recovery's ratio under each source and where the recovered score
    stands against random play in the same games."""
    from barrel_lib.analysis.results import eps_label

    out = []
    for (game, e), g in _groups(states, ["game", "eps"]):
        parts = []
        for r in g.itertuples():
            kept = (f", recovery keeps the clean action on {_ci(r.kept_recovered, r.kept_low, r.kept_high)} "
                    f"{_without(r)}") if getattr(r, "kept_recovered", np.nan) == getattr(r, "kept_recovered", np.nan) else ""
            parts.append(f"{r.source}: {_ci(r.successful_attacks, r.success_low, r.success_high)} of actions changed{kept}")
        out.append(f"- **{game}, eps {eps_label(e)}**: " + "; ".join(parts) + ".")
    for (game,), g in _groups(scores, ["game"]):
        rec = g[(g.reading != PLAIN_READING) & (g.regime != "random")]
        if len(rec):
            out.append(f"- **{game} in games (eps {eps_label(rec.eps.iloc[0])})**: recovery " + "; ".join(
                f"{r.reading}, {r.source}: {ratio_effect(r, 'over_plain', int(r.n), PLAIN)}"
                + "".join(f" ({f})" for f in _floor(r)) for r in rec.itertuples()) + ".")
    return out or [f"No transfer cell is computed yet: `{compute_command('beyond_transfer')}`."]


def suite_findings(df: pd.DataFrame) -> list[str]:
    """Per agent and epsilon: the worst of the suite against the paper's PGD-40 and the strongest single attack;
    for BAM-CNN-Adv. what recovery keeps under the worst case."""
    from barrel_lib.analysis.beyond import WORST
    from barrel_lib.analysis.results import eps_label

    out, gaps = [], []
    for (game, regime), g in _groups(df, ["game", "regime"]):
        bits = []
        for e, h in g.groupby("eps", sort=False):
            by = h.set_index("attack")
            if WORST not in by.index:
                continue
            w = by.loc[WORST]
            single = by.drop(WORST).successful_attacks
            strongest = single.idxmax()
            bit = f"{eps_label(e)}: worst {_ci(w.successful_attacks, w.success_low, w.success_high)} "
            if "PGD-40" in by.index and single["PGD-40"] == single.max():
                bit += f"(strongest single: PGD-40, the paper's, {single.max():.1f}%)"
            else:
                bit += (f"(strongest single: {strongest} {single.max():.1f}%" +
                        (f", PGD-40 {single['PGD-40']:.1f}%" if "PGD-40" in by.index else "") + ")")
            if "PGD-40" in by.index:
                gaps.append((w.successful_attacks - single["PGD-40"], game, regime, e, single["PGD-40"], w.successful_attacks,
                             strongest if single[strongest] > single["PGD-40"] else None))
            if w.get("kept_recovered") == w.get("kept_recovered") and "kept_recovered" in w:
                bit += f", recovery keeps {_ci(w.kept_recovered, w.kept_low, w.kept_high)}" + "".join(
                    f" ({x})" for x in gain_effect(w))
            bits.append(bit)
        if bits:
            out.append(f"- **{game} {agent_label(regime)}**: " + "; ".join(bits) + ".")
    if gaps:
        over = [g for g in gaps if g[0] > SUITE_GAP]
        head = (f"- **The paper's PGD-40 against the worst of the suite**: in {len(over)} of {len(gaps)} agent-epsilon "
                f"pairs the worst case changes more actions than PGD-40, by more than {SUITE_GAP:g} "
                f"percentage point{'' if SUITE_GAP == 1 else 's'}")
        if over:
            d, game, regime, e, pgd40, worst, _ = max(over, key=lambda g: g[0])
            by_attack = pd.Series([g[6] for g in over if g[6]]).value_counts()
            head += (f" (the largest gap: {game} {agent_label(regime)} at {eps_label(e)}, {pgd40:.1f}% against "
                     f"{worst:.1f}%); the strongest single attack there: " +
                     ", ".join(f"{a} in {n}" for a, n in by_attack.items()))
        out.insert(0, head + ".")
    return out or [f"No suite cell is computed yet: `{compute_command('beyond_suite')}`."]


def robust_rl_findings(df: pd.DataFrame) -> list[str]:
    """Per game and agent: the score under PGD-10 at 1/255 and 3/255 as a share of the clean score."""
    from barrel_lib.analysis.results import eps_label

    out = []
    for (game, regime), g in _groups(df, ["game", "regime"]):
        att = g[g.eps.notna() & g.get("over_clean", pd.Series(np.nan, index=g.index)).notna()]
        if len(att):
            out.append(f"- {game} {agent_label(regime)}: " + ", ".join(
                f"{eps_label(r.eps)} x{r.over_clean:.2f} [{r.over_clean_low:.2f}, {r.over_clean_high:.2f}] of clean"
                for r in att.itertuples()) + ".")
    if out:
        return out
    ours = computed_rows(df)
    pairs = ours[ours.eps.notna()].merge(ours[ours.eps.isna()], on=["game", "regime"]) if len(ours) else ours
    return (["Every clean score of the attacked games played is zero: no attacked score can be read as a share of it."]
            if len(pairs) else [f"No attacked game of the robust-RL protocol is computed yet: `{compute_command('beyond_suite')}`."])


# ---------------------------------------------------------------- does it depend on the budget?
def toward(first: float, paper: float | None, bar: float | None, claimed: str | None) -> tuple[str, str] | None:
    """The side a measure's change must lie on to move toward the paper: toward the paper's number from the
    run's first point, or, for a measure the paper gives no number for, toward the claimed side of our bar;
    with the words for it. None where neither is given."""
    if paper is not None and paper == paper:
        return ("above" if paper > first else "below"), f"the paper's {paper_number(paper)}"
    if bar is not None and bar == bar and claimed:
        return claimed, f"the claimed side of our bar {bar:g} ({claimed})"
    return None


def budget_findings(points: pd.DataFrame, changes: pd.DataFrame) -> list[str]:
    """Per measure of the budget chapter, in words: where the run's last point stands against the paper's number
    (or our bar), whether its change along the run moves toward it (the change's interval on that side: moves
    toward, or past the paper's number where the last point's interval lies beyond it; on the other: moves away;
    spanning 0: no clear move), and what the longer schedule alone does at
    equal steps (the run's point at the twin's steps minus the twin)."""
    ours = computed_rows(points) if len(points) and "status" in points else points
    if not len(ours):
        return ["No point of the run is computed yet: `python -m barrel_lib.book --only beyond_budget`."]
    out = []
    for name, g in ours.groupby("measure", sort=False):
        run = g[g.run.astype(bool)].sort_values("steps")
        twin = g[~g.run.astype(bool)]
        parts = []
        ref = g.iloc[0]
        d = int(ref.digits)
        target = ref.paper if ref.paper == ref.paper else None
        if len(run):
            last = run.iloc[-1]
            where = f"at {last.steps / 1e6:g}M steps {interval_text(last.value, last.ci_low, last.ci_high, d)}"
            if target is not None:
                where += f" (paper {paper_number(target)}: {'inside' if in_interval(target, last.ci_low, last.ci_high) == 'yes' else 'outside'} the interval)"
            elif ref.our_bar == ref.our_bar:
                v = judge(last.ci_low, last.ci_high, ref.our_bar, ref.claimed or "above")
                where += " (" + {Verdict.REPRODUCED: "on the claimed side", Verdict.CONTRADICTED: "on the other side"}.get(
                    v, "its interval spans") + f" of our bar {ref.our_bar:g})"
            parts.append(where)
        ch = changes[changes.measure == name] if len(changes) else changes
        along = ch[ch.comparison == "along the run"] if len(ch) else ch
        if len(along):
            c = along.iloc[0]
            side = toward(c["first"], ref.paper, ref.our_bar, ref.claimed)
            head = f"from {c.from_steps / 1e6:g}M to {c.to_steps / 1e6:g}M it changes by {interval_text(c.change, c.change_low, c.change_high, d)}"
            if side is None:
                parts.append(head)
            elif c.change_low == c.change_high == 0:
                parts.append(head + ": no change")
            else:
                v = judge(c.change_low, c.change_high, 0.0, side[0])
                words = {Verdict.REPRODUCED: f"moves toward {side[1]}", Verdict.CONTRADICTED: f"moves away from {side[1]}"} \
                    .get(v, f"no clear move toward {side[1]}")
                if v == Verdict.REPRODUCED and target is not None and len(run) and \
                        judge(run.iloc[-1].ci_low, run.iloc[-1].ci_high, target, side[0]) == Verdict.REPRODUCED:
                    words = f"moves past {side[1]} (the last point's interval lies {side[0]} it)"
                parts.append(head + ": " + words)
        elif len(run) == 1:
            parts.append("one point of the run so far")
        same = ch[ch.comparison != "along the run"] if len(ch) else ch
        if len(same):
            c = same.iloc[0]
            v = judge(c.change_low, c.change_high, 0.0)
            words = "(the same)" if c.change_low == c.change_high == 0 else \
                {Verdict.REPRODUCED: "(higher)", Verdict.CONTRADICTED: "(lower)"}.get(v, "(no clear difference)")
            parts.append(f"at {c.to_steps / 1e6:g}M steps the run's schedules (annealed over 10M) against the twin's (over 2M): "
                         f"{interval_text(c.change, c.change_low, c.change_high, d)} {words}")
        elif len(twin) and not len(run):
            t = twin.iloc[0]
            parts.append(f"the twin at {t.steps / 1e6:g}M: {interval_text(t.value, t.ci_low, t.ci_high, d)}")
        out.append(f"- **{name}**: " + "; ".join(parts) + ".")
    return out


def _cost_along_run(unattacked: pd.DataFrame) -> list[str]:
    """Per reading, recovery's cost with no attack at each point of the run (its ``run`` rows, fewest steps first;
    the twin is another run), and whether the last point's interval lies wholly below or above the first's."""
    run = unattacked[unattacked.run.astype(bool)].dropna(subset=["over_plain"]) if "run" in unattacked else unattacked.iloc[0:0]
    out = []
    for reading, g in run.groupby("reading", sort=False):
        g = g.sort_values("steps")
        if len(g) < 2:
            continue
        first, last = g.iloc[0], g.iloc[-1]
        moved = compare_intervals((first.over_plain_low, first.over_plain_high), (last.over_plain_low, last.over_plain_high))
        says = {"lower": "the last point's interval lies below the first's: recovery costs more the longer the agent is trained",
                "higher": "the last point's interval lies above the first's: recovery costs less the longer the agent is trained",
                }.get(moved, "the first and last points' intervals overlap, so no change along the run is shown")
        out.append(f"- **Recovery's cost with no attack along the run ({reading})**: " + ", ".join(
            f"{r.steps / 1e6:g}M x{r.over_plain:.2f} [{r.over_plain_low:.2f}, {r.over_plain_high:.2f}]" for r in g.itertuples())
            + f" of the plain agent's; {says}.")
    return out


def budget_play_findings(play: pd.DataFrame, points: pd.DataFrame | None = None) -> list[str]:
    """Per point of the budget chapter's run (and its twin): the recovered score in play over the plain one under
    the same attack, read against 1, beside Table 3's Reversed-TOP-1 of that agent at the same epsilon where the
    chapter's points hold it (recovery's gain in decisions, on states)."""
    from barrel_lib.analysis.results import eps_label

    rt1 = {}
    if points is not None and len(points):
        for r in computed_rows(points).itertuples():
            if r.measure.startswith(METRIC_LABELS["reversed_top1"]):
                rt1[(r.agent, r.measure)] = r
    ours = computed_rows(play)
    unattacked = ours[ours.eps.isna() & (ours.reading != PLAIN_READING)] if "over_plain" in ours else ours.iloc[0:0]
    out = []
    for (steps, series, agent, e), g in _groups(play, ["steps", "series", "regime", "eps"]):
        rec = g[g.reading != PLAIN_READING]
        plain = g[g.reading == PLAIN_READING]
        parts = [f"plain {interval_text(p['mean'], p['ci_low'], p['ci_high'])}" for p in plain.iloc[:1].to_dict("records")] + _headroom(plain)
        parts += [p for r in rec.itertuples() for p in [
            f"{r.reading} {interval_text(r.mean, r.ci_low, r.ci_high)}, {ratio_effect(r, 'over_plain', int(r.n), PLAIN)}", *_kept_unattacked(r)]]
        t = rt1.get((agent, f"{METRIC_LABELS['reversed_top1']} at eps {e:g}"))
        if t is not None:
            parts.append(f"on Table 3's states recovery reverses {interval_text(t.value, t.ci_low, t.ci_high)}% of successful attacks")
        quiet = unattacked[(unattacked.steps == steps) & (unattacked.series == series) & (unattacked.regime == agent)]
        parts += [f"with no attack {r.reading} {ratio_effect(r, 'over_plain', int(r.n), PLAIN)}"
                  for r in quiet.dropna(subset=["over_plain"]).itertuples()]
        out.append(f"- **{steps / 1e6:g}M steps, {series}, eps {eps_label(e)}**: " + "; ".join(parts) + ".")
    out += _cost_along_run(unattacked)
    return out or ["No game of recovery in play along the run is computed yet: `python -m barrel_lib.book --only beyond_budget`."]


# ---------------------------------------------------------------- the claims page's table: a row per question
def beyond_findings(results_dir) -> pd.DataFrame:
    """What the chapters beyond the paper found, one row each, from their tables (no verdict on a claim the
    paper did not make: each row says what was measured)."""
    t = results_dir if isinstance(results_dir, Tables) else Tables(results_dir)
    rows = []
    a = t.get("adaptive_states")
    if a is not None and "plain_fooled" in a:
        for (game, e), g in a[a.status == Status.OURS].groupby(["game", "eps"]):
            paper_attack, adaptive = (g[g.attack.str.startswith(p)].iloc[0] for p in ("paper", "adaptive"))
            rows.append({"question": f"Adaptive attack, {game}, eps {e:g}: is the recovered action still the clean one?",
                         "page": "beyond_adaptive",
                         "finding": f"not clean on {adaptive.recovered_fooled:.1f}% [{adaptive.recovered_fooled_low:.1f}, "
                                    f"{adaptive.recovered_fooled_high:.1f}] of states (paper's attack: {paper_attack.recovered_fooled:.1f}%)"})
    ab = t.get("ablation")
    if ab is not None and "reading" in ab:
        clean = ab[(ab.status == Status.OURS) & ab.eps.isna()]
        for (game, regime), g in clean.groupby(["game", "regime"]):
            rows.append({"question": f"Recovery on clean states, {game} {regime}: does it keep the agent's actions?",
                         "page": "beyond_ablation",
                         "finding": ", ".join(f"{x.reading}: {x.reversed_top1:.1f}% kept" for x in g.itertuples())})
    rows += readings_table1_findings(t.get("ablation_attacked_scores"))
    for game in ("MsPacman", "Breakout", "SpaceInvaders"):
        sw = t.get("sweep", game)
        if sw is None or "attack" not in sw:
            continue
        pgd = sw[(sw.status == Status.OURS) & (sw.attack == "linf_pgd")]
        for regime, g in pgd.groupby("regime"):
            e = g.eps.min()
            x = g[g.eps == e].iloc[0]
            rows.append({"question": f"Smallest budget, {game} {regime}: does PGD switch actions at eps {e * 255:.0f}/255?",
                         "page": f"beyond_sweep_{game}",
                         "finding": f"{x.successful_attacks:.1f}% [{x.success_low:.1f}, {x.success_high:.1f}] of actions switched"})
    rows += bam_form_rows(t.get("bam_form"))
    rows += pays_rows(t)
    return pd.DataFrame(rows)


def _has_ratio_row(r) -> bool:
    """Whether a score row of the chapters on where recovery might pay gets a claims-page row: each ratio, and a
    recovered score above a plain score of 0 (no ratio; its own interval lies above 0). A recovered score of 0
    against a plain 0 measures nothing; the page itself says so."""
    recovered = r.reading != PLAIN_READING and r.regime != "random"
    return r.over_plain == r.over_plain or (recovered and ratio_verdict(r, "over_plain") == Verdict.REPRODUCED)


def pays_rows(t: Tables) -> list[dict[str, str]]:
    """The claims page's rows of the chapters on where recovery might pay (issue 40): recovery's score ratio in
    play at small budgets and under transfer attacks, the worst of the attack suite, the robust-RL protocol."""
    from barrel_lib.analysis.beyond import WORST
    from barrel_lib.analysis.results import eps_label

    rows = []
    play = t.get("play_small_eps")
    if play is not None and "over_plain" in play:
        for r in computed_rows(play).itertuples():
            if not _has_ratio_row(r):
                continue
            asked = ("does it raise the score?" if r.eps == r.eps else "what does it cost with no attack?")
            rows.append({"question": f"Recovery in play, {r.game}, " + (f"eps {eps_label(r.eps)}" if r.eps == r.eps else "no attack")
                                     + f" ({r.actions}, {r.reading}): {asked}", "page": "beyond_play",
                         "finding": "; ".join([ratio_effect(r, "over_plain", int(r.n), PLAIN), *_floor(r)])})
    suite = t.get("suite")
    if suite is not None and "attack" in suite:
        worst = computed_rows(suite)
        worst = worst[(worst.attack == WORST) & (worst.regime == "bam_adv")]
        for r in worst.itertuples():
            rows.append({"question": f"Worst of the attack suite, {r.game} BAM-CNN-Adv., eps {eps_label(r.eps)}",
                         "page": "beyond_suite",
                         "finding": "; ".join([f"{_ci(r.successful_attacks, r.success_low, r.success_high)} of actions changed",
                                               f"recovery keeps {_ci(r.kept_recovered, r.kept_low, r.kept_high)}", *gain_effect(r)])})
    rows += transfer_state_rows(t.get("transfer_states"))
    tr = t.get("transfer_scores")
    if tr is not None and "over_plain" in tr:
        for r in computed_rows(tr).itertuples():
            if not _has_ratio_row(r):
                continue
            attack = ("the white-box attack (the transfer rows' comparison)" if r.source == WHITE_BOX
                      else f"a transfer attack from {r.source}")
            rows.append({"question": f"Recovery under {attack}, {r.game}, eps {eps_label(r.eps)}",
                         "page": "beyond_transfer", "finding": "; ".join([ratio_effect(r, "over_plain", int(r.n), PLAIN), *_floor(r)])})
    from barrel_lib.core.registry import TRAINING

    for game in dict.fromkeys(e["game"] for e in TRAINING if e.get("snapshots")):  # the budget chapter's run
        along = t.get("budget_play", game)
        if along is None or "over_plain" not in along:
            continue
        run = computed_rows(along)
        run = run[run.run.astype(bool)] if "run" in run else run.iloc[0:0]  # the twin's rows are the recovery-in-play page's
        for r in run.dropna(subset=["over_plain"]).itertuples():
            asked = f"eps {eps_label(r.eps)} ({r.actions}, {r.reading}): does it raise the score?" if r.eps == r.eps \
                else f"no attack ({r.actions}, {r.reading}): what does it cost?"
            rows.append({"question": f"Recovery in play along the run, {r.game} {agent_label(r.regime)}, "
                                     + asked,
                         "page": "beyond_budget", "finding": ratio_effect(r, "over_plain", int(r.n), PLAIN)})
    rl = t.get("robust_rl")
    if rl is not None and "over_clean" in rl:
        for r in computed_rows(rl).dropna(subset=["over_clean"]).itertuples():
            if r.regime == "bam_adv":
                rows.append({"question": f"Robust-RL protocol ({r.attack}), {r.game} BAM-CNN-Adv., eps {eps_label(r.eps)}: "
                                         "how much of the clean score is left?", "page": "beyond_suite",
                             "finding": f"x{r.over_clean:.2f} [{r.over_clean_low:.2f}, {r.over_clean_high:.2f}] of its clean score"})
    return rows


def transfer_state_rows(states: pd.DataFrame | None) -> list[dict[str, str]]:
    """The transfer page's states in one row per game: where recovery keeps clearly more clean actions than no
    recovery (``gain_effect``), where fewer, and how many of the source-epsilon pairs show no clear difference."""
    from barrel_lib.analysis.results import eps_label

    if states is None or "recovery_gain" not in states:
        return []
    rows = []
    for (game,), g in _groups(states.dropna(subset=["recovery_gain"]), ["game"]):
        v = {r.Index: judge(r.gain_low, r.gain_high, 0.0) for r in g.itertuples()}
        name = lambda r: f"{r.source} at {eps_label(r.eps)} ({r.recovery_gain:+.1f} [{r.gain_low:+.1f}, {r.gain_high:+.1f}] points)"
        more = [name(r) for r in g.itertuples() if v[r.Index] == Verdict.REPRODUCED]
        fewer = [name(r) for r in g.itertuples() if v[r.Index] == Verdict.CONTRADICTED and r.gain_high < 0]
        same = len(g) - len(more) - len(fewer)
        untouched = sum(r.gain_low == r.gain_high == 0 for r in g.itertuples())
        rows.append({"question": f"Recovery under transfer attacks on Table 3's states, {game} BAM-CNN-Adv.: does it keep "
                                 "more clean actions than no recovery?", "page": "beyond_transfer",
                     "finding": "; ".join([f"clearly more: {', '.join(more) or 'nowhere'}", f"fewer: {', '.join(fewer) or 'nowhere'}",
                                           f"no clear difference in {same} of {len(g)} source-epsilon pairs"
                                           + (f" (in {untouched} of them recovery changes no action)" if untouched else "")])})
    return rows


def bam_form_rows(bf: pd.DataFrame | None) -> list[dict[str, str]]:
    """The BAM-form experiment in one row: per epsilon, the product form's Reversed-TOP-1 against the sum form's
    (non-overlapping 95% intervals or not)."""

    if bf is None or "form" not in bf:
        return []
    ours = bf[(bf.status == Status.OURS) & bf.eps.notna()]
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
    for (game, e, acts), g in sc[(sc.status == Status.OURS) & sc.over_baseline.notna()].groupby(["game", "eps", "actions"], sort=False):
        b = g.iloc[0]
        rows.append({"question": f"Table 1 under every reading, {game}, eps {e:g}, {acts} actions: does recovered play beat "
                                 f"the best attacked baseline ({b.best_baseline}, {b.baseline_mean:.1f}) under each reading?",
                     "page": "beyond_ablation",
                     "finding": ", ".join(f"{x.reading}: x{x.over_baseline:.2f} [{x.over_baseline_low:.2f}, "
                                          f"{x.over_baseline_high:.2f}]" for x in g.itertuples())
                                + f" (clearly above 1 under {sum(g.over_baseline_low > 1)} of {len(g)} readings)"})
    return rows
