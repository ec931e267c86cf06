"""The paper's figures and the book's other plots: Figure 1 (architectures), Figure 2 (qualitative
recovery), attention polarization, learning curves against the RL Zoo."""

from __future__ import annotations

import io
import subprocess
import zipfile
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import torch  # noqa: E402

from barrel_lib.core import paper  # noqa: E402
from barrel_lib.core.registry import agent_label  # noqa: E402
from barrel_lib.training.checkpoints import REGIMES, REPO_ROOT, checkpoint_path, load_model  # noqa: E402
from barrel_lib.method.decide import Setting, decide  # noqa: E402
from barrel_lib.method.envs import GAMES  # noqa: E402
from barrel_lib.analysis.results import Status  # noqa: E402
from barrel_lib.method.metrics import polarization  # noqa: E402
from barrel_lib.method.models import build_policy, count_parameters, parameter_counts  # noqa: E402
from barrel_lib.method.recovery import recovered_activations  # noqa: E402
from barrel_lib.training.reference import zoo_at, zoo_curve  # noqa: E402,F401
from barrel_lib.training.config import TRAINING_DIR, TrainConfig  # noqa: E402

# Resume points of MsPacman bam_adv parked in git history (commit, steps): attention over training.
BAM_ADV_SNAPSHOTS = (("75a456c", 520_000), ("a888a4d", 1_080_000), ("8ddb8e4", 1_740_000))


# ---------------------------------------------------------------- Figure 1
def layer_shapes(arch: str, n_actions: int = 9) -> list[tuple[str, tuple[int, ...], int]]:
    """(layer, output shape, parameters) of one forward pass of an architecture, from the model itself."""
    policy = build_policy(arch, n_actions)
    fx = policy.features_extractor
    x = torch.zeros(1, 4, 84, 84)
    out = [("input (4 stacked 84x84 frames)", tuple(x.shape[1:]), 0)]
    f = fx.conv1_activations(x)
    out.append(("conv1 8x8/4 + ReLU  (F)", tuple(f.shape[1:]), count_parameters(fx.conv1)))
    if fx.bam is not None:
        out.append(("BAM: F + F * sigmoid(Mc + Ms)", tuple(fx.bam(f).shape[1:]), count_parameters(fx.bam)))
    h = f
    for name, mod in (("conv2 4x4/2 + ReLU", fx.rest[:2]), ("conv3 3x3/1 + ReLU", fx.rest[2:4])):
        h = mod(h)
        out.append((name, tuple(h.shape[1:]), count_parameters(mod)))
    z = fx.linear(fx.rest[4](h))
    out.append(("flatten + fc 512 + ReLU", tuple(z.shape[1:]), count_parameters(fx.linear)))
    out.append((f"policy head ({n_actions} logits) + value head", (n_actions + 1,),
                count_parameters(policy.action_net) + count_parameters(policy.value_net)))
    return out


def parameter_table() -> pd.DataFrame:
    """Our parameter counts per game (action count) and architecture beside the paper's totals."""
    rows = []
    for game, n in (("Breakout", 4), ("MsPacman", 9), ("SpaceInvaders", 6)):
        for arch in ("nature", "bam"):
            c = parameter_counts(arch, n)
            rows.append({"game": game, "architecture": arch, "n_actions": n, "features_extractor": c["features_extractor"],
                         "policy": c["policy"], "paper": c["paper"], "paper_minus_ours": c["paper"] - c["policy"]})
    return pd.DataFrame(rows)


