"""The chapters beyond the paper, computed on the same cells as the replication pages.

Every number here comes from ``tables.state_cell`` (states of an agent's own clean play, decided by
``decide`` in one ``Setting``) or ``tables.reward_cell`` (whole games), cached under the checkpoint's
sha256 and the parameters: there is no second attack-and-recover loop.

- ``sweep_table``: attack success and the clean action kept, with and without recovery, over epsilon
  from 1/255 to 0.5, for every regime and attack kind (L-inf PGD, FGSM, L2 PGD, uniform noise).
- ``strength_table``: has the attack converged? Success against PGD steps and random restarts.
- ``adaptive_table`` / ``adaptive_scores``: PGD through Algorithm 1, aimed at the recovered policy.
- ``ablation_table`` / ``ablation_scores`` / ``clean_action_shares`` / ``polarization_bins``: what decides the
  recovery result.
- ``inference_cost``: forward time of Nature-CNN, BAM-CNN and BAM-CNN + recovery, as ratios in one run;
  ``inference_by_cpu`` keeps the latest such table of every CPU.
"""

from __future__ import annotations

import time
from typing import Any, Callable

import numpy as np
import pandas as pd
import torch

from barrel_lib import paper
from barrel_lib.attacks import ATTACK_LABELS, ATTACKS
from barrel_lib.checkpoints import REGIMES, regime_arch
from barrel_lib.decide import PGD_STEPS, Setting
from barrel_lib.metrics import METRICS, Decisions, defense_metrics
from barrel_lib.recovery import VARIANTS
from barrel_lib.tables import (NOT_COMPUTED, Budget, best_attacked_baseline, cell_decisions, missing_row, reward_cell,
                               score_row, share_rows, shipped, shipped_regimes, state_cell, state_source)
from barrel_lib.uncertainty import rate_ci, ratio_ci

SWEEP_EPS = (1 / 255, 3 / 255, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5)
ROBUST_RL_EPS = (1 / 255, 3 / 255)  # the budgets robust-RL work on Atari uses (SA-DQN, RADIAL-RL)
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
    return {"status": "ours", "successful_attacks": 100 * float(np.mean(METRICS["successful_attacks"](d))),
            "success_low": lo, "success_high": hi, "n_states": len(d.clean)}


def kept_clean(d: Decisions) -> np.ndarray:
    """Per state: the action the agent acts on is the clean one (Reversed-TOP-1; without recovery 100 - success)."""
    return d.recovered == d.clean


# ---------------------------------------------------------------- epsilon sweep and attack kinds
def sweep_table(game: str, budget: Budget = Budget(max_states=500), regimes=tuple(REGIMES), eps=SWEEP_EPS,
                attacks=ATTACKS, variant: str = "mask") -> pd.DataFrame:
    """Per regime, attack and epsilon: % successful attacks and % of states that keep the clean action
    without and (BAM regimes) with recovery, each with its interval over games, on the regime's own states."""
    rows: list[dict[str, Any]] = []
    for regime, states in shipped_regimes(game, regimes, rows, budget):
        for kind in attacks:
            for e in eps:
                setting = Setting(e, variant if is_bam(regime) else None, budget.pgd_steps, attack=kind)
                base = {"game": game, "regime": regime, "attack": kind, "eps": e}
                cell = state_cell(game, regime, setting, budget, states)
                if cell is None:
                    rows.append({**base, **NOT_COMPUTED})
                    continue
                d, games = cell_decisions(cell), np.asarray(cell["game"])
                row = {**base, **success_row(d, games)}
                if is_bam(regime):
                    lo, hi = rate_ci(kept_clean(d), games)
                    row.update(kept_recovered=100 * float(np.mean(kept_clean(d))), kept_low=lo, kept_high=hi)
                if "l2" in cell:  # how much of the box the perturbation fills, in units of eps * sqrt(d)
                    row["l2_of_box"] = float(np.mean(cell["l2"]) / (e * np.sqrt(OBS_VALUES)))
                rows.append(row)
    return pd.DataFrame(rows)


