"""The chapters beyond the paper, computed on the same cells as the replication pages.

Every number here comes from ``tables.state_cell`` (states of an agent's own clean play, decided by
``decide`` in one ``Setting``) or ``tables.reward_cell`` (whole games), cached under the checkpoint's
sha256 and the parameters: there is no second attack-and-recover loop. The state-level tables are one loop,
``tables.state_rows``: each says which settings it asks of a regime and how a cell becomes its rows.

- ``sweep_table``: attack success and the clean action kept, with and without recovery, over epsilon
  from 1/255 to 0.5, for every regime and attack kind (L-inf PGD, FGSM, L2 PGD, uniform noise).
- ``strength_table``: has the attack converged? Success against PGD steps and random restarts.
- ``suite_table``: the robust-RL suite (PGD-10/40/100, MAD, FGSM) per agent and epsilon, and its worst case.
- ``transfer_table``: black-box attacks, crafted on another agent of the game and applied to BAM-CNN-Adv.
- ``adaptive_table`` / ``adaptive_scores``: PGD through Algorithm 1, aimed at the recovered policy.
- ``small_budget_scores``: whole games at eps 1/255 and 0.01, with and without recovery (where recovery
  restores decisions, does it restore score?).
- ``ablation_table`` / ``ablation_scores`` / ``clean_action_shares`` / ``polarization_bins``: what decides the
  recovery result.
- ``inference_cost``: forward time of Nature-CNN, BAM-CNN and BAM-CNN + recovery, as ratios in one run;
  ``inference_by_cpu`` keeps the latest such table of every CPU.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from typing import Any, Callable

import numpy as np
import pandas as pd
import torch

from barrel_lib.core import paper
from barrel_lib.core.registry import agent_label
from barrel_lib.method.attacks import ATTACK_LABELS, ATTACKS
from barrel_lib.training.checkpoints import REGIMES, regime_arch, train_command
from barrel_lib.method.decide import Setting
from barrel_lib.method.metrics import METRICS, Decisions, defense_metrics, recovery_gain
from barrel_lib.method.recovery import VARIANTS
from barrel_lib.method.envs import GAMES
from barrel_lib.analysis.results import RESULTS_DIR, Status, Tables, computed_rows
from barrel_lib.analysis.tables import (ACTIONS, NOT_COMPUTED, Budget, best_attacked_baseline, cell_decisions, missing_row,
                                        random_cell, reward_cell, score_row, share_rows, shipped, state_rows)
from barrel_lib.analysis.uncertainty import rate_ci, ratio_ci

SWEEP_EPS = (1 / 255, 3 / 255, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5)
ROBUST_RL_EPS = (1 / 255, 3 / 255)  # the budgets robust-RL work on Atari uses (SA-DQN, RADIAL-RL)
PLAIN_READING = "none (plain policy)"  # the reading column of a row played without recovery
OBS_VALUES = 4 * 84 * 84  # d, the number of values in one observation (L2 PGD's radius is eps * sqrt(d))


def is_bam(regime: str) -> bool:
    return regime_arch(regime)[0] == "bam"


def rates(d: Decisions, games: np.ndarray) -> dict[str, float]:
    """Each defense metric over all states with its 95% interval over games (``<name>_low``/``_high``)."""
    out = {k: v for k, v in defense_metrics(d).items() if not k.endswith("_of_successful")}
    for name, fn in METRICS.items():
        out[f"{name}_low"], out[f"{name}_high"] = rate_ci(fn(d), games)
    out["n_games"] = len(np.unique(games))
    return out


def success_row(d: Decisions, games: np.ndarray) -> dict[str, Any]:
    """% successful attacks over all states with its interval over games, and the state count."""
    lo, hi = rate_ci(METRICS["successful_attacks"](d), games)
    return {"status": Status.OURS, "successful_attacks": 100 * float(np.mean(METRICS["successful_attacks"](d))),
            "success_low": lo, "success_high": hi, "n_states": len(d.clean)}


def kept_clean(d: Decisions) -> np.ndarray:
    """Per state: the action the agent acts on is the clean one (Reversed-TOP-1; without recovery 100 - success)."""
    return d.recovered == d.clean


def recovered_row(d: Decisions, games: np.ndarray) -> dict[str, float]:
    """What recovery does on these states, each with its 95% interval over games: % whose recovered action is the
    clean one (``kept_recovered``: Reversed-TOP-1) and its paired gain over no recovery in points
    (``recovery_gain``: per state recovered-is-clean minus attacked-is-clean, Table 3's test of recovery)."""
    lo, hi = rate_ci(kept_clean(d), games)
    gain = recovery_gain(d)
    gain_lo, gain_hi = rate_ci(gain, games)
    return {"kept_recovered": 100 * float(np.mean(kept_clean(d))), "kept_low": lo, "kept_high": hi,
            "recovery_gain": 100 * float(np.mean(gain)), "gain_low": gain_lo, "gain_high": gain_hi}


# ---------------------------------------------------------------- epsilon sweep and attack kinds
def sweep_table(game: str, budget: Budget = Budget(max_states=500), regimes=tuple(REGIMES), eps=SWEEP_EPS,
                attacks=ATTACKS, variant: str = "mask") -> pd.DataFrame:
    """Per regime, attack and epsilon: % successful attacks and % of states that keep the clean action
    without and (BAM regimes) with recovery, each with its interval over games, on the regime's own states."""
    def settings(regime):
        for kind in attacks:
            for e in eps:
                yield ([{"game": game, "regime": regime, "attack": kind, "eps": e}],
                       Setting(e, variant if is_bam(regime) else None, budget.pgd_steps, attack=kind))

    def row(cell, base):
        d, games = cell_decisions(cell), np.asarray(cell["game"])
        out = {**base, **success_row(d, games)}
        if is_bam(base["regime"]):
            out.update(recovered_row(d, games))
        if "l2" in cell:  # how much of the box the perturbation fills, in units of eps * sqrt(d)
            out["l2_of_box"] = float(np.mean(cell["l2"]) / (base["eps"] * np.sqrt(OBS_VALUES)))
        return out

    return state_rows(game, regimes, budget, settings, row)


def sweep_figure(df: pd.DataFrame):
    """Attack success over epsilon (log axis), one panel per attack kind in a 2-column grid a page shows at
    reading size; dashed: with recovery (the share of states whose recovered action is not the clean one).
    The paper's four epsilons are grey lines, with Table 3's successful-attack rates of BAM-CNN-Adv. as black
    crosses on the L-inf PGD panel (the paper's attack); the robust-RL budgets 1/255 and 3/255 are red."""
    import matplotlib.pyplot as plt

    ours = computed_rows(df)
    kinds = [k for k in ATTACKS if k in set(ours.get("attack", []))]
    if not kinds:  # nothing shipped for this game yet: an empty panel that says so
        fig, ax = plt.subplots(figsize=(4.2, 3.4))
        ax.text(0.5, 0.5, "no shipped agent yet", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
        return fig
    game = ours.game.iloc[0]
    ref = paper.table3()
    ref = ref[(ref.game == game) & (ref.metric == "successful_attacks")]
    cols = min(2, len(kinds))
    rows_n = -(-len(kinds) // cols)
    fig, axes = plt.subplots(rows_n, cols, figsize=(5.2 * cols, 3.9 * rows_n), sharey=True, squeeze=False)
    for ax in axes.flat[len(kinds):]:
        ax.set_axis_off()
    for ax, kind in zip(axes.flat, kinds):
        for e in paper.EPSILONS:
            ax.axvline(e, color="0.85", lw=1)
        for e in ROBUST_RL_EPS:
            ax.axvline(e, color="tab:red", lw=0.8, ls=":")
        for regime, g in ours[ours.attack == kind].groupby("regime", sort=False):
            g = g.sort_values("eps")
            line, = ax.plot(g.eps, g.successful_attacks, marker="o", ms=3, label=agent_label(regime))
            ax.fill_between(g.eps, g.success_low, g.success_high, color=line.get_color(), alpha=0.15)
            if "kept_recovered" in g and g.kept_recovered.notna().any():
                ax.plot(g.eps, 100 - g.kept_recovered, ls="--", color=line.get_color(),
                        label=f"{agent_label(regime)} + recovery")
        if kind == "linf_pgd" and len(ref):
            ax.plot(ref.eps, ref.value, "kx", ms=8, mew=2, label="paper, BAM-CNN-Adv. (Table 3)")
        ax.set_xscale("log")
        ax.set_title(ATTACK_LABELS.get(kind, kind), fontsize=11)
        ax.set_xlabel("epsilon (observations in [0, 1])", fontsize=10)
        ax.set_ylim(-2, 102)
    for ax in axes[:, 0]:
        ax.set_ylabel("% states whose action\nthe attack changed", fontsize=10)
    handles: dict[str, Any] = {}
    for ax in axes.flat:
        for h, l in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(l, h)
    fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=3, fontsize=9, frameon=False)
    fig.tight_layout(rect=(0, 0.06 + 0.02 * (len(handles) > 6), 1, 1))
    return fig


def sweep_wide(df: pd.DataFrame) -> pd.DataFrame:
    """The sweep for reading: one row per attack and epsilon, each agent's successful-attack rate with its
    interval in its own columns (``<regime>``, ``<regime>_low``, ``<regime>_high``), and the share of
    BAM-CNN-Adv.'s states whose recovered action is the clean one (``kept``) with recovery's gain over no
    recovery (``gain``, points), where they were measured."""
    ours = computed_rows(df)
    rows = []
    for (kind, e), g in ours.groupby(["attack", "eps"], sort=False):
        row: dict[str, Any] = {"attack": ATTACK_LABELS.get(kind, kind), "eps": e}
        for _, r in g.iterrows():
            row |= {r.regime: r.successful_attacks, f"{r.regime}_low": r.success_low, f"{r.regime}_high": r.success_high}
            if r.regime == "bam_adv" and r.get("kept_recovered") == r.get("kept_recovered"):
                row |= {"kept": r.kept_recovered, "kept_low": r.kept_low, "kept_high": r.kept_high}
                row |= {"gain": r.recovery_gain, "gain_low": r.gain_low, "gain_high": r.gain_high} if "recovery_gain" in r else {}
        rows.append(row)
    return pd.DataFrame(rows)


# ---------------------------------------------------------------- attack strength
STRENGTH_GRID = ((10, 1), (40, 1), (100, 1), (40, 3))  # (PGD steps, restarts)


def strength_grid(steps, restarts) -> list[tuple[int, int]]:
    """Every step count with one run, and the middle step count with each number of restarts."""
    steps = sorted(steps)
    return [(s, 1) for s in steps] + [(steps[len(steps) // 2], r) for r in sorted(restarts) if r > 1]


def strength_table(game: str, budget: Budget = Budget(max_states=500), regime: str = "bam_adv", eps=(0.1, 0.5),
                   grid=STRENGTH_GRID, variant: str = "mask") -> pd.DataFrame:
    """% successful L-inf PGD attacks per epsilon for each (steps, restarts) of ``grid`` (which sets the
    PGD steps itself: ``budget.pgd_steps`` is not used)."""
    def settings(regime):
        for e in eps:
            for n, r in grid:
                yield ([{"game": game, "regime": regime, "eps": e, "steps": n, "restarts": r}],
                       Setting(e, variant if is_bam(regime) else None, n, restarts=r))

    return state_rows(game, (regime,), budget, settings,
                      lambda cell, base: {**base, **success_row(cell_decisions(cell), np.asarray(cell["game"]))})


# ---------------------------------------------------------------- the attack suite, and the worst of it
SUITE = ("PGD-10", "PGD-40", "PGD-100", "MAD-40", "FGSM")
"""The robust-RL literature's suite (SA-PPO, PA-AD report the worst of such a suite per agent): L-inf PGD with
10, 40 (the paper's) and 100 steps, MAD (the KL-maximising attack on the action distribution) and FGSM."""
SUITE_EPS = (1 / 255, 3 / 255, 0.01, 0.05, 0.1)
WORST = "worst of suite"


def suite_attack(name: str) -> tuple[str, int]:
    """A suite member's attack kind and steps: ``PGD-<n>``, ``MAD-<n>`` or ``FGSM``."""
    head, _, steps = name.partition("-")
    kind = {"PGD": "linf_pgd", "MAD": "mad", "FGSM": "fgsm"}.get(head)
    if kind is None or (kind == "fgsm") != (steps == "") or (steps and not (steps.isdigit() and int(steps) >= 1)):
        raise ValueError(f"unknown suite attack {name!r}: write PGD-<steps>, MAD-<steps> or FGSM (e.g. {', '.join(SUITE)})")
    return kind, int(steps) if steps else 1


def suite_setting(name: str, eps: float, regime: str, variant: str = "mask") -> Setting:
    """The ``Setting`` of one suite member at ``eps``; PGD-40 and FGSM are the sweep's own cells."""
    kind, steps = suite_attack(name)
    recovery = variant if is_bam(regime) else None
    return Setting(eps, recovery, steps, attack=kind) if kind != "fgsm" else Setting(eps, recovery, attack=kind)


def suite_table(game: str, budget: Budget = Budget(max_states=500), regimes=tuple(REGIMES), eps=SUITE_EPS,
                suite=SUITE, variant: str = "mask") -> pd.DataFrame:
    """Per regime and epsilon: every attack of ``suite`` on the regime's own states (% successful, and for the
    BAM regimes % whose recovered action is the clean one), and the worst of the suite (``WORST``): a state
    counts as fooled if any attack of the suite changed its action, and as kept with recovery only if the
    recovered action is the clean one under every attack, as an attacker who tries them all and keeps the
    best per state would leave it. Intervals: 95%, games resampled."""
    for name in suite:
        suite_attack(name)
    cells: dict[tuple[str, float], dict[str, dict[str, Any]]] = {}

    def settings(regime):
        for e in eps:
            for name in suite:
                yield [{"game": game, "regime": regime, "eps": e, "attack": name}], suite_setting(name, e, regime, variant)

    def row(cell, base):
        cells.setdefault((base["regime"], base["eps"]), {})[base["attack"]] = cell
        return suite_row(cell_decisions(cell), np.asarray(cell["game"]), base)

    df = state_rows(game, regimes, budget, settings, row)
    worst = []
    for (regime, e), by in cells.items():
        if len(by) < len(suite):  # an attack not computed yet: no worst case to report
            continue
        d = worst_of(by, f"{game} {regime} eps {e:g}")
        worst.append(suite_row(d, np.asarray(next(iter(by.values()))["game"]),
                               {"game": game, "regime": regime, "eps": e, "attack": WORST}))
    return pd.concat([df, pd.DataFrame(worst)], ignore_index=True) if worst else df


def suite_row(d: Decisions, games: np.ndarray, base: dict[str, Any]) -> dict[str, Any]:
    out = {**base, **success_row(d, games)}
    if is_bam(base["regime"]):
        out.update(recovered_row(d, games))
    return out


def worst_of(cells: dict[str, dict[str, Any]], what: str) -> Decisions:
    """The per-state worst case over attacks run on the same states: the first attack's decision where no
    attack changed the action, else the first one that did (attacked); likewise for the recovered action
    (kept only where every attack left it clean). Refuses cells that were not computed on the same states."""
    ds = {name: cell_decisions(c) for name, c in cells.items()}
    first = next(iter(ds.values()))
    for name, d in ds.items():
        if len(d.clean) != len(first.clean) or not np.array_equal(d.clean, first.clean):
            raise ValueError(f"{what}: the cells of {name!r} and {next(iter(ds))!r} hold different states (their clean "
                             "actions differ); compute them with the same budget (episodes, max_states) to compare them")
    attacked, recovered = first.clean.copy(), first.clean.copy()
    for d in reversed(list(ds.values())):  # the first attack that fools a state names its action
        attacked = np.where(d.attacked != d.clean, d.attacked, attacked)
        recovered = np.where(d.recovered != d.clean, d.recovered, recovered)
    return Decisions(first.clean, attacked, recovered, first.clean_top2)


def suite_wide(df: pd.DataFrame) -> pd.DataFrame:
    """The suite for reading: one row per game, agent and epsilon, each attack's success rate in its own column
    (``<attack>``, ``_low``, ``_high``) and the worst of the suite, with recovery's kept share beside it; the
    rows not computed or not trained yet follow as they are (``reader_table`` lists them under "Not yet")."""
    ours = computed_rows(df)
    rows = []
    for (game, regime, e), g in ours.groupby(["game", "regime", "eps"], sort=False):
        row: dict[str, Any] = {"game": game, "regime": regime, "eps": e, "status": Status.OURS}
        for r in g.itertuples():
            row |= {r.attack: r.successful_attacks, f"{r.attack}_low": r.success_low, f"{r.attack}_high": r.success_high}
            if r.attack == WORST and getattr(r, "kept_recovered", np.nan) == getattr(r, "kept_recovered", np.nan):
                row |= {"kept": r.kept_recovered, "kept_low": r.kept_low, "kept_high": r.kept_high}
                row |= {"gain": r.recovery_gain, "gain_low": r.gain_low, "gain_high": r.gain_high} if hasattr(r, "recovery_gain") else {}
        rows.append(row)
    rest = df[~df.index.isin(ours.index)] if "status" in df else df.iloc[0:0]
    return pd.concat([pd.DataFrame(rows), rest], ignore_index=True)


# ---------------------------------------------------------------- transfer (black-box) attacks
TRANSFER_SOURCES = ("nature_adv", "nature")
TRANSFER_EPS = (1 / 255, *paper.EPSILONS)
WHITE_BOX = "white-box (the target itself)"  # the source column of the rows attacked on the target itself


def transfer_table(game: str, budget: Budget = Budget(), target: str = "bam_adv", sources=TRANSFER_SOURCES,
                   eps=TRANSFER_EPS, variant: str = "mask") -> pd.DataFrame:
    """Examples crafted on another agent of the game (``sources``: L-inf PGD against that agent's own clean
    action) applied to ``target``'s states (Table 3's, by default), beside the white-box attack on the target
    itself: per epsilon, % of the target's actions the examples change, and % of states whose recovered
    action is the clean one, each with its 95% interval over games."""
    def settings(regime):
        for e in eps:
            for src in (None, *sources):
                if src is not None and not shipped(game, src):
                    continue
                yield ([{"game": game, "regime": regime, "eps": e, "source": src or WHITE_BOX}],
                       Setting(e, variant if is_bam(regime) else None, budget.pgd_steps, source=src))

    def row(cell, base):
        return suite_row(cell_decisions(cell), np.asarray(cell["game"]), base)

    df = state_rows(game, (target,), budget, settings, row)
    missing = [{"game": game, "regime": target, "source": s, **missing_row(game, s)} for s in sources if not shipped(game, s)]
    return pd.concat([df, pd.DataFrame(missing)], ignore_index=True) if missing else df


# ---------------------------------------------------------------- adaptive attack
ADAPTIVE_LABELS = {False: "paper's attack (on the plain policy)", True: "adaptive (PGD through Algorithm 1)"}


def adaptive_table(game: str, budget: Budget = Budget(max_states=1000), eps=paper.EPSILONS,
                   variant: str = "mask") -> pd.DataFrame:
    """Per epsilon, the paper's attack against the adaptive one on the same states of BAM-CNN-Adv.: how
    often each changes the plain policy's action and how often the recovered action is still the clean one."""
    def settings(regime):
        for e in eps:
            for adaptive in (False, True):
                yield ([{"game": game, "eps": e, "attack": ADAPTIVE_LABELS[adaptive]}],
                       Setting(e, variant, budget.pgd_steps, adaptive=adaptive))

    def row(cell, base):
        r = rates(cell_decisions(cell), np.asarray(cell["game"]))
        return {**base, "status": Status.OURS, "plain_fooled": r["successful_attacks"],
                "plain_fooled_low": r["successful_attacks_low"], "plain_fooled_high": r["successful_attacks_high"],
                "recovered_fooled": 100 - r["reversed_top1"], "recovered_fooled_low": 100 - r["reversed_top1_high"],
                "recovered_fooled_high": 100 - r["reversed_top1_low"], "n_states": int(r["n_states"])}

    return state_rows(game, ("bam_adv",), budget, settings, row)


def adaptive_scores(game: str, budget: Budget = Budget(), eps: float = paper.TABLE2_EPSILON, variant: str = "mask",
                    actions: str = "sampled") -> pd.DataFrame:
    """Game scores of BAM-CNN-Adv.: clean, attacked, attacked + recovery (Table 1's cell), and under the
    adaptive attack with recovery, each over ``episodes`` games."""
    if not shipped(game, "bam_adv"):
        return pd.DataFrame([{"game": game, **missing_row(game, "bam_adv")}])
    n = budget.pgd_steps
    settings = {"clean": Setting(), f"attacked (eps {eps:g})": Setting(eps, pgd_steps=n),
                "attacked + recovery (Table 1)": Setting(eps, variant, n),
                "adaptive attack + recovery": Setting(eps, variant, n, adaptive=True)}
    rows = []
    for label, setting in settings.items():
        cell = reward_cell(game, "bam_adv", setting, actions, budget)
        base = {"game": game, "setting": label, "actions": actions}
        rows.append({**base, **NOT_COMPUTED} if cell is None else {**base, **score_row(cell), "status": Status.OURS})
    return pd.DataFrame(rows)


# ---------------------------------------------------------------- whole games, several settings
def score_rows(game: str, entries, budget: Budget) -> list[dict[str, Any]]:
    """The one loop of the beyond-the-paper game tables: for each ``(base, regime, setting, actions)`` of
    ``entries`` the row of that reward cell (``base`` with the scores' mean, interval and count), or a row
    saying it is not trained or not computed yet; the cell itself rides along under ``"_scores"``."""
    rows = []
    for base, regime, setting, actions in entries:
        base = {"game": game, "regime": regime, "actions": actions, **base}
        if not shipped(game, regime) or (setting.source is not None and not shipped(game, setting.source)):
            rows.append({**base, **missing_row(game, regime if not shipped(game, regime) else setting.source)})
            continue
        cell = reward_cell(game, regime, setting, actions, budget)
        rows.append({**base, **NOT_COMPUTED} if cell is None
                    else {**base, **score_row(cell), "status": Status.OURS, "_scores": cell["scores"]})
    return rows


def with_ratio(row: dict[str, Any], over: dict[str, Any] | None, name: str) -> dict[str, Any]:
    """``row`` with its mean over ``over``'s as ``<name>`` and a 95% interval (games resampled), where both
    were played."""
    if over is None or "_scores" not in row or "_scores" not in over:
        return row
    lo, hi = ratio_ci(row["_scores"], over["_scores"])
    return {**row, name: row["mean"] / over["mean"] if over["mean"] > 0 else np.nan, f"{name}_low": lo, f"{name}_high": hi}


def with_ratios(row: dict[str, Any], refs: list[tuple[dict[str, Any] | None, str]]) -> dict[str, Any]:
    """``row`` with ``with_ratio`` against each (reference row, name) of ``refs``, in order."""
    for over, name in refs:
        row = with_ratio(row, over, name)
    return row


def with_clean(row: dict[str, Any], game: str, budget: Budget) -> dict[str, Any]:
    """An attacked row with its score as a multiple of the same agent's clean score (``over_clean``, with a 95%
    interval, games resampled): how much of its score the attack takes, so the most recovery could win back.
    The clean cell is Table 2's (same games, actions and cache); a row without scores, or with the clean cell
    not computed yet, is returned as it is."""
    if "_scores" not in row:
        return row
    clean = reward_cell(game, row["regime"], Setting(), row["actions"], budget)
    if clean is None:
        return row
    return with_ratio(row, {"mean": float(np.mean(clean["scores"])), "_scores": clean["scores"]}, "over_clean")


def with_command(df: pd.DataFrame, command: str) -> pd.DataFrame:
    """``df`` with the command of its rows not computed yet replaced by ``command``."""
    if "status" not in df:
        return df
    return df.assign(command=np.where(df.status == Status.NOT_COMPUTED, command, df.get("command")))


def pending(df: pd.DataFrame, page: str) -> pd.DataFrame:
    """``df`` with the command of its rows not computed yet replaced by the one that computes ``page`` (a
    pending page: ``make book`` renders it from the committed cells and computes none)."""
    from barrel_lib.core.registry import compute_command

    return with_command(df, compute_command(page))


def drop_scores(rows: list[dict[str, Any]]) -> pd.DataFrame:
    return pd.DataFrame([{k: v for k, v in r.items() if k != "_scores"} for r in rows])


# ---------------------------------------------------------------- recovery in play at small budgets
SMALL_EPS = (1 / 255, 0.01)  # where recovery restores decisions (the sweep, the ablation); Table 1 plays at 0.05
CONTROL_EPS = 0.01  # the argmax control of the small-budget games


def best_reading(ablation: pd.DataFrame | None, game: str, eps: float = CONTROL_EPS, regime: str = "bam_adv") -> str:
    """The reading of Algorithm 1 that keeps the most clean actions (Reversed-TOP-1) of ``regime``'s attacked
    states at ``eps`` on the ablation page (its smallest epsilon is 0.01); ``mask`` where it has no such row."""
    if ablation is None or "reading" not in ablation:
        return "mask"
    rows = computed_rows(ablation)
    rows = rows[(rows.game == game) & (rows.regime == regime) & np.isclose(rows.eps.astype(float), eps)]
    return str(rows.sort_values("reversed_top1", ascending=False, kind="stable").reading.iloc[0]) if len(rows) else "mask"


def play_readings(readings, game: str, ablation: pd.DataFrame | None) -> tuple[str, ...]:
    """The readings a page plays: ``best`` stands for ``best_reading`` of the game; duplicates dropped."""
    out = [best_reading(ablation, game) if r == "best" else r for r in readings]
    for r in out:
        if r not in VARIANTS:
            raise ValueError(f"unknown reading {r!r}; valid: {', '.join(VARIANTS)} or 'best' (the ablation's best at eps {CONTROL_EPS:g})")
    return tuple(dict.fromkeys(out))


def small_budget_scores(game: str, budget: Budget = Budget(episodes=30), eps=SMALL_EPS, readings=("mask",),
                        actions: str = "sampled", control_eps: float | None = CONTROL_EPS, agent: str = "bam_adv",
                        baseline: str | None = "nature_adv", random: bool = True, clean: bool = True) -> pd.DataFrame:
    """Whole games of ``agent`` (BAM-CNN-Adv. by default; any shipped BAM agent, a snapshot too) with every step
    attacked by L-inf PGD at each small ``eps``, without and with each reading of Algorithm 1, beside ``baseline``
    (Nature-CNN-Adv.; None: no other agent) under the same attack and, with ``random``, uniformly random play: per
    recovered row the score as a multiple of the plain ``agent``'s (``over_plain``) and of the better of the two
    plain agents (``over_best``, Table 1's ratio at this budget), each with a 95% interval over games.
    ``control_eps``: the same with argmax actions at that epsilon (the control: a recovered argmax can only
    change where the attack changed the argmax). ``clean``: first the same games with no attack, plain (Table 2's
    cell) and with each reading, the recovered score over the plain one: what recovery costs where there is
    nothing to recover, which the attacked rows' gain has to outweigh (eps None, shown as "clean"). Every
    attacked row's ``over_clean`` is then its score over the same policy's unattacked one (plain: Table 2's
    clean cell; recovered: the same reading with no attack), so a recovered row's ``over_plain`` splits into
    what recovery costs unattacked and what the attack takes from each policy. With ``random``,
    every attacked row's ``over_random`` is its score over random play's in the same games (the floor)."""
    n = budget.pgd_steps
    rows: list[dict[str, Any]] = []
    quiet: dict[str, dict[str, Any]] = {}  # reading -> its unattacked row (sampled or whatever ``actions`` is)
    if clean and readings:
        got = score_rows(game, [({"eps": None, "reading": PLAIN_READING}, agent, Setting(), actions)] +
                         [({"eps": None, "reading": r}, agent, Setting(recovery=r), actions) for r in readings], budget)
        quiet = {r["reading"]: r for r in got[1:]}
        rows += [got[0], *(with_ratio(r, got[0], "over_plain") for r in got[1:])]
    plays = [(e, actions) for e in eps] + ([(control_eps, "argmax")] if control_eps is not None and actions != "argmax" else [])
    plain_agents = [agent] + ([baseline] if baseline is not None else [])
    for e, act in plays:
        entries = [({"eps": e, "reading": PLAIN_READING}, r, Setting(e, pgd_steps=n), act) for r in plain_agents]
        entries += [({"eps": e, "reading": r}, agent, Setting(e, r, n), act) for r in readings]
        got = score_rows(game, entries, budget)
        k = len(plain_agents)
        got[:k] = [with_clean(r, game, budget) for r in got[:k]]
        plain = {r["regime"]: r for r in got[:k] if "_scores" in r}
        best = max(plain.values(), key=lambda r: r["mean"]) if baseline is not None and len(plain) == k else None
        recovered = [{**with_ratios(r, [(plain.get(agent), "over_plain"), (best, "over_best"),
                                        (quiet.get(r["reading"]) if act == actions else None, "over_clean")]),
                      "best_baseline": best["regime"] if best else None} for r in got[k:]]
        rows += [got[0], *recovered, *got[1:k]]
    return drop_scores(with_random(rows, game, budget) if random else rows)


def with_random(rows: list[dict[str, Any]], game: str, budget: Budget) -> list[dict[str, Any]]:
    """``rows`` with every attacked row's (one with an ``eps``) score over uniformly random play's in the same
    games (``over_random``, with a 95% interval: the floor a gain over the plain agent may stop at), and random
    play's own row after them (Table 1's cell, ``tables.random_cell``; not computed yet with ``cached_only``)."""
    rand = random_cell(game, budget)
    if rand is not None:
        floor = {"mean": float(np.mean(rand["scores"])), "_scores": rand["scores"]}
        rows = [with_ratio(r, floor, "over_random") if r.get("eps") is not None else r for r in rows]
    return [*rows, {"game": game, "regime": "random", "reading": "uniform random actions", "actions": "uniform",
                    **(NOT_COMPUTED if rand is None else {**score_row(rand), "status": Status.OURS})}]


def transfer_scores(game: str, budget: Budget = Budget(episodes=30), eps: float = paper.TABLE2_EPSILON,
                    sources=TRANSFER_SOURCES, readings=("mask",), actions: str = "sampled") -> pd.DataFrame:
    """Whole games of BAM-CNN-Adv. at Table 1's budget with every step attacked by examples crafted on each
    of ``sources`` (a transfer attack; the white-box rows are Table 2's and Table 1's own cells), without and
    with each reading: per recovered row its score over the plain policy's under the same attack; every row's
    over random play's in the same games, whose row comes last (``with_random``)."""
    n, rows = budget.pgd_steps, []
    for src in (None, *sources):
        label = src or WHITE_BOX
        got = score_rows(game, [({"eps": eps, "source": label, "reading": r or PLAIN_READING}, "bam_adv",
                                  Setting(eps, r, n, source=src), actions) for r in (None, *readings)], budget)
        plain = got[0] if "_scores" in got[0] else None
        rows += [got[0], *(with_ratio(r, plain, "over_plain") for r in got[1:])]
    return drop_scores(with_random(rows, game, budget))


ROBUST_RL_STEPS = 10  # SA-DQN's and RADIAL-RL's PGD-10


def robust_rl_scores(game: str, budget: Budget = Budget(episodes=30), regimes=tuple(REGIMES), eps=ROBUST_RL_EPS,
                     steps: int = ROBUST_RL_STEPS, actions: str = "sampled") -> pd.DataFrame:
    """The robust-RL literature's protocol for one game (SA-DQN, RADIAL-RL: game scores under L-inf PGD-10 at
    eps 1/255 and 3/255 at every step): every agent clean and attacked, the attacked score as a share of
    its clean one with a 95% interval."""
    rows = []
    for regime in regimes:
        got = score_rows(game, [({"eps": np.nan, "attack": "none (clean)"}, regime, Setting(), actions)]
                         + [({"eps": e, "attack": f"PGD-{steps}"}, regime, Setting(e, pgd_steps=steps), actions) for e in eps], budget)
        clean = got[0] if "_scores" in got[0] else None
        rows += [got[0], *(with_ratio(r, clean, "over_clean") for r in got[1:])]
    return drop_scores(rows)


# ---------------------------------------------------------------- why recovery works or does not
def ablation_table(game: str, budget: Budget = Budget(max_states=1000), regimes=("bam_adv", "bam"),
                   eps=paper.EPSILONS, readings=VARIANTS) -> pd.DataFrame:
    """Every reading of Algorithm 1 on the same attacked states (one attack per epsilon shared by all
    readings), and on the clean states (``eps`` None: what recovery costs when nothing is attacked), with the
    mean entropy of the plain and the recovered action distributions beside uniform play's (log n)."""
    from barrel_lib.method.envs import action_meanings

    uniform = float(np.log(len(action_meanings(game))))

    def settings(regime):
        for e in (None, *eps):
            yield ([{"game": game, "regime": regime, "eps": np.nan if e is None else e, "reading": r} for r in readings],
                   Setting(e, readings[0], budget.pgd_steps))

    def row(cell, base):
        reading = base["reading"]
        probs = {"p_clean_plain": float(np.mean(cell["p_clean_plain"])),
                 "p_clean_recovered": float(np.mean(cell[f"p_clean_recovered_by/{reading}"])),
                 "entropy_plain": float(np.mean(cell["entropy_plain"])),
                 "entropy_recovered": float(np.mean(cell[f"entropy_recovered_by/{reading}"])),
                 "entropy_uniform": uniform}
        return {**base, **rates(cell_decisions(cell, reading), np.asarray(cell["game"])), **probs, "status": Status.OURS}

    return state_rows(game, regimes, budget, settings, row, tuple(readings))


def clean_action_shares(game: str, budget: Budget = Budget(max_states=1000), regimes=("bam_adv", "bam"),
                        readings=VARIANTS) -> pd.DataFrame:
    """On clean states (the ablation's clean cell, computed only if that table would compute it), the share
    of states (%) on which each action is the argmax of the plain policy and of each reading's recovery."""
    from barrel_lib.method.envs import action_meanings

    names: list[str] = []  # the game's actions, read once

    def row(cell, base):
        names[:] = names or action_meanings(game)
        out = share_rows(cell["clean"], names, **base, decision="plain")
        for r in readings:
            out += share_rows(cell[f"recovered_by/{r}"], names, **base, decision=r)
        return out

    return state_rows(game, regimes, budget,
                      lambda regime: [([{"game": game, "regime": regime}], Setting(None, readings[0], budget.pgd_steps))],
                      row, tuple(readings))


def ablation_scores(game: str, budget: Budget = Budget(), regime: str = "bam_adv", readings=VARIANTS,
                    actions: str = "sampled", eps: float | None = None) -> pd.DataFrame:
    """Game scores with recovery applied at every step, per reading, beside the plain policy's: clean games,
    or with every step attacked by PGD at ``eps`` (Table 1's setting at eps 0.05; the `mask` row is Table 1's
    own cell)."""
    if not shipped(game, regime):
        return pd.DataFrame([{"game": game, **missing_row(game, regime)}])
    best, attacked = best_attacked_baseline(game, budget, eps, actions) if eps is not None else (None, {})
    rows, plain = [], None
    for reading in (None, *readings):
        setting = Setting(eps, reading, budget.pgd_steps) if eps is not None else Setting(recovery=reading)
        cell = reward_cell(game, regime, setting, actions, budget)
        base = {"game": game, "regime": regime, "eps": eps, "reading": reading or PLAIN_READING, "actions": actions}
        if cell is None:
            rows.append({**base, **NOT_COMPUTED})
            continue
        plain = cell if reading is None else plain
        row = {**base, **score_row(cell), "status": Status.OURS}
        if reading is not None and plain is not None and "lengths" in cell and "lengths" in plain:
            # the same games to the step: recovery changed no action that mattered (cells before lengths were kept: n/a)
            row["same_games_as_plain"] = "yes" if (cell["scores"], cell["lengths"]) == (plain["scores"], plain["lengths"]) else "no"
        if best is not None and reading is not None:  # Table 1's ratio under this reading, games resampled
            b = attacked[best]
            lo, hi = ratio_ci(cell["scores"], b["scores"])
            row.update({"best_baseline": best, "baseline_mean": b["mean"], "baseline_regimes": len(attacked),
                        "over_baseline": cell["mean"] / b["mean"] if b["mean"] > 0 else np.nan,
                        "over_baseline_low": lo, "over_baseline_high": hi})
        rows.append(row)
    return pd.DataFrame(rows)


def polarization_bins(game: str, budget: Budget = Budget(max_states=1000), eps: float = 0.01, regime: str = "bam_adv",
                      reading: str = "mask", bins: int = 5, readings=VARIANTS) -> pd.DataFrame:
    """Attacked states in ``bins`` quantile bins of their attention map's polarization: per bin, the share of
    successful attacks and of successfully attacked states whose clean action recovery restores."""
    def row(cell, base):
        d, pol = cell_decisions(cell, reading), np.asarray(cell["polarization"])
        edges = np.unique(np.quantile(pol, np.linspace(0, 1, bins + 1)))
        which = np.clip(np.searchsorted(edges, pol, side="right") - 1, 0, len(edges) - 2)
        hit = d.attacked != d.clean
        out = []
        for b in range(len(edges) - 1):
            sel = which == b
            out.append({**base, "eps": eps, "reading": reading, "bin": b + 1,
                        "polarization_from": edges[b], "polarization_to": edges[b + 1], "n_states": int(sel.sum()),
                        "successful_attacks": 100 * float(hit[sel].mean()) if sel.any() else np.nan,
                        "reversed_top1_of_successful": 100 * float((d.recovered == d.clean)[sel & hit].mean())
                        if (sel & hit).any() else np.nan, "status": Status.OURS})
        return out

    return state_rows(game, (regime,), budget,
                      lambda r: [([{"game": game, "regime": r}], Setting(eps, readings[0], budget.pgd_steps))],
                      row, tuple(readings))


# ---------------------------------------------------------------- BAM's gate: sum or product
from barrel_lib.core.registry import BAM_FORM_MODELS  # noqa: E402 (model name -> BAM form, one list for the book and this module)


def bam_form_parameters(n_actions: int = 9) -> pd.DataFrame:
    """Parameters BAM adds to Nature-CNN in each form (the count cannot tell the forms apart)."""
    from barrel_lib.method.models import build_policy, count_parameters

    nature = count_parameters(build_policy("nature", n_actions))
    totals = paper.parameter_totals()
    return pd.DataFrame([{"form": form, "bam_parameters": count_parameters(build_policy("bam", n_actions, form)) - nature,
                          "paper_bam_parameters": totals["bam"] - totals["nature"]} for form in BAM_FORM_MODELS.values()])


def bam_form_table(game: str = "MsPacman", budget: Budget = Budget(max_states=500), models=tuple(BAM_FORM_MODELS),
                   eps=paper.EPSILONS, variant: str = "mask") -> pd.DataFrame:
    """Per BAM form: the attention maps' polarization on clean and attacked states and the defense metrics,
    each on the model's own states (``eps`` NaN: clean states)."""
    def settings(model):
        for e in (None, *eps):
            yield ([{"game": game, "regime": model, "form": BAM_FORM_MODELS.get(model, "?"), "eps": np.nan if e is None else e}],
                   Setting(e, variant, budget.pgd_steps))

    def row(cell, base):
        d, games = cell_decisions(cell), np.asarray(cell["game"])
        return {**base, **rates(d, games), "polarization": float(np.mean(cell["polarization"])), "status": Status.OURS}

    return state_rows(game, models, budget, settings, row, missing=lambda m: {"form": BAM_FORM_MODELS.get(m, "?")})


# ---------------------------------------------------------------- inference cost
def inference_cost(batches=(1, 64), repeats: int = 30, n_actions: int = 9, readings=VARIANTS,
                   seed: int = 0) -> pd.DataFrame:
    """Forward time per batch of Nature-CNN, BAM-CNN and BAM-CNN + recovery (each reading), float32 on this
    CPU with the torch threads it is given, measured interleaved in one run (every repeat times each model once,
    in turn), as ms and as a ratio to Nature-CNN with a 95% interval (the repeats resampled, each with its
    Nature-CNN time). Random weights: the cost of a forward pass does not depend on them."""
    from barrel_lib.method.models import build_policy, obs_logits
    from barrel_lib.method.recovery import recover

    torch.manual_seed(seed)
    nature, bam = build_policy("nature", n_actions).eval(), build_policy("bam", n_actions).eval()
    models: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {
        "Nature-CNN": lambda x: obs_logits(nature, x), "BAM-CNN": lambda x: obs_logits(bam, x),
        **{f"BAM-CNN + recovery ({r})": (lambda x, r=r: recover(bam, x, r)) for r in readings}}
    rows = []
    for n in batches:
        x = torch.rand(n, 4, 84, 84)
        times: dict[str, list[float]] = {k: [] for k in models}
        with torch.no_grad():
            for fn in models.values():  # warm-up
                fn(x)
            for _ in range(repeats):
                for name, fn in models.items():
                    t = time.perf_counter()
                    fn(x)
                    times[name].append(time.perf_counter() - t)
        base, bam_t = float(np.median(times["Nature-CNN"])), float(np.median(times["BAM-CNN"]))
        draw = np.random.default_rng(seed).integers(0, repeats, (2000, repeats))  # the repeats, resampled in pairs
        nat = np.median(np.asarray(times["Nature-CNN"])[draw], axis=1)
        for name, ts in times.items():
            lo, hi = np.quantile(np.median(np.asarray(ts)[draw], axis=1) / nat, [0.025, 0.975])
            rows.append({"batch": n, "model": name, "ms_median": 1000 * float(np.median(ts)),
                         "ms_p90": 1000 * float(np.quantile(ts, 0.9)), "ratio_to_nature": float(np.median(ts)) / base,
                         "ratio_ci_low": float(lo), "ratio_ci_high": float(hi), "ratio_to_bam": float(np.median(ts)) / bam_t})
    return pd.DataFrame(rows)


def measured_here(previous: pd.DataFrame | None, cpu: str, threads: int, batches, readings) -> pd.DataFrame | None:
    """This CPU's rows of the per-CPU table when they were timed at this protocol (``threads``, with intervals, every
    batch and reading asked for), as ``inference_cost`` returns them; else None (time it). A render then shows
    the times measured before instead of new ones on every build."""
    if previous is None or previous.empty or "ratio_ci_low" not in previous:
        return None
    mine = previous[(previous.cpu == cpu) & (previous.threads == threads)]
    models = {"Nature-CNN", "BAM-CNN", *(f"BAM-CNN + recovery ({r})" for r in readings)}
    if mine.ratio_ci_low.isna().any() or set(mine.batch) != set(batches) or set(mine.model) != models:
        return None
    columns = ["batch", "model", "ms_median", "ms_p90", "ratio_to_nature", "ratio_ci_low", "ratio_ci_high", "ratio_to_bam"]
    return mine[columns].reset_index(drop=True)


def kept_times(previous: pd.DataFrame | None, cpu: str, threads: int, batches, readings) -> tuple[pd.DataFrame | None, str | None]:
    """The times a render shows without timing anything: this CPU's rows at the protocol (``measured_here``), else
    those of the CPU timed at it most recently, and which CPU that is; (None, None) where none was timed at it
    (then the page times this CPU). Timing is a benchmark, run on purpose with nothing else on the cores
    (``-p remeasure True``): a build never writes new times, so a fresh clone's build leaves them as committed."""
    mine = measured_here(previous, cpu, threads, batches, readings)
    if mine is not None:
        return mine, cpu
    if previous is None or previous.empty or "date" not in previous:
        return None, None
    for other in previous.sort_values("date", ascending=False).cpu.drop_duplicates():
        theirs = measured_here(previous, other, threads, batches, readings)
        if theirs is not None:
            return theirs, other
    return None, None


def inference_by_cpu(df: pd.DataFrame, previous: pd.DataFrame | None, cpu: str, bf16: bool, threads: int,
                     date: str) -> pd.DataFrame:
    """The latest ``inference_cost`` table of every CPU the book has run on: ``previous`` without ``cpu``'s rows,
    plus ``df`` labelled with ``cpu``, whether it has bf16 instructions, the torch threads and the date.

    The ratios are not a constant of the architectures: where the convolutions are fast, BAM's dozen small
    operations weigh more. So the verdict on "marginal" reads every CPU's table, not the last one run."""
    new = df.assign(cpu=cpu, bf16=bool(bf16), threads=int(threads), date=date)
    if previous is None or previous.empty:
        return new.reset_index(drop=True)
    missing = {"cpu", "batch", "model", "ratio_to_nature"} - set(previous.columns)
    if missing:
        raise ValueError(f"the previous per-CPU inference table lacks columns {sorted(missing)}; delete it "
                         "(data/results/beyond_inference_by_cpu.csv) and rerun the page to start it afresh")
    kept = previous[previous.cpu != cpu]
    return pd.concat([kept, new], ignore_index=True).sort_values(["cpu", "batch"], kind="stable").reset_index(drop=True)


def _eps(text: str) -> float:
    """An epsilon on the command line: a number or a fraction such as ``1/255``."""
    try:
        num, _, den = text.partition("/")
        value = float(num) / float(den) if den else float(num)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an epsilon: {text!r}; write a number (0.01) or a fraction (1/255)")
    if not 0 < value <= 1:
        raise argparse.ArgumentTypeError(f"epsilon {text!r} is outside (0, 1]; observations are scaled to [0, 1]")
    return value


def play_parser() -> "argparse.ArgumentParser":
    ap = argparse.ArgumentParser(
        prog="python -m barrel_lib.analysis.beyond",
        description="Compute recovery-in-play game cells into the cache, in the order you choose, and print their rows: "
                    "the recovery-in-play page's and the budget chapter's own cells (small_budget_scores), so a later "
                    "render reads them. A killed run loses at most the block of ten games it was playing. Example: "
                    "python -m barrel_lib.analysis.beyond MsPacman --agent bam_adv-t10000000-at4000000 --eps 0.01")
    ap.add_argument("game", choices=GAMES)
    ap.add_argument("--agent", default="bam_adv", help="a shipped BAM agent, a snapshot too (default bam_adv)")
    ap.add_argument("--eps", nargs="*", type=_eps, default=list(SMALL_EPS),
                    help="L-inf budgets (default 1/255 0.01; none given: the unattacked games only)")
    ap.add_argument("--readings", nargs="*", default=["mask"], choices=[*sorted(VARIANTS), "best"],
                    help="readings of Algorithm 1 played beside the plain policy (default mask; best: the ablation "
                         "page's best at eps 0.01 for the game; none given: the plain policy only)")
    ap.add_argument("--actions", choices=ACTIONS, default="sampled")
    ap.add_argument("--episodes", type=int, default=30, help="games per cell, in blocks of 10 (default 30)")
    ap.add_argument("--baseline", default=None, help="another plain agent under the same attack (nature_adv on the page)")
    ap.add_argument("--control", action="store_true", help=f"also the argmax control at eps {CONTROL_EPS}")
    ap.add_argument("--random", action="store_true", help="also uniformly random play")
    ap.add_argument("--no-clean", action="store_true", help="skip the unattacked games, plain and recovered")
    ap.add_argument("--cached-only", action="store_true", help="play nothing: print the rows the cache holds and what the missing ones cost")
    return ap


def play_main(argv: list[str] | None = None) -> pd.DataFrame:
    """The command line of ``small_budget_scores``: checks the agents before any game is played."""
    ap = play_parser()
    a = ap.parse_args(argv)
    if a.episodes < 1:
        ap.error(f"--episodes must be at least 1, got {a.episodes}")
    for flag, regime in (("--agent", a.agent), ("--baseline", a.baseline)):
        if regime is None:
            continue
        try:
            arch = regime_arch(regime)[0]
        except ValueError as err:
            ap.error(f"{flag}: {err}")
        if flag == "--agent" and arch != "bam":
            ap.error(f"--agent {regime} is a Nature-CNN agent; recovery needs a BAM agent (bam, bam_adv, ...)")
        if not shipped(a.game, regime):
            ap.error(f"{flag} {regime}: no shipped checkpoint for {a.game} (data/models/{a.game}/{regime}.safetensors); "
                     f"train it with `{train_command(a.game, regime)}` or pick a shipped one")
    readings = play_readings(a.readings, a.game, Tables(RESULTS_DIR).get("ablation"))
    budget = Budget(episodes=a.episodes, cached_only=a.cached_only)  # the notebooks' defaults otherwise: the pages' cells
    df = small_budget_scores(a.game, budget, a.eps, readings, a.actions, CONTROL_EPS if a.control else None,
                             agent=a.agent, baseline=a.baseline, random=a.random, clean=not a.no_clean)
    if not a.cached_only:
        return df
    argv = sys.argv[1:] if argv is None else argv  # the missing rows are computed by the same line without --cached-only
    return with_command(df, shlex.join(["python", "-m", "barrel_lib.analysis.beyond", *(x for x in argv if x != "--cached-only")]))


if __name__ == "__main__":
    from barrel_lib.analysis import beyond  # the package's module, not this __main__ copy (one cache, one registry)
    from barrel_lib.analysis.results import cost_left_note

    print(beyond.play_main().to_string())
    if note := cost_left_note():
        print(note.replace("**", ""))