def architecture_figure(n_actions: int = 9):
    """Figure 1: both architectures as stacks of layers with their output shapes and parameter counts."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.5))
    for ax, arch in zip(axes, ("nature", "bam")):
        layers = layer_shapes(arch, n_actions)
        for i, (name, shape, params) in enumerate(layers):
            y = len(layers) - i
            bam = name.startswith("BAM")
            ax.add_patch(plt.Rectangle((0.05, y - 0.4), 0.9, 0.75, facecolor="#f4c7c3" if bam else "#dbe8f6",
                                       edgecolor="grey" if not bam else "#b03a2e", lw=2 if bam else 1))
            ax.text(0.08, y + 0.08, name, fontsize=9, color="darkgreen")
            ax.text(0.08, y - 0.22, f"{'x'.join(map(str, shape))}   ({params:,} parameters)", fontsize=8,
                    style="italic", color="navy")
            if i:
                ax.annotate("", (0.5, y + 0.35), (0.5, y + 0.6), arrowprops={"arrowstyle": "<-", "color": "grey"})
        total = count_parameters(build_policy(arch, n_actions))
        ax.set_title(f"{'BAM-CNN' if arch == 'bam' else 'Nature-CNN'}: {total:,} parameters "
                     f"(paper {paper.parameter_totals()[arch]:,})", fontsize=10)
        ax.set_xlim(0, 1)
        ax.set_ylim(0.3, len(layers) + 0.7)
        ax.axis("off")
    fig.suptitle(f"Figure 1: the two architectures ({n_actions} actions, MsPacman); red: the BAM layer whose "
                 "attention map Algorithm 1 uses", fontsize=10)
    return fig


# ---------------------------------------------------------------- Figure 2
def qualitative(game: str, states: torch.Tensor, eps: float = 0.1, variant: str = "mask") -> dict[str, Any]:
    """For states: clean and attacked last frame, conv1 activations (clean, attacked), attention map and
    recovered activations (channel means), and the three actions."""
    policy, _ = load_model(game, "bam_adv")
    torch.manual_seed(0)  # PGD's random start: the same figure on every render (no new bytes in git)
    out = decide(policy, states, Setting(eps, variant))
    fx = policy.features_extractor
    x = states.float() / 255.0
    with torch.no_grad():
        clean, att = fx.intermediates(x), fx.intermediates(out.adversarial)
        rec = recovered_activations(fx, out.adversarial, variant)
    return {"obs": x[:, -1].numpy(), "obs_adv": out.adversarial[:, -1].numpy(),
            "F": clean.F.mean(1).numpy(), "F_adv": att.F.mean(1).numpy(), "M_adv": att.M.mean(1).numpy(),
            "M": clean.M.mean(1).numpy(), "F_rec": rec.mean(1).numpy(),
            "actions": {"clean": out.clean.argmax(1).tolist(), "attacked": out.attacked.argmax(1).tolist(),
                        "recovered": out.recovered.argmax(1).tolist()}}


def perturbation_kept(game: str, states: torch.Tensor, eps: float = 0.1, variant: str = "mask",
                      batch: int = 64, regime: str = "bam_adv") -> pd.DataFrame:
    """Figure 2's claim as a number, per state: the perturbation in conv1's activations relative to their
    clean size, before recovery (||F(s_A) - F(s)|| / ||F(s)||) and after (the same with the recovered
    activations of both states, ||F_rec(s_A) - F_rec(s)|| / ||F_rec(s)||, so that shrinking everything by
    M < 1 does not count as removing perturbation); ``kept`` is after / before (below 1: recovery removed a
    share of the perturbation, relative to what it keeps of the signal)."""
    policy, _ = load_model(game, regime)
    fx = policy.features_extractor
    torch.manual_seed(0)  # PGD's random start
    rows = []
    for i in range(0, len(states), batch):
        obs = states[i:i + batch]
        adv = decide(policy, obs, Setting(eps)).adversarial
        x = obs.float() / 255.0
        with torch.no_grad():
            f, f_adv = fx.conv1_activations(x), fx.conv1_activations(adv)
            r, r_adv = recovered_activations(fx, x, variant), recovered_activations(fx, adv, variant)
        rel = lambda a, b: ((a - b).flatten(1).norm(dim=1) / b.flatten(1).norm(dim=1).clamp_min(1e-12)).numpy()  # noqa: E731
        rows.append(pd.DataFrame({"before": rel(f_adv, f), "after": rel(r_adv, r)}))
    df = pd.concat(rows, ignore_index=True)
    return df.assign(kept=df.after / df.before)


def _pack(a: np.ndarray) -> dict[str, Any]:
    """An array as JSON: dtype, shape and its bytes in base64 (exact, compact)."""
    import base64

    a = np.ascontiguousarray(a)
    return {"dtype": str(a.dtype), "shape": list(a.shape), "b64": base64.b64encode(a.tobytes()).decode()}


def _unpack(d: dict[str, Any]) -> np.ndarray:
    import base64

    return np.frombuffer(base64.b64decode(d["b64"]), dtype=d["dtype"]).reshape(d["shape"])


def _figure2_key(game: str, eps: float, variant: str, episodes: int, max_states: int, regime: str = "bam_adv") -> dict[str, Any]:
    """A Figure 2 cell's key: BAM-CNN-Adv.'s as it always was; another agent (a snapshot of a longer run) measured
    on BAM-CNN-Adv.'s states adds its name and whose states they are."""
    from barrel_lib.analysis.tables import EVAL_SEED, STATE_ACTIONS, agent_key

    key = {**agent_key(game, regime), "eps": eps, "variant": variant, "state_episodes": episodes,
           "max_states": max_states, "state_actions": STATE_ACTIONS, "seed": EVAL_SEED, "torch_seed": 0}
    return key if regime == "bam_adv" else {**key, "state_regime": "bam_adv"}