def sweep_figure(df: pd.DataFrame):
    """Attack success over epsilon (log axis), one panel per attack kind in a 2-column grid a page shows at
    reading size; dashed: with recovery (the share of states whose recovered action is not the clean one).
    The paper's four epsilons are grey lines, with Table 3's successful-attack rates of BAM-CNN-Adv. as black
    crosses on the L-inf PGD panel (the paper's attack); the robust-RL budgets 1/255 and 3/255 are red."""
    import matplotlib.pyplot as plt

    ours = _ours(df)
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
            line, = ax.plot(g.eps, g.successful_attacks, marker="o", ms=3, label=paper.REGIME_LABELS.get(regime, regime))
            ax.fill_between(g.eps, g.success_low, g.success_high, color=line.get_color(), alpha=0.15)
            if "kept_recovered" in g and g.kept_recovered.notna().any():
                ax.plot(g.eps, 100 - g.kept_recovered, ls="--", color=line.get_color(),
                        label=f"{paper.REGIME_LABELS.get(regime, regime)} + recovery")
        if kind == "linf_pgd" and len(ref):
            ax.plot(ref.eps, ref.value, "kx", ms=8, mew=2, label="paper, BAM-CNN-Adv. (Table 3)")
        ax.set_xscale("log")
        ax.set_title(ATTACK_LABELS.get(kind, kind), fontsize=11)
        ax.set_xlabel("epsilon (observations in [0, 1])", fontsize=10)
        ax.set_ylim(-2, 102)
    for ax in axes[:, 0]:
        ax.set_ylabel("% states whose action\nthe attack changed", fontsize=10)
    handles, labels = {}, {}
    for ax in axes.flat:
        for h, l in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(l, h)
    fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=3, fontsize=9, frameon=False)
    fig.tight_layout(rect=(0, 0.06 + 0.02 * (len(handles) > 6), 1, 1))
    return fig


def sweep_wide(df: pd.DataFrame) -> pd.DataFrame:
    """The sweep for reading: one row per attack and epsilon, each agent's successful-attack rate with its
    interval in its own columns (``<regime>``, ``<regime>_low``, ``<regime>_high``), and the share of
    BAM-CNN-Adv.'s states whose recovered action is the clean one (``kept``), where it was measured."""
    ours = _ours(df)
    rows = []
    for (kind, e), g in ours.groupby(["attack", "eps"], sort=False):
        row: dict[str, Any] = {"attack": ATTACK_LABELS.get(kind, kind), "eps": e}
        for _, r in g.iterrows():
            row |= {r.regime: r.successful_attacks, f"{r.regime}_low": r.success_low, f"{r.regime}_high": r.success_high}
            if r.regime == "bam_adv" and r.get("kept_recovered") == r.get("kept_recovered"):
                row |= {"kept": r.kept_recovered, "kept_low": r.kept_low, "kept_high": r.kept_high}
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
    if not shipped(game, regime):
        return pd.DataFrame([{"game": game, **missing_row(game, regime)}])
    states = state_source(game, regime, budget)
    rows = []
    for e in eps:
        for n, r in grid:
            setting = Setting(e, variant if is_bam(regime) else None, n, restarts=r)
            base = {"game": game, "regime": regime, "eps": e, "steps": n, "restarts": r}
            cell = state_cell(game, regime, setting, budget, states)
            if cell is None:
                rows.append({**base, **NOT_COMPUTED})
                continue
            rows.append({**base, **success_row(cell_decisions(cell), np.asarray(cell["game"]))})
    return pd.DataFrame(rows)


# ---------------------------------------------------------------- adaptive attack
ADAPTIVE_LABELS = {False: "paper's attack (on the plain policy)", True: "adaptive (PGD through Algorithm 1)"}


