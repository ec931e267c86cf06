"""The project's one registry: the paper's games and training regimes, every training cell in the order the queue trains it (``TRAINING``, read by the
queue and the Ray grid), every notebook (the shipped cells it is computed from, its quick profile, whether it
renders from the cache alone, the command that runs it) and every page (which notebook, with which parameters,
where in the table of contents). ``book.py`` executes the pages from it, the quick profile and the parameter
checks read it, and the table of contents (``book/_toc.yml``) and the intro's table of commands are generated
from it: a new page is one entry here."""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from collections.abc import Callable, Sequence
from typing import Any

# ---------------------------------------------------------------- the paper's grid
# The games (name -> the ALE id their envs wrap, ``method.envs``) and the four regimes (name -> architecture,
# adversarially trained), declared here once: every wing reads them from here.
GAMES = {
    "Breakout": "BreakoutNoFrameskip-v4",
    "MsPacman": "MsPacmanNoFrameskip-v4",
    "SpaceInvaders": "SpaceInvadersNoFrameskip-v4",
}
REGIMES = {"nature": ("nature", False), "bam": ("bam", False), "nature_adv": ("nature", True), "bam_adv": ("bam", True)}

_FOUR = tuple(REGIMES)  # the paper's grid
PAPER_STEPS = 2_000_000  # the budget every page's agents are trained to (``TrainConfig.timesteps``' default)
PAPER_STRENGTH_STEPS = 10_000_000  # the RL Zoo's budget for these hyperparameters (issue 35)