def figure2_cell(game: str, eps: float, variant: str, n_states: int, results_dir: Path, states) -> dict[str, Any]:
    """Figure 2's arrays (``qualitative``) for the first ``n_states`` of one clean game of BAM-CNN-Adv., cached:
    the figure and its numbers are drawn from the cell (``states``: a callable, called only to compute it)."""
    from barrel_lib.analysis.results import cached

    key = _figure2_key(game, eps, variant, 1, n_states)
    path = Path(results_dir) / "cells" / "figure2" / game / f"bam_adv-pgd{eps:g}-{variant}-n{n_states}.json"

    def compute() -> dict[str, Any]:
        q = qualitative(game, states()[0], eps, variant)
        return {"arrays": {k: _pack(np.asarray(q[k], dtype=np.float32)) for k in q if k != "actions"}, "actions": q["actions"]}

    return cached(path, key, compute, {f"{game}/bam_adv": key["sha256"]}, check=check_figure2_cell)


def figure2_arrays(cell: dict[str, Any]) -> dict[str, Any]:
    """``qualitative``'s dict back from a Figure 2 cell."""
    return {**{k: _unpack(v) for k, v in cell["arrays"].items()}, "actions": cell["actions"]}


def kept_cell(game: str, eps: float, variant: str, n_states: int, results_dir: Path, states, regime: str = "bam_adv",
              cached_only: bool = False) -> dict[str, Any] | None:
    """``perturbation_kept`` of ``regime`` (default BAM-CNN-Adv.) on ``n_states`` states of two clean games of
    BAM-CNN-Adv. at one epsilon, cached (None if ``cached_only`` and it is not computed yet)."""
    from barrel_lib.analysis.results import cached

    key = _figure2_key(game, eps, variant, 2, n_states, regime)
    path = Path(results_dir) / "cells" / "figure2" / game / f"{regime}-kept-pgd{eps:g}-{variant}-n{n_states}.json"

    def compute() -> dict[str, Any]:
        df = perturbation_kept(game, states()[0], eps, variant, regime=regime)
        return {"before": df.before.tolist(), "after": df.after.tolist()}

    return cached(path, key, compute, {f"{game}/{regime}": key["sha256"]}, not cached_only, check=check_figure2_cell)


def kept_frame(cell: dict[str, Any]) -> pd.DataFrame:
    """``perturbation_kept``'s per-state frame back from its cell."""
    df = pd.DataFrame({"before": cell["before"], "after": cell["after"]})
    return df.assign(kept=df.after / df.before)


def qualitative_figure(q: dict[str, Any], eps: float):
    """Figure 2's layout: one row per state."""
    cols = [("obs", "observation (last frame)"), ("obs_adv", f"attacked, eps {eps:g}"), ("F", "conv1 activations"),
            ("F_adv", "conv1 activations, attacked"), ("M_adv", "attention map, attacked"), ("F_rec", "recovered activations")]
    n = len(q["obs"])
    fig, axes = plt.subplots(n, len(cols), figsize=(2.1 * len(cols), 2.2 * n), squeeze=False)
    for i in range(n):
        for j, (k, title) in enumerate(cols):
            ax = axes[i, j]
            ax.imshow(q[k][i], cmap="gray" if k.startswith("obs") else "viridis")
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title(title, fontsize=8)
        a = q["actions"]
        axes[i, 0].set_ylabel(f"a*={a['clean'][i]} a_A={a['attacked'][i]}\na_R={a['recovered'][i]}", fontsize=8)
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------- Table 3 as a figure
TABLE3_TITLES = {"successful_attacks": "successful attacks", "reversed_top1": "Reversed-TOP-1",
                 "reversed_top2": "Reversed-TOP-2", "reversed_any": "Reversed-ANY"}