def adaptive_table(game: str, budget: Budget = Budget(max_states=1000), eps=paper.EPSILONS,
                   variant: str = "mask") -> pd.DataFrame:
    """Per epsilon, the paper's attack against the adaptive one on the same states of BAM-CNN-Adv.: how
    often each changes the plain policy's action and how often the recovered action is still the clean one."""
    if not shipped(game, "bam_adv"):
        return pd.DataFrame([{"game": game, **missing_row(game, "bam_adv")}])
    states = state_source(game, "bam_adv", budget)
    rows = []
    for e in eps:
        for adaptive in (False, True):
            base = {"game": game, "eps": e, "attack": ADAPTIVE_LABELS[adaptive]}
            cell = state_cell(game, "bam_adv", Setting(e, variant, budget.pgd_steps, adaptive=adaptive), budget, states)
            if cell is None:
                rows.append({**base, **NOT_COMPUTED})
                continue
            d, games = cell_decisions(cell), np.asarray(cell["game"])
            r = rates(d, games)
            rows.append({**base, "status": "ours", "plain_fooled": r["successful_attacks"],
                         "plain_fooled_low": r["successful_attacks_low"], "plain_fooled_high": r["successful_attacks_high"],
                         "recovered_fooled": 100 - r["reversed_top1"], "recovered_fooled_low": 100 - r["reversed_top1_high"],
                         "recovered_fooled_high": 100 - r["reversed_top1_low"], "n_states": int(r["n_states"])})
    return pd.DataFrame(rows)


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
        rows.append({**base, **NOT_COMPUTED} if cell is None else {**base, **score_row(cell), "status": "ours"})
    return pd.DataFrame(rows)


# ---------------------------------------------------------------- why recovery works or does not
def ablation_table(game: str, budget: Budget = Budget(max_states=1000), regimes=("bam_adv", "bam"),
                   eps=paper.EPSILONS, readings=VARIANTS) -> pd.DataFrame:
    """Every reading of Algorithm 1 on the same attacked states (one attack per epsilon shared by all
    readings), and on the clean states (``eps`` None: what recovery costs when nothing is attacked), with the
    mean entropy of the plain and the recovered action distributions beside uniform play's (log n)."""
    from barrel_lib.envs import action_meanings

    rows: list[dict[str, Any]] = []
    uniform = float(np.log(len(action_meanings(game))))
    for regime, states in shipped_regimes(game, regimes, rows, budget):
        for e in (None, *eps):
            cell = state_cell(game, regime, Setting(e, readings[0], budget.pgd_steps), budget, states, tuple(readings))
            for reading in readings:
                base = {"game": game, "regime": regime, "eps": np.nan if e is None else e, "reading": reading}
                if cell is None:
                    rows.append({**base, **NOT_COMPUTED})
                    continue
                d, games = cell_decisions(cell, reading), np.asarray(cell["game"])
                probs = {"p_clean_plain": float(np.mean(cell["p_clean_plain"])),
                         "p_clean_recovered": float(np.mean(cell[f"p_clean_recovered_by/{reading}"])),
                         "entropy_plain": float(np.mean(cell["entropy_plain"])),
                         "entropy_recovered": float(np.mean(cell[f"entropy_recovered_by/{reading}"])),
                         "entropy_uniform": uniform}
                rows.append({**base, **rates(d, games), **probs, "status": "ours"})
    return pd.DataFrame(rows)


