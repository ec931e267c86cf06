"""The paper's tables computed from the shipped checkpoints, cell by cell, beside the paper's numbers.

Every cell (one checkpoint in one setting) is cached in ``data/results/cells/`` under its key (checkpoint
sha256 and parameters), so a table fills in as agents ship and a rerun recomputes only what changed. A
regime with no shipped checkpoint is a row saying so, with the command that trains it.

Protocol choices the paper leaves open, as named defaults:

- ``EVAL_SEED``: every evaluation plays its games from seed 1000 (the exports' own evaluation seed).
- ``ACTIONS``: both sampled actions (the RL Zoo's Atari evaluation, our verdicts) and argmax actions
  (SB3's ``evaluate_policy`` default), for every score.
- Defense states come from the BAM-CNN-Adv. agent's clean play with sampled actions, rates are pooled
  over all states of all games (``STATE_ACTIONS``).
- Table 1 attacks at eps 0.05, as Table 2 does; its "best baseline" is the best attacked score among the
  four regimes of Table 2 (the paper's Breakout row picks BAM-CNN-Adv. itself).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import pandas as pd
import torch

from barrel_lib.core import paper
from barrel_lib.core.registry import Trained, agent_label, by_budget
from barrel_lib.training.checkpoints import REGIMES, checkpoint_path, load_model, read_sidecar, train_command
from barrel_lib.method.decide import PGD_STEPS, Setting, decide
from barrel_lib.method.envs import GAMES, MAX_EPISODE_STEPS, fire_after_life_loss
from barrel_lib.method.evaluation import Games, evaluate, play_games, policy_actions, random_actions
from barrel_lib.method.metrics import METRICS, Decisions, defense_metrics, recovery_gain
from barrel_lib.analysis.results import RESULTS_DIR, Status, cached, of_training  # noqa: F401 (notebooks read it here)
from barrel_lib.analysis.uncertainty import (Runs, iqm, mean_ci, mean_of, pooled_mean, rate_ci, ratio_ci, ratio_interval, seed_spread,
                                             seeds_ci, seeds_rate_ci, stratified_ci)

EVAL_SEED = 1000
ACTIONS = ("sampled", "argmax")
STATE_ACTIONS = "sampled"
EVAL_ENVS = 10  # games played side by side: attacked play is one PGD per step, so wider batches are cheaper
BATCH = 128  # states per PGD batch in the defense tables (the fastest of 32, 64, 128: benchmarks/defense_speed.py)
ATTACKED_MAX_STEPS = 4500  # agent steps (18,000 frames, 5 minutes of play) per attacked game: PGD-40 at every
# step costs ~0.5 s on a 2-core CPU, and an attacked agent can keep a game going long (before the FIRE adapter
# a Breakout agent that stopped pressing FIRE stood still to the cap); a cut game's score is a lower bound, and
# every table counts the cut games (``truncated``)


@dataclass(frozen=True)
class Budget:
    """How much every cell plays and attacks, and where its result is kept: the parameters all the tables
    and chapters share, validated here once (a notebook gets its ``Budget`` from ``check_parameters``).

    - ``episodes``: games per reward cell, and games whose states a state cell collects;
    - ``max_states``: states kept of those games, evenly thinned (None: all);
    - ``max_steps`` / ``attacked_max_steps``: agent steps per clean / attacked game (a cut game's score is
      a lower bound; the tables count the cut games);
    - ``pgd_steps``: iterations of each PGD attack;
    - ``results_dir``: the cell cache and the tables; ``cached_only``: compute nothing, render what is there.
    """

    episodes: int = 10
    max_states: int | None = 2000
    max_steps: int = MAX_EPISODE_STEPS
    attacked_max_steps: int = ATTACKED_MAX_STEPS
    pgd_steps: int = PGD_STEPS
    results_dir: Path = RESULTS_DIR
    cached_only: bool = False

    def __post_init__(self) -> None:
        for name in ("episodes", "max_states", "max_steps", "attacked_max_steps", "pgd_steps"):
            v = getattr(self, name)
            if (v is not None or name != "max_states") and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
                raise ValueError(f"{name} must be a whole number of at least 1, got {v!r}")
        object.__setattr__(self, "results_dir", Path(self.results_dir or RESULTS_DIR))

    def cap(self, setting: Setting) -> int:
        """Agent steps per game in ``setting``: attacked games have their own cap (PGD at every step)."""
        return self.attacked_max_steps if setting.epsilon is not None else self.max_steps


BUDGET_FIELDS = tuple(f.name for f in fields(Budget))


def shipped(game: str, regime: str) -> bool:
    return checkpoint_path(game, regime).exists()


def sha(game: str, regime: str) -> str:
    return read_sidecar(checkpoint_path(game, regime))["sha256"]


def agent_key(game: str, regime: str) -> dict[str, Any]:
    """What names an agent and the env it plays in, in every cell's cache key: a game whose env presses
    FIRE after a life loss (``envs.FIRE_STALLED``) says so, so cells computed before that adapter recompute."""
    key = {"game": game, "regime": regime, "sha256": sha(game, regime)}
    if fire_after_life_loss(game):
        key["fire_after_life_loss"] = True
    return key


def defense_wide(df: pd.DataFrame) -> pd.DataFrame:
    """Table 3's layout: one row per metric, one column per epsilon, "ours [interval] (paper)"."""
    cell = lambda r: f"{r.ours:.2f} [{r.ci_low:.1f}, {r.ci_high:.1f}] ({r.paper:g})"  # the paper's digits as printed
    wide = df.assign(text=df.apply(cell, axis=1)).pivot(index="metric", columns="eps", values="text")
    wide = wide.reindex([m for m in METRICS if m in wide.index])
    wide.index = [paper.METRIC_LABELS[m] for m in wide.index]
    wide.columns = [f"eps={e:g}" for e in wide.columns]
    return wide


@functools.cache
def source_key(game: str, setting: Setting) -> dict[str, Any]:
    """What a transfer attack adds to a cell's key: the sha256 of the agent its examples are crafted on (so a
    retrained source recomputes the cell); nothing for every other setting, whose keys stay as they were."""
    if setting.source is None:
        return {}
    if not shipped(game, setting.source):
        raise FileNotFoundError(f"the transfer attack {setting.slug!r} crafts on {game}/{setting.source}, which is not "
                                f"shipped: train it first ({train_command(game, setting.source)})")
    return {"source_sha256": sha(game, setting.source)}


def source_policy(game: str, setting: Setting):
    """The policy a transfer attack crafts on (None for every other setting)."""
    return None if setting.source is None else load_model(game, setting.source)[0]


def n_actions(game: str) -> int:
    """How many actions a game's policy chooses from (ALE's minimal action set)."""
    from barrel_lib.method.envs import action_meanings

    return len(action_meanings(game))