def table3_figure(df: pd.DataFrame, game: str):
    """Table 3 of one game as its four metrics against epsilon: ours with the 95% interval over games, the
    paper's values as crosses, and for Reversed-TOP-1 the share of states whose attacked action already is the
    clean one (no recovery: the bar recovery must clear)."""
    ours = df[df.status == Status.OURS] if "status" in df else df
    fig, axes = plt.subplots(2, 2, figsize=(9, 6), sharex=True)
    for ax, (metric, title) in zip(axes.flat, TABLE3_TITLES.items()):
        m = ours[ours.metric == metric].sort_values("eps")
        ax.errorbar(m.eps, m.ours, yerr=[m.ours - m.ci_low, m.ci_high - m.ours], marker="o", capsize=3, label="ours [95%]")
        ax.plot(m.eps, m.paper, "x", color="black", markersize=8, label="paper")
        if metric == "reversed_top1":
            s = ours[ours.metric == "successful_attacks"].sort_values("eps")
            ax.plot(s.eps, 100 - s.ours, "--", color="grey", label="no recovery")
        ax.set_xscale("log")
        ax.set_xticks(sorted(ours.eps.unique()), [f"{e:g}" for e in sorted(ours.eps.unique())])
        ax.minorticks_off()
        ax.set_ylim(-3, 103)
        ax.set_title(title, fontsize=11)
        ax.set_ylabel("% of attacked states", fontsize=10)
        ax.tick_params(labelsize=9)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("epsilon (L-inf, PGD-40)", fontsize=10)
    axes[0, 1].legend(fontsize=9)
    fig.suptitle(f"Table 3, {game}: BAM-CNN-Adv. under attack, with recovery", fontsize=12)
    fig.tight_layout()
    return fig


def table2_figure(wide: pd.DataFrame, actions: str = "sampled"):
    """Table 2 as intervals, one panel per game: each agent's clean and attacked mean score with its 95%
    interval (dots), the paper's means (crosses), on one axis per game (the games' scores differ in scale)."""
    games = list(dict.fromkeys(wide.game))
    fig, axes = plt.subplots(len(games), 1, figsize=(8, 2.3 * len(games)), squeeze=False)
    for ax, game in zip(axes[:, 0], games):
        g = wide[wide.game == game].reset_index(drop=True)
        for k, (env, colour, dy) in enumerate((("clean", "tab:blue", -0.15), ("attacked", "tab:red", 0.15))):
            y = np.arange(len(g)) + dy
            ax.errorbar(g[f"{env}_mean"], y, xerr=[g[f"{env}_mean"] - g[f"{env}_low"], g[f"{env}_high"] - g[f"{env}_mean"]],
                        fmt="o", color=colour, capsize=3, label=f"{env}, ours [95%]")
            ax.plot(g[f"{env}_paper"], y, "x", color=colour, markersize=8, label=f"{env}, paper")
        ax.set_yticks(np.arange(len(g)), g.agent, fontsize=9)
        ax.invert_yaxis()
        ax.set_title(game, fontsize=11)
        ax.set_xlabel(f"mean game score ({actions} actions)", fontsize=9)
        ax.grid(alpha=0.3, axis="x")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, ncol=4, loc="lower center", frameon=False)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return fig


def table1_figure(df: pd.DataFrame):
    """Table 1 as intervals: per game and way of acting, the ratio of recovered play to the best attacked
    baseline with its 95% interval (dots), the paper's ratio (crosses), and 1, where recovery gains nothing
    (a game whose baseline scored 0 has no ratio and shows no dot; its row says so on the page)."""
    rows = df[df.status == Status.OURS] if "status" in df else df
    rows = rows.reset_index(drop=True)
    fig, ax = plt.subplots(figsize=(7, 0.55 * len(rows) + 1.4))
    y = np.arange(len(rows))
    ok = rows.ratio.notna()
    ax.errorbar(rows.ratio[ok], y[ok], xerr=[(rows.ratio - rows.ratio_ci_low)[ok], (rows.ratio_ci_high - rows.ratio)[ok]],
                fmt="o", color="tab:blue", capsize=3, label="ours [95%]")
    ax.plot(rows.paper_ratio, y, "x", color="k", markersize=8, mew=2, label="paper")
    ax.axvline(1, color="0.5", ls="--", lw=1)
    ax.set_yticks(y, [f"{g} ({a})" + ("" if k else ": no ratio, baseline 0") for g, a, k in zip(rows.game, rows.actions, ok)],
                  fontsize=9)
    ax.invert_yaxis()
    ax.set_xlabel("recovered score / best attacked baseline (1: no gain)", fontsize=9)
    ax.grid(alpha=0.3, axis="x")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------- attention polarization