@dataclass(frozen=True, order=True)
class Trained:
    """Which training of a regime an agent is: its budget in steps and its seed. ``name`` gives the shipped cell's
    name as ``TrainConfig.name`` writes it (``bam_adv``, ``bam_adv-t10000000``, ``bam_adv-seed1``), so a page that
    reads a regime at another budget or seed reads that cell's checkpoint and cache keys, and the 2M seed-0 agent
    keeps the bare regime name every cell was computed under."""

    steps: int = PAPER_STEPS
    seed: int = 0

    def __post_init__(self) -> None:
        for name, least in (("steps", 1), ("seed", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < least:
                raise ValueError(f"a training's {name} must be a whole number of at least {least}, got {v!r} "
                                 f"(budgets: training steps such as {PAPER_STRENGTH_STEPS}; seeds: 0, 1, 2, ...)")

    def name(self, regime: str) -> str:
        return regime + (f"-seed{self.seed}" if self.seed else "") + (f"-t{self.steps}" if self.steps != PAPER_STEPS else "")

    @property
    def is_default(self) -> bool:
        return self == Trained()

    @property
    def label(self) -> str:
        return f"{self.steps / 1e6:g}M steps, seed {self.seed}"


def trainings(budgets=(PAPER_STEPS,), seeds=(0,)) -> list[Trained]:
    """Every (budget, seed) pair a page reads, the default training first (a page's verdicts stand on it)."""
    out = sorted({Trained(int(b) if isinstance(b, float) and b.is_integer() else b, s) for b in budgets for s in seeds})
    return sorted(out, key=lambda t: (not t.is_default, t.steps, t.seed))


def by_budget(trained: Sequence[Trained], keep: Callable[[Trained], bool] = lambda t: True) -> list[list[Trained]]:
    """The trainings of ``trained`` that ``keep`` accepts, grouped by budget (fewest steps first, seeds in the order
    given), only the budgets with two seeds or more: what every "over training seeds" row pools."""
    groups = [[t for t in trained if t.steps == steps and keep(t)] for steps in sorted({t.steps for t in trained})]
    return [g for g in groups if len(g) >= 2]


CELL_OPTION_WORDS = {"bamproduct": "BAM gate: product"}  # ``TrainConfig.name`` parts a reader may not decode


def agent_label(name: str) -> str:
    """A cell or agent name (``TrainConfig.name``: regime, then what differs from the paper's protocol; a snapshot
    adds ``-atSTEP``) as a reader says it: ``bam_adv-bamproduct`` -> ``BAM-CNN-Adv., BAM gate: product``,
    ``bam_adv-t10000000-at4000000`` -> ``BAM-CNN-Adv., 10M-step run at 4M steps``, ``bam_adv-seed1`` ->
    ``BAM-CNN-Adv., seed 1``. A part it does not know is kept as written."""
    import re

    from barrel_lib.core.paper import REGIME_LABELS

    regime, *options = name.split("-")
    parts, run, at = [], None, None
    for o in options:
        if m := re.fullmatch(r"t(\d+)", o):
            run = int(m[1])
        elif m := re.fullmatch(r"at(\d+)", o):
            at = int(m[1])
        elif m := re.fullmatch(r"seed(\d+)", o):
            parts.append(f"seed {m[1]}")
        else:
            parts.append(CELL_OPTION_WORDS.get(o, o))
    if run is not None:
        parts.insert(0, f"{run / 1e6:g}M-step run at {at / 1e6:g}M steps" if at is not None else f"{run / 1e6:g}M steps")
    elif at is not None:
        parts.insert(0, f"at {at / 1e6:g}M steps")
    return REGIME_LABELS.get(regime, regime) + "".join(f", {p}" for p in parts)


BAM_FORM_MODELS = {"bam_adv": "sum", "bam_adv-bamproduct": "product"}  # the BAM-form experiment: model -> BAM form

# ---------------------------------------------------------------- training cells
# The priority order; a later experiment is one more line (any TrainConfig identity field may be set).
TRAINING: list[dict[str, Any]] = [
    dict(game="MsPacman", arch="bam", adversarial=True),
    dict(game="MsPacman", arch="nature", adversarial=True),
    dict(game="MsPacman", arch="nature", adversarial=False),
    dict(game="MsPacman", arch="bam", adversarial=False),
    # Table 3 on every game next. Breakout's cells press FIRE after a life loss (envs.FIRE_STALLED): the
    # learning-parity benchmark found stock SB3 learning Breakout about twice as fast as our adapter
    # without it (docs/lab-notes.md, "Breakout and the RL Zoo"); the handed-over Breakout nature, trained without it,
    # stays shipped until its cell is trained again under the same protocol as the other three
    dict(game="SpaceInvaders", arch="bam", adversarial=True),
    dict(game="Breakout", arch="bam", adversarial=True),
    dict(game="Breakout", arch="nature", adversarial=False),
    dict(game="Breakout", arch="bam", adversarial=False),
    dict(game="Breakout", arch="nature", adversarial=True),
    dict(game="SpaceInvaders", arch="nature", adversarial=False),
    dict(game="SpaceInvaders", arch="bam", adversarial=False),
    dict(game="SpaceInvaders", arch="nature", adversarial=True),
    # beyond the paper: BAM as its public code computes the gate (issue 12), same budget
    dict(game="MsPacman", arch="bam", adversarial=True, bam_form="product"),
    # paper strength (issue 35): the RL Zoo's 10M-step budget, its schedules annealed over 10M, and more seeds.
    # The first run keeps its state at 2M, 4M, 6M and 8M steps as snapshot agents (the budget chapter).
    dict(game="MsPacman", arch="bam", adversarial=True, timesteps=10_000_000,
         snapshots=(2_000_000, 4_000_000, 6_000_000, 8_000_000)),
    dict(game="MsPacman", arch="nature", adversarial=True, timesteps=10_000_000),
    dict(game="MsPacman", arch="bam", adversarial=True, seed=1),
    dict(game="MsPacman", arch="bam", adversarial=True, seed=2),
    dict(game="SpaceInvaders", arch="bam", adversarial=True, timesteps=10_000_000),
    dict(game="MsPacman", arch="nature", adversarial=False, timesteps=10_000_000),
    dict(game="MsPacman", arch="bam", adversarial=False, timesteps=10_000_000),
    dict(game="Breakout", arch="bam", adversarial=True, timesteps=10_000_000),
]





# the trainings (budgets and seeds) the pages of Tables 1-3, Figure 2 and the attention maps read by default (their
# notebooks' ``budgets`` and ``seeds``), and their cell names' suffixes as ``uses`` patterns
DEFAULT_BUDGETS = (PAPER_STEPS, PAPER_STRENGTH_STEPS)
DEFAULT_SEEDS = (0, 1, 2)
_TRAININGS = tuple(t.name("") for t in trainings(DEFAULT_BUDGETS, DEFAULT_SEEDS))


@dataclass(frozen=True)
class Notebook:
    """One notebook of ``notebooks/``. ``uses``: the shipped cells (``Game/cell name`` patterns, fnmatch;
    ``{game}``: a per-game page's game) it is computed from, so a page must include every shipped cell they
    match and a newly shipped agent makes just the pages that match it stale. ``quick``: the tiny parameters of
    the tests' profile. ``cached_only``: it has a ``cached_only`` parameter (render from the cache, play
    nothing). ``label`` and ``example``: the intro's row (what it regenerates, papermill's ``-p`` arguments)."""

    name: str
    label: str
    uses: tuple[str, ...] = ()
    quick: dict[str, Any] = field(default_factory=dict)
    cached_only: bool = False
    example: str = ""


NOTEBOOKS: dict[str, Notebook] = {n.name: n for n in (
    Notebook("summary_table", "Table 1", tuple(f"*/{r}{t}" for r in _FOUR for t in _TRAININGS),
             {"episodes": 2, "attacked_max_steps": 50, "pgd_steps": 2, "games": ["Breakout"]}, True),
    Notebook("reward_table", "Table 2", tuple(f"*/{r}{t}" for r in _FOUR for t in _TRAININGS),
             {"episodes": 2, "actions": ["sampled"], "max_steps": 200, "attacked_max_steps": 50, "pgd_steps": 2,
              "games": ["MsPacman"]}, True,
             "-p episodes 10 -p eps 0.05"),
    Notebook("defense_table", "Table 3, one game", tuple(f"{{game}}/bam_adv{t}" for t in _TRAININGS), {"episodes": 1, "max_states": 16, "pgd_steps": 2},
             True, "-p game MsPacman -p variant mask"),
    Notebook("qualitative", "Figure 2", tuple(f"{{game}}/bam_adv{t}" for t in _TRAININGS), {"n_states": 2, "n_measure": 4, "measure_eps": [0.1]},
             example="-p game MsPacman -p eps 0.1"),
    Notebook("attention", "attention", tuple(f"{{game}}/{r}{t}" for r in ("bam", "bam_adv") for t in _TRAININGS),
             {"episodes": 1, "max_states": 16},
             example="-p game MsPacman"),
    Notebook("architecture", "Figure 1"),
    Notebook("training_curves", "learning curves", ("*/*",)),  # every shipped cell, experiments beyond the grid too
    Notebook("performance", "performance and fidelity of the engineering"),  # the benchmarks' results, no agent
    Notebook("adaptive_attack", "adaptive attack", ("*/bam_adv",),
             {"episodes": 1, "max_states": 16, "pgd_steps": 2, "eps": [0.1], "max_steps": 100, "attacked_max_steps": 30,
              "games": ["MsPacman"]}, True, "-p games '[\"MsPacman\"]'"),
    Notebook("attack_sweep", "epsilon sweep, one game", tuple(f"{{game}}/{r}" for r in _FOUR),
             {"episodes": 1, "max_states": 16, "pgd_steps": 2, "eps": [0.01, 0.1]}, True, "-p game MsPacman"),
    Notebook("attack_strength", "attack strength", ("*/nature", "*/bam_adv"),
             {"episodes": 1, "max_states": 16, "steps": [2, 4], "restarts": [1, 2], "eps": [0.1], "games": ["SpaceInvaders"]},
             True),
    Notebook("recovery_ablation", "recovery ablation", ("*/bam", "*/bam_adv"),
             {"episodes": 1, "max_states": 16, "pgd_steps": 2, "eps": [0.1], "max_steps": 100, "attacked_max_steps": 30,
              "games": ["MsPacman"], "attacked_games": ["MsPacman"], "attacked_actions": ["sampled"]}, True),
    Notebook("bam_form", "BAM's gate", tuple(f"MsPacman/{m}" for m in BAM_FORM_MODELS),  # the notebook's game
             {"episodes": 1, "max_states": 16, "pgd_steps": 2, "eps": [0.1]}, True),
    Notebook("inference_cost", "inference cost", quick={"repeats": 2}),
    Notebook("recovery_in_play", "recovery in play at small budgets", ("*/bam_adv", "*/nature_adv"),
             {"episodes": 1, "max_steps": 30, "attacked_max_steps": 20, "pgd_steps": 2, "eps": [0.01],
              "play_readings": ["mask"], "games": ["MsPacman"]}, True, "-p games '[\"Breakout\"]'"),
    Notebook("transfer_attack", "transfer attacks", ("*/bam_adv", "*/nature_adv", "*/nature"),
             {"episodes": 1, "max_states": 16, "pgd_steps": 2, "eps": [0.1], "score_episodes": 1, "max_steps": 30,
              "attacked_max_steps": 20, "games": ["Breakout"]}, True),
    Notebook("budget", "does it depend on the budget", ("MsPacman/bam_adv", "MsPacman/*-t10000000*"),  # the run's game
             {"episodes": 1, "state_episodes": 1, "max_states": 16, "map_episodes": 1, "map_states": 16, "kept_states": 4,
              "pgd_steps": 2, "max_steps": 30, "attacked_max_steps": 20}, True),
    Notebook("attack_suite", "attack suite and the robust-RL protocol", tuple(f"*/{r}" for r in _FOUR),
             {"episodes": 1, "max_states": 16, "eps": [0.1], "suite": ["PGD-2", "MAD-2", "FGSM"],
              "robust_eps": [1 / 255], "robust_steps": 2, "score_episodes": 1,
              "max_steps": 30, "attacked_max_steps": 20, "games": ["SpaceInvaders"]}, True),
)}


@dataclass(frozen=True)
class Page:
    """One page of the book: a notebook executed with ``params`` into ``book/pages/<name>.ipynb``. ``pending``:
    its cells are still being computed (hours of attacked games); a full build renders it from the cells
    committed so far (cached-only, its missing rows say so), and ``python -m barrel_lib.book --only <name>``
    computes the rest."""

    name: str
    notebook: str
    params: dict[str, Any] = field(default_factory=dict)
    pending: bool = False


def _per_game(prefix: str, notebook: str) -> list[Page]:
    return [Page(f"{prefix}_{g}", notebook, {"game": g}) for g in GAMES]


# in the order a build executes them
PAGES: tuple[Page, ...] = (
    Page("architecture", "architecture"), Page("training_curves", "training_curves"), Page("reward_table", "reward_table"),
    *_per_game("defense", "defense_table"), Page("summary_table", "summary_table"),
    *_per_game("qualitative", "qualitative"), *_per_game("attention", "attention"),
    *_per_game("beyond_sweep", "attack_sweep"), Page("beyond_strength", "attack_strength"),
    Page("beyond_adaptive", "adaptive_attack"), Page("beyond_ablation", "recovery_ablation"),
    Page("beyond_bam_form", "bam_form"), Page("beyond_inference", "inference_cost"),
    Page("beyond_suite", "attack_suite", pending=True), Page("beyond_transfer", "transfer_attack", pending=True),
    Page("beyond_play", "recovery_in_play", pending=True), Page("beyond_budget", "budget", pending=True),
    Page("performance", "performance"),
)
PENDING = tuple(p.name for p in PAGES if p.pending)


def compute_command(page: str) -> str:
    """The command that computes a pending page's missing cells (a full build renders it cached-only)."""
    return f"python -m barrel_lib.book --only {page} (computes the missing cells)"


PAGE = {p.name: p for p in PAGES}

# the table of contents, in the paper's order: (caption, files under book/); a page of PAGES by its name, the
# generated pages (claims, findings, status) and the Markdown chapters by their file
TOC: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("The paper's results", ("pages/claims", "readings", "pages/architecture", "pages/summary_table", "pages/reward_table",
                             *(f"pages/defense_{g}" for g in ("MsPacman", "Breakout", "SpaceInvaders")),
                             *(f"pages/qualitative_{g}" for g in ("MsPacman", "Breakout", "SpaceInvaders")),
                             *(f"pages/attention_{g}" for g in ("MsPacman", "Breakout", "SpaceInvaders")))),
    ("Beyond the paper", ("pages/findings", "pages/beyond_budget", "pages/beyond_adaptive",
                          *(f"pages/beyond_sweep_{g}" for g in ("MsPacman", "Breakout", "SpaceInvaders")),
                          "pages/beyond_strength", "pages/beyond_suite", "pages/beyond_transfer", "pages/beyond_ablation",
                          "pages/beyond_play", "pages/beyond_bam_form", "pages/beyond_inference")),
    ("How we got there", ("running", "pages/training_curves", "pages/status", "pages/performance")),
)


# A quick build (the tests' smoke test) executes each notebook once: a per-game notebook on the game named here,
# a multi-game one on the games of its quick profile, so that its cost does not grow with the games and agents,
# and the three games are each played by some page; the other per-game pages of a quick build are placeholders (``python -m barrel_lib.book --quick --all-games`` executes
# them too).
QUICK_GAME = {"defense_table": "MsPacman", "qualitative": "MsPacman", "attention": "Breakout",
              "attack_sweep": "SpaceInvaders"}


def quick_pages(all_games: bool = False) -> tuple[str, ...]:
    """The pages a quick build executes, in build order: every page, or with one game per per-game notebook
    (``QUICK_GAME``)."""
    return tuple(p.name for p in PAGES if all_games or p.params.get("game", QUICK_GAME.get(p.notebook)) == QUICK_GAME.get(p.notebook))


def toc_yaml() -> str:
    """``book/_toc.yml`` as the registry gives it."""
    lines = ["format: jb-book", "root: intro", "parts:"]
    for caption, files in TOC:
        lines += [f"  - caption: {caption}", "    chapters:"] + [f"      - file: {f}" for f in files]
    return "\n".join(lines) + "\n"


def commands_table() -> str:
    """The intro's table: the papermill command of every notebook (one row per notebook, in the registry's order)."""
    rows = ["| page | command |", "| --- | --- |"]
    for n in NOTEBOOKS.values():
        rows.append(f"| {n.label} | `papermill notebooks/{n.name}.ipynb OUT.ipynb{' ' + n.example if n.example else ''}` |")
    return "\n".join(rows)


def quick_profile(notebook: str, results_dir: str | None = None) -> dict[str, Any]:
    """The quick profile's parameters of a notebook, with a temporary results folder unless one is given."""
    quick = NOTEBOOKS[notebook].quick if notebook in NOTEBOOKS else {}
    return {**quick, "results_dir": results_dir or tempfile.mkdtemp(prefix="barrel-quick-")}