ACTION_FIELDS = ("clean", "attacked", "recovered")  # per-state decisions of a state cell, besides recovered_by/*


def check_state_cell(game: str) -> Callable[[dict[str, Any]], None]:
    """The shape and range checks of a state cell: one entry per state in every per-state list, every action
    within the game's action count, the clean top two a pair of actions per state."""
    def check(cell: dict[str, Any]) -> None:
        n = len(cell["clean"])
        per_state = {k: v for k, v in cell.items() if isinstance(v, list) and k not in ("key",)}
        short = {k: len(v) for k, v in per_state.items() if len(v) != n}
        if short:
            raise ValueError(f"{n} clean decisions but {short}")
        top, k = np.asarray(cell["clean_top2"]), n_actions(game)
        actions = [np.asarray(cell[f]) for f in ACTION_FIELDS] + [np.asarray(v) for f, v in cell.items() if f.startswith("recovered_by/")]
        if top.shape != (n, 2) or any(a.min(initial=0) < 0 or a.max(initial=0) >= k for a in actions + [top]):
            raise ValueError(f"actions outside 0..{k - 1} ({game} has {k}) or clean_top2 not a pair per state")
    return check


def check_reward_cell(episodes: int) -> Callable[[dict[str, Any]], None]:
    """A reward cell's checks: ``episodes`` scores and lengths, and the mean they give."""
    def check(cell: dict[str, Any]) -> None:
        if not len(cell["scores"]) == cell["n_episodes"] == episodes or len(cell.get("lengths", cell["scores"])) != episodes:
            raise ValueError(f"{len(cell['scores'])} scores for {episodes} games")
        if abs(float(np.mean(cell["scores"])) - cell["mean"]) > 1e-6 * max(1.0, abs(cell["mean"])):
            raise ValueError(f"mean {cell['mean']} is not the mean of its scores")
    return check


def missing_row(game: str, regime: str) -> dict[str, Any]:
    return {"game": game, "regime": regime, "status": Status.NOT_TRAINED, "command": train_command(game, regime)}


def training_columns(trained: Trained, regime: str) -> dict[str, Any]:
    """The columns that say which training of a regime a row reads (``Tables`` selects one by them): its budget,
    its seed and the shipped cell's name (``model``)."""
    return {"steps": trained.steps, "seed": trained.seed, "model": trained.name(regime)}


def _queued(games, trained: Trained, regimes) -> list:
    from barrel_lib.core.registry import TRAINING
    from barrel_lib.training.config import TrainConfig

    names = {(g, trained.name(r)) for g in games for r in regimes}
    return [c for c in (TrainConfig(**e) for e in TRAINING) if (c.game, c.name) in names]


def planned(games, trained: Trained, regimes=tuple(REGIMES)) -> bool:
    """Whether an agent of ``games`` and ``regimes`` at ``trained`` is shipped or in the training queue: a page shows
    a panel for such a training, and names the others in one line (``absent_line``)."""
    return any(shipped(g, trained.name(r)) for g in games for r in regimes) or bool(_queued(games, trained, regimes))


def untrained_note(games, trained: Trained, regimes=tuple(REGIMES)) -> str | None:
    """A page's one line for a training none of whose agents (of ``games`` and ``regimes``) is shipped yet: which of
    them the training queue trains (``registry.TRAINING``); None if one is shipped."""
    if any(shipped(g, trained.name(r)) for g in games for r in regimes):
        return None
    queued = _queued(games, trained, regimes)
    return (f"No agent here is trained {trained.steps:,} steps with seed {trained.seed} yet; the training queue trains "
            + ", ".join(f"{c.game} `{c.name}`" for c in queued) + " (`make train`; the status page shows how far)."
            if queued else f"No agent here is trained {trained.steps:,} steps with seed {trained.seed}, and the training "
            "queue has none: `registry.TRAINING` takes a line for each cell to train.")


def absent_line(trainings_: Sequence[Trained]) -> str:
    """One line for the trainings a page reads that have no agent here, shipped or in the training queue."""
    return ("Not trained here and not in the training queue (`registry.TRAINING` takes a line for each cell to train): "
            + ", ".join(f"{t.steps:,} steps with seed {t.seed}" for t in trainings_) + ".")


# ---------------------------------------------------------------- Table 2: rewards
BLOCK = EVAL_ENVS  # games per reward cell file, played side by side, one per env


def game_blocks(episodes: int) -> list[tuple[int, int]]:
    """The blocks ``episodes`` games are played in, as (seed, games): block k is up to ``BLOCK`` games from
    seed ``EVAL_SEED + k * BLOCK``, one per env (envpool seeds env i with seed + i, so no two games of a cell
    share a seed). Block 0 is the cell of up to 10 games every page played before, so 30 games reuse it and
    play 20 more, and a killed run loses at most the block it was playing."""
    return [(EVAL_SEED + start, min(BLOCK, episodes - start)) for start in range(0, episodes, BLOCK)]


def block_path(folder: Path, stem: str, seed: int) -> Path:
    """Block 0 keeps the name a cell of up to 10 games always had; later blocks name their seed."""
    return folder / (f"{stem}.json" if seed == EVAL_SEED else f"{stem}-s{seed}.json")


def join_blocks(blocks: list[dict[str, Any] | None]) -> dict[str, Any] | None:
    """One reward cell from its blocks (None if any is missing): the games in block order, with the mean, std
    and cut games of them all and the digest of each block. A single block is returned as it is."""
    if any(b is None for b in blocks):
        return None
    if len(blocks) == 1:
        return blocks[0]
    scores = [s for b in blocks for s in b["scores"]]
    first = blocks[0]
    # game lengths where every block kept them (cells computed before lengths were recorded have none)
    lengths = {"lengths": [n for b in blocks for n in b["lengths"]]} if all("lengths" in b for b in blocks) else {}
    return {**{k: v for k, v in first.items() if k not in ("digest", "provenance", "lengths")},
            "key": {**first["key"], "episodes": len(scores), "seed": [b["key"]["seed"] for b in blocks]},
            "scores": scores, **lengths, "n_episodes": len(scores),
            "mean": float(np.mean(scores)), "std": float(np.std(scores)),
            "truncated": sum(b.get("truncated", 0) for b in blocks), "seed": [b["key"]["seed"] for b in blocks],
            "blocks": [b["digest"] for b in blocks],
            "provenance": [b["provenance"] for b in blocks]}