def polarization_row(values: np.ndarray) -> dict[str, float]:
    """The polarization measure and the share of values near 0 and near 1."""
    return {"polarization": polarization(values), "share_below_0.1": float((values < 0.1).mean()),
            "share_above_0.9": float((values > 0.9).mean()), "median": float(np.median(values))}


def contrast_per_state(m: torch.Tensor, areas: bool = True) -> np.ndarray:
    """Per state, the contrast between its map's high- and low-attention areas: the mean of its top 10% of
    attention values minus the mean of its bottom 10% (1 for a map with areas at 1 and at 0, 0 for a map of one
    value everywhere, and near 0 for a map near 0 everywhere, which mean |2M - 1| calls polarized). ``areas``:
    over the positions of the map averaged over channels (the map Figure 2 draws: areas of the screen), else
    over all values of the (channels, height, width) volume, where channel attention alone makes contrast."""
    m = m.detach().double()
    if areas and m.dim() == 4:
        m = m.mean(1)
    v = m.flatten(1).sort(dim=1).values
    k = max(1, v.shape[1] // 10)
    return (v[:, -k:].mean(1) - v[:, :k].mean(1)).numpy()


HIST_BINS = 50  # the attention histogram's bins over [0, 1]


def attention_cell(game: str, regime: str, eps: float | None, episodes: int, max_states: int, states,
                   results_dir: Path, state_regime: str = "bam_adv", snapshot: tuple[str, int] | None = None,
                   batch: int = 64, cached_only: bool = False) -> dict[str, Any] | None:
    """The attention page's cell of one agent (or one of its parked snapshots, ``(commit, steps)``) on the
    clean play of ``state_regime`` (``states``: a callable, called only when the cell is computed), clean or attacked
    at ``eps``: today's polarization row over all values, per state the mean |2M - 1| and the high/low contrast
    (over the screen's areas, and over the whole volume), and the values' histogram.
    Cached, so a render reads the numbers it showed before on any CPU (None if ``cached_only`` and not computed)."""
    from barrel_lib.method.metrics import polarization_per_state
    from barrel_lib.analysis.results import cached
    from barrel_lib.analysis.tables import EVAL_SEED, STATE_ACTIONS, agent_key

    key = {**agent_key(game, regime), "eps": eps, "state_regime": state_regime, "state_episodes": episodes,
           "max_states": max_states, "state_actions": STATE_ACTIONS, "seed": EVAL_SEED, "hist_bins": HIST_BINS,
           "contrast": "top-bottom 10%, areas and volume"}
    if snapshot is not None:
        key["snapshot"] = snapshot[0]
    setting = "clean" if eps is None else f"pgd{eps:g}"
    name = f"{regime}{'-at' + snapshot[0] if snapshot else ''}-{setting}-n{max_states}.json"
    path = Path(results_dir) / "cells" / "attention" / game / name

    def compute() -> dict[str, Any]:
        policy = snapshot_policy(snapshot[0], game, regime) if snapshot else load_model(game, regime)[0]
        if policy is None:
            raise FileNotFoundError(f"snapshot {snapshot[0]} is not in this clone's git history (a shallow clone?)")
        obs, games = states()
        fx = policy.features_extractor
        vals, pol, con, vol = [], [], [], []
        torch.manual_seed(0)  # PGD's random start: the same values on every computation
        for i in range(0, len(obs), batch):
            o = obs[i:i + batch]
            x = decide(policy, o, Setting(eps)).adversarial if eps is not None else o.float() / 255.0
            with torch.no_grad():
                m = fx.bam.attention(fx.conv1_activations(x))
            vals.append(m.flatten().numpy())
            pol.append(polarization_per_state(m).numpy())
            con.append(contrast_per_state(m))
            vol.append(contrast_per_state(m, areas=False))
        v = np.concatenate(vals)
        counts, _ = np.histogram(v, bins=HIST_BINS, range=(0, 1))
        return {**polarization_row(v), "n_values": int(v.size), "hist": counts.tolist(),
                "polarization_per_state": np.concatenate(pol).tolist(), "contrast_per_state": np.concatenate(con).tolist(),
                "contrast_volume_per_state": np.concatenate(vol).tolist(),
                "game": np.asarray(games).tolist()}

    return cached(path, key, compute, {f"{game}/{regime}": key["sha256"]}, not cached_only, check=check_attention_cell)


def check_attention_cell(cell: dict[str, Any]) -> None:
    """An attention cell's shape and ranges: one measure per state, each in [0, 1], the histogram over every value."""
    n = len(cell["game"])
    for k in ("polarization_per_state", "contrast_per_state", "contrast_volume_per_state"):
        v = np.asarray(cell[k], dtype=float)
        if len(v) != n or not ((v >= -1e-9) & (v <= 1 + 1e-9)).all():
            raise ValueError(f"{k} must hold one value in [0, 1] per state ({n}), has {len(v)}")
    if len(cell["hist"]) != HIST_BINS or sum(cell["hist"]) != cell["n_values"]:
        raise ValueError(f"the histogram must count all {cell['n_values']} values in {HIST_BINS} bins")


def check_figure2_cell(cell: dict[str, Any]) -> None:
    """A Figure 2 cell's shape: the same number of states in every array and action list; or a kept cell's one
    before and one after per state."""
    if "arrays" in cell:
        n = {k: _unpack(v).shape[0] for k, v in cell["arrays"].items()} | {k: len(v) for k, v in cell["actions"].items()}
        if len(set(n.values())) != 1:
            raise ValueError(f"every array of the figure must hold the same states, has {n}")
    elif len(cell["before"]) != len(cell["after"]) or not len(cell["before"]):
        raise ValueError("a kept cell must hold one before and one after per state")


def attention_row(cell: dict[str, Any]) -> dict[str, Any]:
    """The attention page's row of one cell: the measures over all values, and the per-state ones with 95%
    intervals resampling games (the mean over states of mean |2M - 1|, the median contrast)."""
    from barrel_lib.analysis.uncertainty import games_ci

    pol, con = np.asarray(cell["polarization_per_state"]), np.asarray(cell["contrast_per_state"])
    (pl, ph), (cl, ch) = games_ci(pol, cell["game"], np.mean), games_ci(con, cell["game"], np.median)
    return {k: cell[k] for k in ("polarization", "share_below_0.1", "share_above_0.9", "median")} | {
        "polarization_ci_low": pl, "polarization_ci_high": ph, "contrast": float(np.median(con)),
        "contrast_ci_low": cl, "contrast_ci_high": ch,
        "contrast_volume": float(np.median(cell["contrast_volume_per_state"])), "states_n": len(con), "games_n": len(set(cell["game"]))}


def attention_seeds_row(cells: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """``attention_row`` over training seeds of one agent (``cells``: seed -> its cell, every seed on the same
    screens): each measure the mean over seeds of each seed's, the per-state ones (mean |2M - 1|, the median
    contrast) with 95% intervals over seeds and games (``seeds_games_ci``), each seed's median contrast and their
    spread."""
    from barrel_lib.analysis.uncertainty import seeds_games_ci

    rows = {s: attention_row(c) for s, c in cells.items()}
    per = lambda k: [(np.asarray(c[k]), c["game"]) for c in cells.values()]  # noqa: E731
    (pl, ph), (cl, ch) = seeds_games_ci(per("polarization_per_state"), np.mean), seeds_games_ci(per("contrast_per_state"), np.median)
    contrasts = [r["contrast"] for r in rows.values()]
    return {**{k: float(np.mean([r[k] for r in rows.values()]))
               for k in ("polarization", "share_below_0.1", "share_above_0.9", "median", "contrast", "contrast_volume")},
            "polarization_ci_low": pl, "polarization_ci_high": ph, "contrast_ci_low": cl, "contrast_ci_high": ch,
            "states_n": min(r["states_n"] for r in rows.values()), "games_n": min(r["games_n"] for r in rows.values()),
            "seeds": " ".join(map(str, cells)), "n_seeds": len(cells),
            "seed_contrasts": "; ".join(f"seed {s}: {r['contrast']:.3f}" for s, r in rows.items()),
            "between_seeds_sd": float(np.std(contrasts, ddof=1))}


def attention_histogram(cells: dict[str, dict[str, Any]]):
    """The attention values' densities (log scale) of each labelled cell, from the cells' histograms."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    edges = np.linspace(0, 1, HIST_BINS + 1)
    for label, cell in cells.items():
        counts = np.asarray(cell["hist"], dtype=float)
        ax.stairs(counts / counts.sum() / np.diff(edges), edges, label=label)
    ax.set_xlabel("attention value M")
    ax.set_ylabel("density")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    return fig


def snapshot_policy(commit: str, game: str = "MsPacman", regime: str = "bam_adv"):
    """The policy of a resume point parked in git history (``git show``), or None outside a full clone."""
    arch, _ = REGIMES[regime]
    try:
        blob = subprocess.run(["git", "show", f"{commit}:data/partial/{game}/{regime}/latest.zip"], cwd=REPO_ROOT,
                              capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    with zipfile.ZipFile(io.BytesIO(blob)) as zf:
        state = torch.load(io.BytesIO(zf.read("policy.pth")), map_location="cpu", weights_only=True)
    n_actions = state["action_net.weight"].shape[0]
    policy = build_policy(arch, n_actions)
    policy.load_state_dict(state, strict=False)
    return policy.eval()


# ---------------------------------------------------------------- learning curves
def our_curve(game: str, regime: str) -> pd.DataFrame | None:
    path = TRAINING_DIR / game / f"{regime}.csv"
    return pd.read_csv(path) if path.exists() else None


def protocol_note(game: str, regime: str, path: Path | None = None) -> str:
    """What a shipped agent's legend adds when it was trained in another env protocol than its cell (the
    handed-over Breakout agent, trained before the FIRE adapter); ``path``: its checkpoint, if not the shipped one."""
    from barrel_lib.training.checkpoints import read_sidecar
    from barrel_lib.method.envs import fire_after_life_loss

    path = checkpoint_path(game, regime) if path is None else path
    if not path.exists() or read_sidecar(path).get("fire_after_life_loss", False) == fire_after_life_loss(game):
        return ""
    return " (trained without the FIRE adapter)"


def switch_note(precision: str) -> str:
    """What a legend adds for a run that switched precision part way (``queue.precision_label``)."""
    return f" ({precision})" if "," in precision else ""


def shipped_precision(game: str, regime: str, path: Path | None = None) -> str:
    """A shipped agent's precision, with the step of any switch (``queue.precision_label``); ``path`` as for
    ``protocol_note``."""
    from barrel_lib.training.checkpoints import read_sidecar
    from barrel_lib.training.queue import precision_label

    meta = read_sidecar(checkpoint_path(game, regime) if path is None else path)
    return precision_label(meta.get("training", {}).get("segments"), meta.get("precision", "float32"))


cell_label = agent_label  # the learning-curves legend names a queue cell as every page names an agent


def partial_curves(game: str, **overrides: Any) -> list[tuple[str, int, pd.DataFrame, str]]:
    """The learning curves of this game's queue cells that are parked in git (``data/partial``, what a fresh
    clone has): (cell name, steps, curve up to the park's step count, precision with the step of any switch),
    in the queue's order; ``overrides`` as for ``queue.cells`` (other folders)."""
    import json

    from barrel_lib.training.queue import cells, last_run
    from barrel_lib.training.history import curve_of

    out = []
    for cfg in cells(**overrides):
        marker, log = cfg.parked / "latest.json", cfg.parked / "episodes.csv"
        if cfg.game != game or cfg.is_done() or not (marker.exists() and log.exists()):
            continue
        point = json.loads(marker.read_text())
        steps, games = point["num_timesteps"], pd.read_csv(log)
        out.append((cfg.name, steps, curve_of(games[games.timesteps <= steps]), last_run(point)["precision"]))
    return out


def shipped_curves(game: str, **overrides: Any) -> list[tuple[str, pd.DataFrame, str]]:
    """The learning curves of this game's shipped cells, experiments beyond the paper's grid included, in
    ``shipped_cells``'s order: (cell name, curve, legend label); ``overrides`` as for ``queue.cells``."""
    return [(cfg.name, pd.read_csv(cfg.curve), cell_label(cfg.name) + protocol_note(game, cfg.name, cfg.checkpoint)
             + switch_note(shipped_precision(game, cfg.name, cfg.checkpoint)))
            for cfg in shipped_configs(**overrides) if cfg.game == game and cfg.curve.exists()]


def curves_figure(games=tuple(GAMES), budget: float = 2.0e6, **overrides: Any):
    """Our learning curves (raw training-game scores) per game beside the zoo's evaluations: every shipped cell
    (``shipped_curves``), and a cell parked part way dashed, up to its park. ``overrides`` as for ``queue.cells``
    (other folders). Each legend sits below its plot, where it covers no curve (inside, it hid the end of the
    zoo's Breakout curve)."""
    fig, axes = plt.subplots(1, len(games), figsize=(5 * len(games), 4.6), squeeze=False)
    for ax, game in zip(axes[0], games):
        z = zoo_curve(game)
        z = z[z.timesteps <= budget * 1.05]
        ax.plot(z.timesteps, z.score.rolling(5, min_periods=1).mean(), color="black", lw=1.5, label="RL Zoo PPO (evaluation)")
        for _, c, label in shipped_curves(game, **overrides):
            ax.plot(c.timesteps, c.score.rolling(5, min_periods=1).mean(), label=label)
        for name, steps, c, precision in partial_curves(game, **overrides):
            label = f"{cell_label(name)} (partial, {steps:,} steps){switch_note(precision)}"
            ax.plot(c.timesteps, c.score.rolling(5, min_periods=1).mean(), ls="--", label=label)
        ax.set_title(game)
        ax.set_xlabel("agent steps")
        ax.set_ylabel("raw game score")
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), frameon=False)
    fig.tight_layout()
    return fig