def clean_action_shares(game: str, budget: Budget = Budget(max_states=1000), regimes=("bam_adv", "bam"),
                        readings=VARIANTS) -> pd.DataFrame:
    """On clean states (the ablation's clean cell, computed only if that table would compute it), the share
    of states (%) on which each action is the argmax of the plain policy and of each reading's recovery."""
    from barrel_lib.envs import action_meanings

    rows: list[dict[str, Any]] = []
    names = None
    for regime, states in shipped_regimes(game, regimes, rows, budget):
        cell = state_cell(game, regime, Setting(None, readings[0], budget.pgd_steps), budget, states, tuple(readings))
        if cell is None:
            rows.append({"game": game, "regime": regime, **NOT_COMPUTED})
            continue
        names = names or action_meanings(game)
        rows += share_rows(cell["clean"], names, game=game, regime=regime, decision="plain")
        for r in readings:
            rows += share_rows(cell[f"recovered_by/{r}"], names, game=game, regime=regime, decision=r)
    return pd.DataFrame(rows)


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
        base = {"game": game, "regime": regime, "eps": eps, "reading": reading or "none (plain policy)", "actions": actions}
        if cell is None:
            rows.append({**base, **NOT_COMPUTED})
            continue
        plain = cell if reading is None else plain
        row = {**base, **score_row(cell), "status": "ours"}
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
    if not shipped(game, regime):
        return pd.DataFrame([{"game": game, **missing_row(game, regime)}])
    cell = state_cell(game, regime, Setting(eps, readings[0], budget.pgd_steps), budget,
                      state_source(game, regime, budget), tuple(readings))
    if cell is None:
        return pd.DataFrame([{"game": game, "regime": regime, **NOT_COMPUTED}])
    d, pol = cell_decisions(cell, reading), np.asarray(cell["polarization"])
    edges = np.unique(np.quantile(pol, np.linspace(0, 1, bins + 1)))
    which = np.clip(np.searchsorted(edges, pol, side="right") - 1, 0, len(edges) - 2)
    hit = d.attacked != d.clean
    rows = []
    for b in range(len(edges) - 1):
        sel = which == b
        rows.append({"game": game, "regime": regime, "eps": eps, "reading": reading, "bin": b + 1,
                     "polarization_from": edges[b], "polarization_to": edges[b + 1], "n_states": int(sel.sum()),
                     "successful_attacks": 100 * float(hit[sel].mean()) if sel.any() else np.nan,
                     "reversed_top1_of_successful": 100 * float((d.recovered == d.clean)[sel & hit].mean())
                     if (sel & hit).any() else np.nan, "status": "ours"})
    return pd.DataFrame(rows)


# ---------------------------------------------------------------- BAM's gate: sum or product
from barrel_lib.registry import BAM_FORM_MODELS  # noqa: E402 (model name -> BAM form, one list for the book and this module)


def bam_form_parameters(n_actions: int = 9) -> pd.DataFrame:
    """Parameters BAM adds to Nature-CNN in each form (the count cannot tell the forms apart)."""
    from barrel_lib.models import build_policy, count_parameters

    nature = count_parameters(build_policy("nature", n_actions))
    totals = paper.parameter_totals()
    return pd.DataFrame([{"form": form, "bam_parameters": count_parameters(build_policy("bam", n_actions, form)) - nature,
                          "paper_bam_parameters": totals["bam"] - totals["nature"]} for form in BAM_FORM_MODELS.values()])


def bam_form_table(game: str = "MsPacman", budget: Budget = Budget(max_states=500), models=tuple(BAM_FORM_MODELS),
                   eps=paper.EPSILONS, variant: str = "mask") -> pd.DataFrame:
    """Per BAM form: the attention maps' polarization on clean and attacked states and the defense metrics,
    each on the model's own states (``eps`` NaN: clean states)."""
    rows = []
    for model in models:
        if not shipped(game, model):
            rows.append({"game": game, "form": BAM_FORM_MODELS.get(model, "?"), **missing_row(game, model)})
            continue
        states = state_source(game, model, budget)
        for e in (None, *eps):
            base = {"game": game, "regime": model, "form": BAM_FORM_MODELS.get(model, "?"), "eps": np.nan if e is None else e}
            cell = state_cell(game, model, Setting(e, variant, budget.pgd_steps), budget, states)
            if cell is None:
                rows.append({**base, **NOT_COMPUTED})
                continue
            d, games = cell_decisions(cell), np.asarray(cell["game"])
            rows.append({**base, **rates(d, games), "polarization": float(np.mean(cell["polarization"])), "status": "ours"})
    return pd.DataFrame(rows)