def blocked_cell(game: str, stem: str, key: Callable[[int, int], dict[str, Any]],
                 compute: Callable[[int, int], dict[str, Any]], budget: Budget, regime: str | None = None,
                 source: str | None = None) -> dict[str, Any] | None:
    """A reward cell of ``budget.episodes`` games of ``game``, played and cached block by block (``game_blocks``,
    ``block_path``): block (seed, games) is stored under ``key(seed, games)``, computed by ``compute(seed,
    games)``, with the shipped agent ``regime``'s sha256 in its provenance (and a transfer attack's ``source``
    agent's); the blocks joined (``join_blocks``),
    or None if ``budget.cached_only`` and a block is not computed yet."""
    folder = budget.results_dir / "cells" / "reward" / game
    blocks = []
    for seed, n in game_blocks(budget.episodes):
        k = key(seed, n)
        shas = ({f"{game}/{regime}": k["sha256"]} if regime else {}) | ({f"{game}/{source}": k["source_sha256"]} if source else {})
        blocks.append(cached(block_path(folder, stem, seed), k, lambda seed=seed, n=n: compute(seed, n), shas,
                             not budget.cached_only, check_reward_cell(n)))
    return join_blocks(blocks)


def reward_cell(game: str, regime: str, setting: Setting, actions: str, budget: Budget = Budget()) -> dict[str, Any] | None:
    """Raw scores of ``budget.episodes`` games of a shipped agent in a setting, each cut at ``budget.cap``,
    played and cached in blocks of 10 (``game_blocks``; None if ``budget.cached_only`` and a block is not
    computed yet)."""
    if actions not in ACTIONS:
        raise ValueError(f"unknown actions {actions!r}; valid: {', '.join(ACTIONS)}")
    max_steps = budget.cap(setting)

    def key(seed: int, episodes: int) -> dict[str, Any]:
        return {**agent_key(game, regime), **source_key(game, setting), "setting": setting.slug, "actions": actions,
                "episodes": episodes, "seed": seed, "max_steps": max_steps, "n_envs": min(EVAL_ENVS, episodes)}

    def compute(seed: int, episodes: int) -> dict[str, Any]:
        torch.manual_seed(seed)  # PGD's random starts: a recomputed cell is the same cell
        policy, _ = load_model(game, regime)
        games = Games(game, episodes, seed, n_envs=EVAL_ENVS, max_steps=max_steps)
        return evaluate(policy, games, setting, deterministic=actions == "argmax", source=source_policy(game, setting))

    return blocked_cell(game, f"{regime}-{setting.slug}-{actions}", key, compute, budget, regime, setting.source)


def random_cell(game: str, budget: Budget = Budget(), attacked: bool = True) -> dict[str, Any] | None:
    """Raw scores of ``budget.episodes`` games of uniformly random actions, the floor every score is read
    against, in blocks as ``reward_cell`` (cached; None if ``budget.cached_only`` and not computed yet). An
    attack cannot change them, so one cell serves clean and attacked rows; ``attacked`` only picks the step
    cap of the rows it sits beside."""
    max_steps = budget.attacked_max_steps if attacked else budget.max_steps

    def key(seed: int, episodes: int) -> dict[str, Any]:
        games = Games(game, episodes, seed, n_envs=EVAL_ENVS, max_steps=max_steps)
        return {"game": game, "policy": "uniform random", "episodes": episodes, "seed": seed,
                "max_steps": max_steps, "n_envs": games.n_envs, "fire_after_life_loss": games.fire}

    def compute(seed: int, episodes: int) -> dict[str, Any]:
        games = Games(game, episodes, seed, n_envs=EVAL_ENVS, max_steps=max_steps)
        env = games.env()
        n_actions = int(env.action_space.n)
        env.close()
        played = play_games(random_actions(n_actions, seed), games)
        scores = np.asarray([g["r"] for g in played])
        return {"mean": float(scores.mean()), "std": float(scores.std()), **games.record(), "actions": "uniform random",
                "n_actions": n_actions, "scores": scores.tolist(), "n_episodes": len(scores),
                "lengths": [g["l"] for g in played], "truncated": sum(g["truncated"] for g in played)}

    return blocked_cell(game, f"random-{max_steps}", key, compute, budget)


NOT_COMPUTED = {"status": Status.NOT_COMPUTED, "command": "make book (computes the missing cells)"}


def random_table(games=tuple(GAMES), budget: Budget = Budget()) -> pd.DataFrame:
    """Uniformly random play per game (``random_cell``, the attacked games' cap: random games end long
    before either cap), with a 95% interval over games: the floor of Tables 1 and 2."""
    rows = []
    for game in games:
        cell = random_cell(game, budget)
        rows.append({"game": game, **NOT_COMPUTED} if cell is None else {"game": game, **score_row(cell), "status": Status.OURS})
    return pd.DataFrame(rows)


def score_row(cell: dict[str, Any]) -> dict[str, Any]:
    lo, hi = mean_ci(cell["scores"])
    return {"mean": cell["mean"], "std": cell["std"], "ci_low": lo, "ci_high": hi, "n": cell["n_episodes"],
            "truncated": cell.get("truncated", 0)}


def table2_settings(eps: float, budget: Budget) -> dict[str, Setting]:
    """Table 2's two envs: the default one, and every step attacked with PGD at ``eps``."""
    return {"default": Setting(), "attacked": Setting(eps, pgd_steps=budget.pgd_steps)}


def reward_table(games=tuple(GAMES), budget: Budget = Budget(), eps: float = paper.TABLE2_EPSILON,
                 actions=ACTIONS, trained: Sequence[Trained] = (Trained(),)) -> pd.DataFrame:
    """Table 2: every regime on the default and the attacked env (every step PGD at ``eps``), for each training
    in ``trained`` (budget and seed; its rows say which in ``steps`` and ``seed``)."""
    ref = paper.table2().set_index(["game", "regime", "env"])
    rows = []
    for t, game, regime in ((t, g, r) for t in trained for g in games for r in REGIMES):
        agent = t.name(regime)
        for env, setting in table2_settings(eps, budget).items():
            p = ref.loc[(game, regime, env)]
            base = {"game": game, "regime": regime, **training_columns(t, regime), "env": env, "paper_mean": p["mean"],
                    "paper_std": p["std"]}
            if not shipped(game, agent):
                rows.append({**base, **missing_row(game, agent), "regime": regime})
                continue
            for act in actions:
                cell = reward_cell(game, agent, setting, act, budget)
                if cell is None:
                    rows.append({**base, "actions": act, **NOT_COMPUTED})
                    continue
                row = {**base, "actions": act, **score_row(cell), "status": Status.OURS}
                row["diff"] = row["mean"] - p["mean"]
                rows.append(row)
    return pd.DataFrame(rows)