def shipped_configs(**overrides: Any) -> list[TrainConfig]:
    """The queue's cells (``TrainConfig``, ``overrides`` as for ``queue.cells``) with a checkpoint in their models
    folder, experiments beyond the paper's grid included: by game, the paper's four regimes in their order, each
    followed by the experiments on it."""
    from barrel_lib.training.queue import cells

    order = lambda cfg: (list(GAMES).index(cfg.game), list(REGIMES).index(cfg.regime), cfg.name != cfg.regime, cfg.name)
    return sorted((cfg for cfg in cells(**overrides) if cfg.checkpoint.exists()), key=order)


def shipped_cells(**overrides: Any) -> list[tuple[str, str]]:
    """(game, cell name) of each of ``shipped_configs``."""
    return [(cfg.game, cfg.name) for cfg in shipped_configs(**overrides)]


def snapshot_cells(**overrides: Any) -> list[tuple[str, str]]:
    """(game, agent name) of each snapshot agent a queue run has exported on its way (``<cell>-at<step>``), finished
    or not: the run's state at that step, shipped as an agent is."""
    from barrel_lib.training.queue import cells

    return [(cfg.game, cfg.snapshot_checkpoint(s).stem) for cfg in cells(**overrides) for s in cfg.snapshots
            if cfg.snapshot_checkpoint(s).exists()]