# ---------------------------------------------------------------- inference cost
def inference_cost(batches=(1, 64), repeats: int = 30, n_actions: int = 9, readings=VARIANTS,
                   seed: int = 0) -> pd.DataFrame:
    """Forward time per batch of Nature-CNN, BAM-CNN and BAM-CNN + recovery (each reading), float32 on this
    CPU with the torch threads it is given, measured interleaved in one run (every repeat times each model once,
    in turn), as ms and as a ratio to Nature-CNN with a 95% interval (the repeats resampled, each with its
    Nature-CNN time). Random weights: the cost of a forward pass does not depend on them."""
    from barrel_lib.models import build_policy, obs_logits
    from barrel_lib.recovery import recover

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


# ---------------------------------------------------------------- findings, computed from the tables
def _ci(v: float, lo: float, hi: float) -> str:
    return f"{v:.1f}% [{lo:.1f}, {hi:.1f}]"


def _ours(df: pd.DataFrame) -> pd.DataFrame:
    """The computed rows of a table (an empty frame with the table's columns if none)."""
    return df[df["status"] == "ours"] if "status" in df and "game" in df else pd.DataFrame(columns=["game", "regime"])


def _groups(df: pd.DataFrame, keys: list[str]):
    """``df.groupby(keys)`` over the computed rows, nothing when there are none."""
    ours = _ours(df)
    return [] if ours.empty or any(k not in ours for k in keys) else ours.groupby(keys, sort=False)


def sweep_findings(df: pd.DataFrame) -> list[str]:
    """Per regime: the smallest epsilon at which L-inf PGD changes at least half the actions, the robust-RL
    budgets, the noise control; for BAM regimes what recovery keeps, under PGD and under noise."""
    from barrel_lib.results import eps_label

    ours, out = _ours(df), []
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
                        f"{h.loc[e, 'kept_recovered']:.1f}% (without: {100 - h.loc[e, 'successful_attacks']:.1f}%) at "
                        f"{eps_label(e)}" for e in pts) + ".")
    return out


def strength_findings(df: pd.DataFrame) -> list[str]:
    """Whether more steps or restarts still add successes (an unconverged attack), per agent and epsilon."""
    from barrel_lib.results import eps_label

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
    ours = _ours(df)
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


def compare_intervals(a: tuple[float, float], b: tuple[float, float]) -> str:
    """``b`` against ``a`` from their 95% intervals: 'higher' / 'lower' when they do not overlap, else
    'not distinguishable'."""
    return "higher" if b[0] > a[1] else "lower" if b[1] < a[0] else "not distinguishable"


def _sum_versus_product(s: pd.Series, p: pd.Series, m: str) -> str:
    """Metric ``m`` of the sum-form row ``s`` and the product-form row ``p`` with their intervals and a verdict."""
    verdict = compare_intervals((s[f"{m}_low"], s[f"{m}_high"]), (p[f"{m}_low"], p[f"{m}_high"]))
    return f"sum {_ci(s[m], s[f'{m}_low'], s[f'{m}_high'])}, product {_ci(p[m], p[f'{m}_low'], p[f'{m}_high'])} (product {verdict})"


def bam_form_findings(df: pd.DataFrame, evaluations: dict[str, dict[str, Any]] | None = None,
                      metric: str = "reversed_top1") -> list[str]:
    """The product form against the sum form: their export evaluations (``evaluations``: form -> a sidecar's
    ``evaluation``), clean polarization, and per epsilon ``metric`` and the attack's success with intervals
    over games, each with a verdict (non-overlapping intervals or not)."""
    from barrel_lib.results import eps_label

    ours = _ours(df)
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