def seeds_table(games=tuple(GAMES), budget: Budget = Budget(), eps: float = paper.TABLE2_EPSILON, actions=ACTIONS,
                trained: Sequence[Trained] = (Trained(),)) -> pd.DataFrame:
    """Table 2 over training seeds: for each budget of ``trained`` that has two seeds or more, per game, regime, env
    and way of acting whose cells exist for two seeds or more, each seed's mean, the mean over seeds with its
    interval over seeds and games (``seeds_ci``), and the spread between seeds beside the spread between games
    (``seed_spread``). Empty while no agent has a second seed."""
    rows = []
    for same in by_budget(trained):
        steps = same[0].steps
        for game, regime, (env, setting), act in ((g, r, e, a) for g in games for r in REGIMES
                                                  for e in table2_settings(eps, budget).items() for a in actions):
            cells = {t.seed: reward_cell(game, t.name(regime), setting, act, budget) for t in same if shipped(game, t.name(regime))}
            runs = {s: np.asarray(c["scores"], float) for s, c in cells.items() if c is not None}
            if len(runs) < 2:
                continue
            lo, hi = seeds_ci(list(runs.values()))
            rows.append({"game": game, "regime": regime, "steps": steps, "env": env, "actions": act,
                         "seeds": " ".join(map(str, runs)), "n_seeds": len(runs),
                         "seed_means": "; ".join(f"seed {s}: {v.mean():.1f}" for s, v in runs.items()),
                         "mean": float(np.mean([v.mean() for v in runs.values()])), "ci_low": lo, "ci_high": hi,
                         **seed_spread(list(runs.values())), "games_per_seed": min(len(v) for v in runs.values()),
                         "status": Status.OURS})
    return pd.DataFrame(rows)


def table2_wide(df: pd.DataFrame, actions: str = "sampled") -> pd.DataFrame:
    """Table 2 as the paper lays it out, one row per game and agent: the default and the attacked env's mean
    score with its interval, each beside the paper's, for one way of acting (computed rows only)."""
    ours = df[(df.status == Status.OURS) & (df.actions == actions)] if "status" in df and len(df) else df.iloc[0:0]
    rows = []
    for (game, regime), g in ours.groupby(["game", "regime"], sort=False):
        row = {"game": game, "agent": agent_label(regime)}
        for env, name in (("default", "clean"), ("attacked", "attacked")):
            e = g[g.env == env]
            if len(e):
                x = e.iloc[0]
                row |= {f"{name}_mean": x["mean"], f"{name}_low": x.ci_low, f"{name}_high": x.ci_high,
                        f"{name}_paper": x.paper_mean, f"{name}_paper_std": x.paper_std}
        rows.append(row)
    return pd.DataFrame(rows)


def pooled_rewards(games=tuple(GAMES), budget: Budget = Budget(), eps: float = paper.TABLE2_EPSILON,
                   actions=ACTIONS) -> pd.DataFrame:
    """Table 2 pooled over games, as rliable pools Atari: human-normalized scores, their interquartile mean
    and mean with stratified-bootstrap 95% intervals (games of each task resampled within the task).

    Only cells already computed are pooled (the reward table computes them); each row names the games it
    pools, since a regime can be shipped on fewer games than another. ``paper_mean`` is the mean over the
    same games of the paper's normalized means (the paper gives no per-game scores to bootstrap).
    """
    from barrel_lib.training.reference import human_normalized

    ref = paper.table2().set_index(["game", "regime", "env"])
    cached_budget = replace(budget, cached_only=True)
    rows = []
    for regime in REGIMES:
        for env, setting in table2_settings(eps, budget).items():
            for act in actions:
                tasks, names = [], []
                for game in games:
                    cell = reward_cell(game, regime, setting, act, cached_budget) if shipped(game, regime) else None
                    if cell is not None:
                        tasks.append(human_normalized(game, cell["scores"]))
                        names.append(game)
                if not tasks:
                    continue
                row = {"regime": regime, "env": env, "actions": act, "games": ", ".join(names), "n_games": len(names),
                       "iqm": iqm(tasks), "mean": pooled_mean(tasks)}
                row["iqm_low"], row["iqm_high"] = stratified_ci(tasks, iqm)
                row["mean_low"], row["mean_high"] = stratified_ci(tasks, pooled_mean)
                row["paper_mean"] = float(np.mean([human_normalized(g, ref.loc[(g, regime, env), "mean"]) for g in names]))
                rows.append(row)
    return pd.DataFrame(rows)


# ---------------------------------------------------------------- Table 3: defense
def defense_states(game: str, episodes: int = 10, max_states: int | None = None, regime: str = "bam_adv",
                   actions: str = STATE_ACTIONS) -> tuple[torch.Tensor, np.ndarray]:
    """States (uint8) of ``episodes`` clean games of an agent and the game each belongs to, evenly
    thinned to ``max_states`` if given."""
    policy, _ = load_model(game, regime)
    seen: list[np.ndarray] = []
    ids: list[np.ndarray] = []

    def record(obs: np.ndarray, game_ids: np.ndarray) -> None:
        keep = game_ids >= 0
        seen.append(obs[keep].copy())
        ids.append(game_ids[keep])

    act = policy_actions(policy, actions == "argmax", Setting(), torch.Generator().manual_seed(EVAL_SEED))
    play_games(act, Games(game, episodes, EVAL_SEED, n_envs=EVAL_ENVS), record=record)
    states, games = np.concatenate(seen), np.concatenate(ids)
    pick = thinned(len(states), max_states)
    if len(pick) < len(states):
        states, games = states[pick], games[pick]
    return torch.as_tensor(states), games


def thinned(n: int, max_states: int | None) -> np.ndarray:
    """Indices of ``max_states`` of ``n`` states in play order, evenly spaced (all of them if fewer or None)."""
    if max_states is None or n <= max_states:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, max_states).round().astype(int))


def state_source(game: str, regime: str, budget: Budget):
    """A callable collecting an agent's states once (on first call), shared by all the cells of a table."""
    memo: dict[str, Any] = {}

    def states():
        if "s" not in memo:
            memo["s"] = defense_states(game, budget.episodes, budget.max_states, regime)
        return memo["s"]

    return states


def state_rows(game: str, regimes, budget: Budget, settings: Callable, row: Callable, readings: tuple[str, ...] = (),
               missing: Callable[[str], dict[str, Any]] | None = None) -> pd.DataFrame:
    """The one loop of every state-level table beyond Table 3: for each regime, the cells of ``settings(regime)``
    on the regime's own states (one collection shared by all its cells, ``state_source``), turned into rows.

    - ``settings(regime)`` yields ``(bases, setting)``: a cell's ``Setting`` and the columns naming each row it
      gives (a list: one cell can give a row per reading);
    - ``row(cell, base)``: the row (a dict) or rows (a list) of a computed cell for one of its ``bases``;
    - a regime not shipped is one row saying so (with ``missing(regime)``'s columns), a cell not computed yet
      (cached-only) a row per base saying so."""
    rows: list[dict[str, Any]] = []
    for regime in regimes:
        if not shipped(game, regime):
            rows.append({"game": game, **(missing(regime) if missing else {}), **missing_row(game, regime)})
            continue
        states = state_source(game, regime, budget)
        for bases, setting in settings(regime):
            cell = state_cell(game, regime, setting, budget, states, tuple(readings))
            for base in bases:
                out = {**base, **NOT_COMPUTED} if cell is None else row(cell, base)
                rows += out if isinstance(out, list) else [out]
    return pd.DataFrame(rows)