# ---------------------------------------------------------------- does it depend on the budget?
def budget_figure(df: pd.DataFrame):
    """The budget chapter's measures against training steps, one panel each: the run's points (snapshots and
    end) joined, its 2M twin apart, each with its 95% interval; the paper's number as a dashed line, our bar (where
    the paper gives no number) as a dotted one."""
    ours = df[df.status == Status.OURS] if "status" in df else df
    names = list(dict.fromkeys(df.measure))
    cols = 3
    rows = -(-len(names) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names):
        g = ours[ours.measure == name]
        for run, (style, label) in ((True, ("o-", "the 10M run")), (False, ("s", "its 2M twin"))):
            s = g[g.run.astype(bool) == run].sort_values("steps")
            if len(s):
                ax.errorbar(s.steps / 1e6, s.value, yerr=[s.value - s.ci_low, s.ci_high - s.value], fmt=style, capsize=3,
                            label=label, color="tab:blue" if run else "tab:orange")
        ref = df[df.measure == name].iloc[0]
        if ref.paper == ref.paper and ref.paper is not None:
            ax.axhline(ref.paper, color="k", ls="--", lw=1, label="paper")
        elif ref.our_bar == ref.our_bar and ref.our_bar is not None:
            ax.axhline(ref.our_bar, color="0.5", ls=":", lw=1.5, label="our bar")
        ax.set_xlim(0, max(10.5, float(df.steps.max()) / 1e6 + 0.5))
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("training steps (millions)", fontsize=8)
        ax.set_ylabel(ref.unit, fontsize=8)
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    handles = {}
    for ax in axes.flat:
        for h, l in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(l, h)
    fig.legend(handles.values(), handles.keys(), fontsize=8, ncol=len(handles), loc="lower center", frameon=False)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return fig