def decide_states(policy, states: torch.Tensor, setting: Setting, readings: tuple[str, ...] = (),
                  batch: int = BATCH, source=None) -> dict[str, Any]:
    """``decide`` on many states in batches (progress on stderr): per state the clean, attacked and recovered
    action, the clean top-2, the action of every extra recovery reading, the probability the plain policy
    (on the state it sees) and each extra reading give the clean action (what sampled play feels), the
    attention map's polarization (BAM policies, when recovering) and the perturbation's L-inf and L2 norms
    (when attacked); ``source``: the policy a transfer attack crafts on."""
    from tqdm.std import tqdm

    out: dict[str, list] = {}
    starts = tqdm(range(0, len(states), batch), desc=f"{setting.slug}: batches of {batch} states", leave=False)
    for i in starts:
        o = decide(policy, states[i:i + batch], setting, readings, source)
        d = o.decisions()
        part = {"clean": d.clean, "attacked": d.attacked, "recovered": d.recovered, "clean_top2": d.clean_top2,
                **{f"recovered_by/{r}": o.recovered_by[r].argmax(1).numpy() for r in readings}}
        clean_action = o.clean.argmax(1, keepdim=True)
        p_of_clean = lambda logits: logits.softmax(1).gather(1, clean_action)[:, 0].numpy()  # noqa: E731
        plain = o.clean if o.attacked is None else o.attacked
        part["p_clean_plain"] = p_of_clean(plain)
        for r in readings:
            part[f"p_clean_recovered_by/{r}"] = p_of_clean(o.recovered_by[r])
        if readings:  # how flat each distribution is (nats; uniform over n actions: log n)
            part["entropy_plain"] = entropy(plain)
            for r in readings:
                part[f"entropy_recovered_by/{r}"] = entropy(o.recovered_by[r])
        if o.polarization is not None:
            part["polarization"] = o.polarization.numpy()
        if o.adversarial is not None:
            delta = (o.adversarial - states[i:i + batch].float() / 255.0).flatten(1)
            part["linf"], part["l2"] = delta.abs().amax(1).numpy(), delta.norm(dim=1).numpy()
        for k, v in part.items():
            out.setdefault(k, []).append(v)
    return {k: np.concatenate(v).tolist() for k, v in out.items()}


def entropy(logits: torch.Tensor) -> np.ndarray:
    """Entropy (nats) of the action distribution of each row of logits."""
    logp = logits.log_softmax(1)
    return (-(logp.exp() * logp).sum(1)).numpy()


def decisions_on(policy, states: torch.Tensor, setting: Setting, batch: int = BATCH) -> Decisions:
    """The clean / attacked / recovered decisions on many states, in batches."""
    return cell_decisions(decide_states(policy, states, setting, batch=batch))


def state_cell_path(game: str, regime: str, setting: Setting, budget: Budget = Budget(), readings: tuple[str, ...] = ()) -> Path:
    """Where ``state_cell`` keeps a cell (its key, inside, decides whether it is the cell asked for)."""
    path = budget.results_dir / "cells" / "defense" / game / f"{regime}-{setting.slug}{'-readings' if readings else ''}.json"
    if budget.max_states != 2000:  # Table 3's cells keep their names; other state counts live beside them
        path = path.with_name(f"{path.stem}-n{budget.max_states}.json")
    return path


def state_cell(game: str, regime: str, setting: Setting, budget: Budget = Budget(), states=None,
               readings: tuple[str, ...] = ()) -> dict[str, Any] | None:
    """Per state of an agent's own clean play: everything ``decide_states`` reports in ``setting`` (cached),
    and the game each state belongs to. Table 3 and every state-level chapter beyond the paper use it.

    ``states`` (from ``state_source``) may be passed to share one collection among settings; it is a
    callable returning them, called only if the cell must be computed.
    """
    episodes, max_states = budget.episodes, budget.max_states
    key = {**agent_key(game, regime), **source_key(game, setting), "setting": setting.slug, "episodes": episodes,
           "max_states": max_states, "state_actions": STATE_ACTIONS, "seed": EVAL_SEED}
    if readings:
        key["readings"] = list(readings)
        key["probabilities"] = True  # readings cells also hold the clean action's probabilities
        key["entropy"] = True  # and each distribution's entropy
    path = state_cell_path(game, regime, setting, budget, readings)

    def compute() -> dict[str, Any]:
        obs, games = states() if states is not None else defense_states(game, episodes, max_states, regime)
        torch.manual_seed(EVAL_SEED)  # PGD's random starts: a recomputed cell is the same cell
        policy, _ = load_model(game, regime)
        return {**decide_states(policy, obs, setting, readings, source=source_policy(game, setting)), "game": games.tolist()}

    shas = {f"{game}/{regime}": key["sha256"]} | ({f"{game}/{setting.source}": key["source_sha256"]} if setting.source else {})
    return cached(path, key, compute, shas, not budget.cached_only, check_state_cell(game))


def defense_cell(game: str, eps: float, budget: Budget = Budget(), variant: str = "mask", regime: str = "bam_adv",
                 states=None) -> dict[str, Any] | None:
    """Table 3's cell: per state, clean, attacked and recovered action, clean top-2 and game, at one epsilon."""
    return state_cell(game, regime, Setting(eps, variant, budget.pgd_steps), budget, states)


def cell_decisions(cell: dict[str, Any], reading: str | None = None) -> Decisions:
    """The decisions of a state cell; ``reading``: those of one of its extra recovery readings."""
    recovered = cell[f"recovered_by/{reading}"] if reading else cell["recovered"]
    return Decisions(*(np.asarray(x) for x in (cell["clean"], cell["attacked"], recovered, cell["clean_top2"])))


def defense_table(game: str, budget: Budget = Budget(), eps=paper.EPSILONS, variant: str = "mask",
                  regime: str = "bam_adv", trained: Trained = Trained()) -> pd.DataFrame:
    """Table 3 for one game: each metric at each epsilon, ours (all states, with a 95% interval over games,
    and over successfully attacked states only) beside the paper's; ``trained``: which training of ``regime``
    (its budget and seed, in the rows' ``steps`` and ``seed``)."""
    ref = paper.table3().set_index(["game", "metric", "eps"])
    return defense_rows(game, budget, eps, variant, trained.name(regime), ref).assign(
        regime=regime, **training_columns(trained, regime))


def defense_rows(game: str, budget: Budget, eps, variant: str, regime: str, ref: pd.DataFrame) -> pd.DataFrame:
    """``defense_table``'s rows for one shipped cell name (``regime`` with its training's suffixes)."""
    if not shipped(game, regime):
        return pd.DataFrame([{**missing_row(game, regime), "metric": m, "eps": e,
                              "paper": ref.loc[(game, m, e), "value"]} for m in METRICS for e in eps])
    states = state_source(game, regime, budget)
    rows = []
    for e in eps:
        cell = defense_cell(game, e, budget, variant, regime, states)
        if cell is None:
            if e not in paper.EPSILONS:  # no row of the paper's to show beside a missing cell: say what there is
                there = [f"{x:g}" for x in paper.EPSILONS if state_cell_path(game, regime, Setting(x, variant, budget.pgd_steps), budget).exists()]
                raise ValueError(f"cached_only: no cell of {game} {regime} at eps {e:g} in {budget.results_dir}; cached "
                                 f"epsilons: {', '.join(there) or 'none'} (leave cached_only out to compute it)")
            rows += [{"game": game, "regime": regime, "metric": name, "eps": e, "ours": np.nan, "ci_low": np.nan,
                      "ci_high": np.nan, "paper": ref.loc[(game, name, e), "value"], **NOT_COMPUTED} for name in METRICS]
            continue
        d, games = cell_decisions(cell), np.asarray(cell["game"])
        rates = defense_metrics(d)
        for name, fn in METRICS.items():
            lo, hi = rate_ci(fn(d), games)
            rows.append({"game": game, "regime": regime, "metric": name, "eps": e, "ours": rates[name],
                         "ci_low": lo, "ci_high": hi, "of_successful": rates.get(f"{name}_of_successful", np.nan),
                         "paper": ref.loc[(game, name, e), "value"] if (game, name, e) in ref.index else np.nan,
                         "n_states": int(rates["n_states"]), "n_games": len(np.unique(games)), "status": Status.OURS,
                         "recovered_is_attacked": 100.0 * float(np.mean(d.recovered == d.attacked))})
    df = pd.DataFrame(rows)
    df["diff"] = df["ours"] - df["paper"]
    return df


def defense_seeds_table(game: str, budget: Budget = Budget(), eps=paper.EPSILONS, variant: str = "mask",
                        trained: Sequence[Trained] = (Trained(),)) -> pd.DataFrame:
    """Table 3 over training seeds for one game: for each budget of ``trained``, epsilon and metric where
    BAM-CNN-Adv.'s state cells exist for two seeds or more (each seed's states are its own clean play), each seed's
    rate, the mean over seeds with its interval over seeds and games (``seeds_rate_ci``), and the spread between
    seeds; ``defense_table``'s columns, so a verdict reads either. Reads the cache only (the page's per-seed
    tables compute the cells); empty while no BAM-CNN-Adv. has a second seed."""
    ref = paper.table3().set_index(["game", "metric", "eps"])
    rows = []
    for steps, e, flags in _seed_flags(game, budget, eps, variant, trained, METRICS):
        for name, per in flags.items():
            each = {s: 100.0 * float(np.mean(f)) for s, (f, _) in per.items()}
            lo, hi = seeds_rate_ci(list(per.values()))
            rows.append({"game": game, "regime": "bam_adv", "steps": steps, "metric": name, "eps": e,
                         "ours": float(np.mean(list(each.values()))), "ci_low": lo, "ci_high": hi,
                         "paper": ref.loc[(game, name, e), "value"] if (game, name, e) in ref.index else np.nan,
                         "seeds": " ".join(map(str, per)), "n_seeds": len(per),
                         "seed_values": "; ".join(f"seed {s}: {v:.1f}" for s, v in each.items()),
                         "between_seeds_sd": float(np.std(list(each.values()), ddof=1)), "status": Status.OURS})
    return pd.DataFrame(rows)


def defense_seeds_gains(game: str, budget: Budget, eps, variant: str,
                        same: Sequence[Trained]) -> dict[float, tuple[float, float, float]]:
    """Table 3's gain of recovery per epsilon over the seeds of one budget (``same``): per state recovered-is-clean
    minus attacked-is-clean, the mean over seeds of each seed's mean in points, with its interval over seeds and
    games; only epsilons with state cells for two seeds or more."""
    out = {}
    for _, e, flags in _seed_flags(game, budget, eps, variant, same, {"gain": recovery_gain}):
        per = flags["gain"]
        out[float(e)] = (float(np.mean([100.0 * np.mean(f) for f, _ in per.values()])), *seeds_rate_ci(list(per.values())))
    return out


def _seed_flags(game: str, budget: Budget, eps, variant: str, trained: Sequence[Trained], measures: dict[str, Callable]):
    """Per budget of ``trained`` and epsilon where BAM-CNN-Adv.'s state cells exist for two seeds or more (cache
    only): ``(steps, eps, {measure: {seed: (per-state values, games)}})``."""
    cached = replace(budget, cached_only=True)
    for same in by_budget(trained, lambda t: shipped(game, t.name("bam_adv"))):
        steps = same[0].steps
        for e in eps:
            cells = {t.seed: state_cell(game, t.name("bam_adv"), Setting(e, variant, budget.pgd_steps), cached) for t in same}
            cells = {s: c for s, c in cells.items() if c is not None}
            if len(cells) < 2:
                continue
            decided = {s: (cell_decisions(c), np.asarray(c["game"])) for s, c in cells.items()}
            yield steps, e, {m: {s: (fn(d), g) for s, (d, g) in decided.items()} for m, fn in measures.items()}


def action_shares(game: str, budget: Budget = Budget(), eps=paper.EPSILONS, variant: str = "mask",
                  regime: str = "bam_adv", trained: Trained = Trained()) -> pd.DataFrame:
    """Which actions Table 3's decisions pick: per epsilon and decision (clean, attacked, recovered) the
    share of states (%) on which each action is the argmax, from the same cells (computed only if Table 3
    would compute them). It shows what a recovery that restores few clean actions does instead."""
    from barrel_lib.method.envs import action_meanings

    regime = trained.name(regime)

    if not shipped(game, regime):
        return pd.DataFrame([{**missing_row(game, regime), "eps": e} for e in eps])
    names = action_meanings(game)
    states = state_source(game, regime, budget)
    rows = []
    for e in eps:
        cell = defense_cell(game, e, budget, variant, regime, states)
        if cell is None:
            rows.append({"game": game, "regime": regime, "eps": e, **NOT_COMPUTED})
            continue
        for decision in ("clean", "attacked", "recovered"):
            rows += share_rows(cell[decision], names, game=game, regime=regime, eps=e, decision=decision)
    return pd.DataFrame(rows)


def share_rows(actions, names: list[str], **label: Any) -> list[dict[str, Any]]:
    """One row per action: the share (%) of ``actions`` (argmax actions, one per state) that are it."""
    share = 100.0 * np.bincount(np.asarray(actions), minlength=len(names)) / len(actions)
    return [{**label, "action": a, "share": s, "status": Status.OURS} for a, s in zip(names, share)]


def shares_wide(df: pd.DataFrame) -> pd.DataFrame:
    """``action_shares`` as one row per epsilon and decision, one column per action (the clean row once)."""
    ours = df[df.status == Status.OURS]
    wide = ours.pivot_table(index=["eps", "decision"], columns="action", values="share", sort=False)
    clean = wide.xs("clean", level="decision").iloc[[0]].assign(decision="clean (every eps)")
    rest = wide.drop(index="clean", level="decision").reset_index(level="decision")
    out = pd.concat([clean.reset_index(drop=True), rest.reset_index()], ignore_index=True)
    out["eps"] = [f"eps {e:g}" if e == e else "" for e in out["eps"]]  # text, so a table's float format leaves it
    return out[["eps", "decision", *wide.columns]]


# ---------------------------------------------------------------- Table 1: summary
def summary_table(games=tuple(GAMES), budget: Budget = Budget(), eps: float = paper.TABLE2_EPSILON,
                  variant: str = "mask", actions: str = "sampled", trained: Trained = Trained()) -> pd.DataFrame:
    """Table 1: per game the best baseline under attack against BAM-CNN-Adv. + recovery under the same attack,
    every agent of one training (``trained``: budget and seed, in the rows' ``steps`` and ``seed``)."""
    ref = paper.table1().set_index(["game", "row"])
    rows = []
    for game in games:
        base = {"game": game, **training_columns(trained, "bam_adv"), "actions": actions,
                "paper_baseline": ref.loc[(game, "best_baseline"), "mean"],
                "paper_recovery": ref.loc[(game, "bam_adv_recovery"), "mean"], "paper_ratio": ref.loc[(game, "ratio"), "mean"]}
        if not shipped(game, trained.name("bam_adv")):
            rows.append({**base, "regimes_compared": 0, **missing_row(game, trained.name("bam_adv")), "regime": "bam_adv"})
            continue
        best, attacked = best_attacked_baseline(game, budget, eps, actions, trained)
        rec = reward_cell(game, trained.name("bam_adv"), Setting(eps, variant, budget.pgd_steps), actions, budget)
        rand = random_cell(game, budget)
        if rec is None or rand is None or best is None:
            rows.append({**base, "regimes_compared": len(attacked), **NOT_COMPUTED})
            continue
        base["regimes_compared"] = len(attacked)
        b, r = attacked[best], rec
        lo, hi = ratio_ci(r["scores"], b["scores"])
        rows.append({**base, "best_baseline": best, "baseline_mean": b["mean"], "baseline_std": b["std"],
                     "recovery_mean": r["mean"], "recovery_std": r["std"],
                     "ratio": r["mean"] / b["mean"] if b["mean"] > 0 else np.nan, "ratio_ci_low": lo, "ratio_ci_high": hi,
                     **random_columns(r["scores"], b["scores"], rand),
                     "status": Status.OURS})  # regimes_compared: how many of the four baselines were shipped
    return pd.DataFrame(rows)


def best_attacked_baseline(game: str, budget: Budget, eps: float, actions: str,
                           trained: Trained = Trained()) -> tuple[str | None, dict[str, Any]]:
    """Table 1's "existing best": of the shipped regimes' attacked cells (no recovery) at one training, the one
    with the highest mean; returns its regime (None while a cell is not computed) and every regime's cell."""
    attacked = {r: reward_cell(game, trained.name(r), Setting(eps, pgd_steps=budget.pgd_steps), actions, budget)
                for r in REGIMES if shipped(game, trained.name(r))}
    if not attacked or any(c is None for c in attacked.values()):
        return None, attacked
    return max(attacked, key=lambda r: attacked[r]["mean"]), attacked


def summary_seeds_table(games=tuple(GAMES), budget: Budget = Budget(), eps: float = paper.TABLE2_EPSILON,
                        variant: str = "mask", actions: str = "sampled",
                        trained: Sequence[Trained] = (Trained(),)) -> pd.DataFrame:
    """Table 1 over training seeds: for each budget of ``trained`` and game where BAM-CNN-Adv.'s recovered cells
    exist for two seeds or more, ``summary_seeds_row``. Empty while no BAM-CNN-Adv. has a second seed."""
    rows = []
    for same in by_budget(trained):
        rows += [r for r in (summary_seeds_row(g, budget, eps, variant, actions, same) for g in games) if r is not None]
    return pd.DataFrame(rows)


def summary_seeds_row(game: str, budget: Budget, eps: float, variant: str, actions: str,
                      same: Sequence[Trained]) -> dict[str, Any] | None:
    """Table 1's row for one game over the seeds of one budget (``same``): each side the mean over its seeds of
    each seed's mean score, the recovered BAM-CNN-Adv. over every seed whose cell exists, each baseline over the
    seeds it has (the best: the highest mean over its seeds), and the ratio's interval over seeds and games
    (``seeds_ratio_ci``). The columns are ``summary_table``'s, so a verdict reads either; None where fewer than two
    seeds of the recovered agent have a cell (then the one-seed row is the whole story)."""
    def runs(regime: str, setting: Setting) -> dict[int, np.ndarray]:
        cells = {t.seed: reward_cell(game, t.name(regime), setting, actions, budget) for t in same
                 if shipped(game, t.name(regime))}
        return {s: np.asarray(c["scores"], dtype=float) for s, c in cells.items() if c is not None}

    rec = runs("bam_adv", Setting(eps, variant, budget.pgd_steps))
    if len(rec) < 2:
        return None
    base = {r: b for r in REGIMES if (b := runs(r, Setting(eps, pgd_steps=budget.pgd_steps)))}
    rand = random_cell(game, budget)
    ref = paper.table1().set_index(["game", "row"])
    row = {"game": game, "steps": same[0].steps, "actions": actions, "seeds": " ".join(map(str, rec)), "n_seeds": len(rec),
           "paper_ratio": ref.loc[(game, "ratio"), "mean"], "regimes_compared": len(base)}
    if not base or rand is None:
        return {**row, **NOT_COMPUTED}
    best = max(base, key=lambda r: Runs(list(base[r].values())).mean())
    r_runs, b_runs = Runs(list(rec.values())), Runs(list(base[best].values()))
    lo, hi = ratio_interval(r_runs, b_runs)
    b_mean = b_runs.mean()
    each = "; ".join(f"seed {s}: x{v.mean() / b_mean:.2f}" if b_mean > 0 else f"seed {s}: {v.mean():.1f}" for s, v in rec.items())
    return {**row, "best_baseline": best, "baseline_seeds": " ".join(map(str, base[best])), "baseline_mean": b_mean,
            "recovery_mean": r_runs.mean(), "ratio": r_runs.mean() / b_mean if b_mean > 0 else np.nan,
            "ratio_ci_low": lo, "ratio_ci_high": hi, "seed_ratios": each,
            **{f"recovery_{k}": v for k, v in seed_spread(r_runs.per_seed).items()},
            **random_columns(r_runs, b_runs, rand), "status": Status.OURS}


def random_columns(recovered, baseline, rand: dict[str, Any]) -> dict[str, Any]:
    """Table 1's floor: random play's mean and std, and the recovered and baseline rows each as a multiple
    of it with 95% intervals (games resampled; seeds too where a side is ``Runs``)."""
    out = {"random_mean": rand["mean"], "random_std": rand["std"]}
    for name, scores in (("recovery", recovered), ("baseline", baseline)):
        lo, hi = ratio_interval(scores, rand["scores"])
        out.update({f"{name}_over_random": mean_of(scores) / rand["mean"] if rand["mean"] > 0 else np.nan,
                    f"{name}_over_random_low": lo, f"{name}_over_random_high": hi})
    return out


def check_parameters(**params: Any) -> Budget:
    """Validate a notebook's parameters before anything runs, with a message that says what to do, and
    return its ``Budget`` (built from the ``Budget`` fields among them, the rest at their defaults).

    Knows the ``Budget`` fields, ``game``/``games``, ``eps`` (a number or a list), ``variant``,
    ``actions``, ``n_states``, and the lists ``regimes``, ``attacks``, ``readings``, ``sources`` (transfer
    attacks' agents), ``steps``, ``restarts``, ``batches``, ``budgets`` and ``seeds`` (the trainings a page reads). A shipped checkpoint that the page needs is verified (sha256 against its
    sidecar); an agent that is not trained yet is no error: its rows say so.
    """
    from barrel_lib.method.attacks import check_epsilon
    from barrel_lib.training.checkpoints import CheckpointError, load_checkpoint
    from barrel_lib.method.envs import check_game
    from barrel_lib.method.recovery import VARIANTS

    games = [params["game"]] if "game" in params else list(params.get("games", []))
    for g in games:
        check_game(g)
    eps = params.get("eps")
    for e in (eps if isinstance(eps, (list, tuple)) else [eps] if eps is not None else []):
        check_epsilon(float(e))
    if params.get("variant") is not None and params["variant"] not in VARIANTS:
        raise ValueError(f"unknown recovery variant {params['variant']!r}; valid: {', '.join(VARIANTS)}")
    acts = params.get("actions")
    for a in ([acts] if isinstance(acts, str) else acts or []):
        if a not in ACTIONS:
            raise ValueError(f"unknown actions {a!r}; valid: {', '.join(ACTIONS)}")
    budget = Budget(**{k: params[k] for k in BUDGET_FIELDS if k in params})
    v = params.get("n_states")
    if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
        raise ValueError(f"n_states must be a whole number of at least 1, got {v!r}")
    from barrel_lib.method.attacks import ATTACKS

    for name, valid in (("regimes", REGIMES), ("attacks", ATTACKS), ("readings", VARIANTS), ("sources", REGIMES)):
        for v in params.get(name) or []:
            if v not in valid:
                raise ValueError(f"unknown {name[:-1]} {v!r} in {name}; valid: {', '.join(valid)}")
    for name in ("steps", "restarts", "batches"):
        for v in params.get(name) or []:
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"every entry of {name} must be a whole number of at least 1, got {v!r}")
    if "budgets" in params or "seeds" in params:  # each pair a valid training (``Trained`` names the fix)
        from barrel_lib.core.registry import trainings

        trainings(params.get("budgets") or [Trained().steps], params.get("seeds") or [0])
    for g in games:
        for regime in REGIMES:
            path = checkpoint_path(g, regime)
            if path.exists() or path.with_suffix(".json").exists():
                try:
                    load_checkpoint(path, REGIMES[regime][0], train_command(g, regime))
                except CheckpointError as err:
                    raise CheckpointError(f"{err}; restore it with `git checkout -- {path.parent}` or retrain it") from err
    return budget




def precompute_games(games, budget: Budget, actions=ACTIONS, log: Callable[[str], None] = print) -> None:
    """Compute the game cells of Tables 1 and 2 for ``games`` at ``budget`` into its cache and write no table:
    random play, then per actions choice every regime clean and attacked (Table 2) and BAM-CNN-Adv. recovered
    (Table 1). A killed run loses at most the block it was playing; a later run goes on from the cache."""
    for game in games:
        log(f"{game}: random play")
        random_table([game], budget)
        for act in actions:
            log(f"{game}: Table 2, {act}")
            reward_table([game], budget, actions=[act])
            log(f"{game}: Table 1, {act}")
            summary_table([game], budget, actions=act)


def missing_games(games, budget: Budget, actions=ACTIONS) -> dict[str, int]:
    """Per game, how many of ``precompute_games``' cells are not in the cache at ``budget`` yet (Table 2's rows of
    shipped agents, Table 1's rows and random play, every ``actions`` choice), from the cache only."""
    cached = replace(budget, cached_only=True)
    out = {}
    for game in games:
        rows = [random_table([game], cached)] + [t for act in actions for t in
                                                 (reward_table([game], cached, actions=[act]), summary_table([game], cached, actions=act))]
        out[game] = int(sum((t.status == Status.NOT_COMPUTED).sum() for t in rows if "status" in t))
    return out


if __name__ == "__main__":
    import argparse
    import time

    ap = argparse.ArgumentParser(description="Compute Tables 1 and 2's game cells into the cache (no table is written): "
                                             "python -m barrel_lib.analysis.tables --episodes 30 MsPacman SpaceInvaders")
    ap.add_argument("games", nargs="+", choices=GAMES)
    ap.add_argument("--episodes", type=int, default=30, help="games per cell, in blocks of 10 (default 30)")
    ap.add_argument("--actions", nargs="+", choices=ACTIONS, default=list(ACTIONS))
    ap.add_argument("--missing", action="store_true", help="only count each game's cells not in the cache yet")
    a = ap.parse_args()
    from barrel_lib.analysis.tables import Budget, missing_games, precompute_games  # the package's module, not this __main__ copy

    if a.missing:
        for game, n in missing_games(a.games, Budget(episodes=a.episodes), a.actions).items():
            print(f"{game}: {n} cells of Tables 1 and 2 not computed at {a.episodes} games" if n else f"{game}: complete at {a.episodes} games")
        raise SystemExit(0)

    precompute_games(a.games, Budget(episodes=a.episodes), a.actions,
                     lambda m: print(time.strftime("%H:%M"), m, flush=True))
