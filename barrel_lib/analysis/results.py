"""Where the book's numbers are kept: ``data/results/``, every file with its provenance.

A result is computed once per *key* (the checkpoint's sha256 and every parameter that changes it) and
stored as JSON; a notebook run finds it and reuses it, or computes it when the key differs (a retrained
agent, other parameters). Files are written atomically and only after their computation succeeded, so a
failed or killed run leaves the last good result in place.
"""

from __future__ import annotations

import datetime as dt
import enum
import hashlib
import json
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd

from barrel_lib.core.paths import RESULTS_DIR, write_atomic  # noqa: F401 (importers of results read them here too)
from barrel_lib.core.provenance import cpu_name, git_commit, package_versions
from barrel_lib.core.registry import Trained
from barrel_lib.method.decide import ITERATIVE, PGD_STEPS, SLUG_PREFIX



class Status(enum.StrEnum):
    """What a table row holds: computed numbers, or why not and (in its ``command`` column) what fills it in.
    A ``StrEnum``, so a row read back from a table's CSV compares equal to it."""

    OURS = "ours"  # computed from the cells
    NOT_COMPUTED = "not computed yet"  # its cells are not in the results folder (a cached-only build)
    NOT_TRAINED = "not trained yet"  # an agent it needs is not shipped


def computed_rows(df: pd.DataFrame) -> pd.DataFrame:
    """The rows of a table that hold computed numbers (``Status.OURS``); an empty frame with the columns ``game``
    and ``regime`` for a table that has no status or no game (nothing computed to read)."""
    return df[df["status"] == Status.OURS] if "status" in df and "game" in df else pd.DataFrame(columns=["game", "regime"])


def of_training(df: pd.DataFrame, trained: Trained) -> pd.DataFrame:
    """The rows of a table that read ``trained`` (``steps`` and ``seed`` columns; a table without them holds the
    default training only)."""
    if "steps" not in df or "seed" not in df:
        return df if trained.is_default else df.iloc[0:0]
    return df[(df.steps == trained.steps) & (df.seed == trained.seed)].reset_index(drop=True)


class Tables:
    """The tables of a results folder, by what they hold: each table's file name is declared here once
    (``NAMES``, ``{game}`` for a per-game table), and the verdicts and findings read their inputs through this
    object rather than by file name. ``get`` is None for a table not computed in that folder."""

    NAMES = {
        "table1": "table1_summary", "table1_seeds": "table1_seeds", "table2": "table2_reward", "table2_seeds": "table2_seeds",
        "table3": "table3_defense_{game}", "table3_seeds": "table3_seeds_{game}",
        "figure2": "figure2_perturbation_{game}", "attention": "attention_{game}", "attention_seeds": "attention_seeds_{game}",
        "parameter_counts": "parameter_counts",
        "adaptive_states": "beyond_adaptive_states", "ablation": "beyond_ablation",
        "ablation_attacked_scores": "beyond_ablation_attacked_scores", "sweep": "beyond_sweep_{game}",
        "bam_form": "beyond_bam_form_MsPacman", "inference_by_cpu": "beyond_inference_by_cpu",
        "inference_cost": "beyond_inference_cost", "play_small_eps": "beyond_play_small_eps",
        "transfer_states": "beyond_transfer_states", "transfer_scores": "beyond_transfer_scores", "suite": "beyond_suite",
        "robust_rl": "beyond_robust_rl_scores", "budget_play": "beyond_budget_play_{game}",
    }

    def __init__(self, root: Path | str, trained: Trained = Trained()) -> None:
        self.root = Path(root)
        self.trained = trained  # the training whose rows ``get`` reads, in a table that holds several

    def path(self, table: str, game: str | None = None) -> Path:
        """``<root>/<name>.csv`` of a table (``game`` for a per-game one)."""
        if table not in self.NAMES:
            raise KeyError(f"no table {table!r}; the tables: {', '.join(self.NAMES)}")
        name = self.NAMES[table]
        if ("{game}" in name) != (game is not None):
            raise ValueError(f"table {table} is {'per game: give game=' if game is None else 'not per game: give no game'}")
        return self.root / f"{name.format(game=game)}.csv"

    def get(self, table: str, game: str | None = None) -> pd.DataFrame | None:
        """The table's rows of this object's training (a table with ``steps`` and ``seed`` columns holds several;
        one without them holds the default training only); None if it is not computed, or holds no row of it."""
        path = self.path(table, game)
        if not path.exists():
            return None
        df = pd.read_csv(path)
        part = of_training(df, self.trained)
        return None if len(df) and not len(part) else part

    def parameters(self, table: str, game: str | None = None) -> dict[str, Any]:
        """The parameters a table was computed with (its provenance JSON), {} if it has none."""
        meta = self.path(table, game).with_suffix(".json")
        return json.loads(meta.read_text()).get("parameters", {}) if meta.exists() else {}


def provenance(parameters: dict[str, Any], checkpoints: dict[str, str] | None = None) -> dict[str, Any]:
    """Who computed a result from what: parameters, checkpoint sha256s, packages, commit, date, CPU."""
    return {"parameters": parameters, "checkpoints": checkpoints or {}, "package_versions": package_versions(),
            "git_commit": git_commit(), "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
            "cpu": cpu_name(), "precision": "float32"}


class CellError(ValueError):
    """A cached cell that cannot be trusted: it does not parse, its digest does not match, or its content is out
    of shape. The message names the file and the fix."""


def cell_digest(record: dict[str, Any]) -> str:
    """sha256 of a cell's content (everything but the digest itself), in a canonical JSON form."""
    body = {k: v for k, v in record.items() if k != "digest"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _fix(path: Path) -> str:
    return (f"delete it to have the next computing build recompute it (`rm {path}`; `make book`), or restore the "
            f"committed one (`git checkout -- {path}`)")


def read_cell(path: Path) -> dict[str, Any]:
    """A cached cell, verified: it parses and its ``digest`` matches its content; else ``CellError``."""
    path = Path(path)
    try:
        record = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise CellError(f"cached cell {path} is not valid JSON ({err}): {_fix(path)}") from None
    if not isinstance(record, dict) or "digest" not in record:
        raise CellError(f"cached cell {path} has no digest (written by hand, or before cells were sealed): {_fix(path)}")
    if record["digest"] != cell_digest(record):
        raise CellError(f"cached cell {path} was changed after it was computed (its digest does not match its "
                        f"content): {_fix(path)}")
    return record


def write_cell(path: Path, record: dict[str, Any]) -> Path:
    """Write a cell with its digest, atomically."""
    record = {**{k: v for k, v in record.items() if k != "digest"}}
    record["digest"] = cell_digest(record)
    return write_atomic(path, json.dumps(record, indent=1, sort_keys=True) + "\n")


@dataclass
class CellsRead:
    """The cells the cached computations of this process read (``cached``): each one found or computed, with the
    CPU seconds and CPU its computation recorded (None where it recorded none), and each one a cached-only
    computation asked for and did not find, with its key. A page reads them at its end (``cost_note``): what its
    numbers took to compute, and what its missing rows will."""

    found: dict[Path, tuple[float | None, str | None]] = field(default_factory=dict)
    missing: dict[Path, dict[str, Any]] = field(default_factory=dict)

    def clear(self) -> None:
        self.found.clear()
        self.missing.clear()


CELLS_READ = CellsRead()


def cached(path: Path, key: dict[str, Any], compute: Callable[[], dict[str, Any]],
           checkpoints: dict[str, str] | None = None, allow_compute: bool = True,
           check: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any] | None:
    """The stored result at ``path`` if it was computed for ``key``, else ``compute()``, stored with provenance
    and a digest (or None without computing, if ``allow_compute`` is False). A stored cell that fails to parse,
    whose digest does not match, or that ``check`` (the cell's shape and ranges) refuses, is recomputed by a
    computing build and raises ``CellError`` otherwise."""
    path = Path(path)
    if path.exists():
        try:
            old = read_cell(path)
            if old.get("key") == key:
                if check is not None:
                    try:
                        check(old)
                    except (ValueError, KeyError, TypeError) as err:
                        raise CellError(f"cached cell {path} is out of shape ({err}): {_fix(path)}") from None
                prov = old.get("provenance") if isinstance(old.get("provenance"), dict) else {}
                CELLS_READ.found[path] = (prov.get("cpu_seconds"), prov.get("cpu"))
                return old
        except CellError as err:
            if not allow_compute:
                raise
            print(f"{err}; recomputing it", flush=True)
    if not allow_compute:
        CELLS_READ.missing[path] = key
        return None
    start, cpu0 = time.perf_counter(), time.process_time()
    body = compute()
    # what the cell cost on this CPU: wall seconds (a paused or crowded process counts its waits too) and this
    # process's CPU seconds (every thread's, waits not counted)
    cost = {"seconds": round(time.perf_counter() - start, 1), "cpu_seconds": round(time.process_time() - cpu0, 1)}
    record = {"key": key, "provenance": {**provenance(key, checkpoints), **cost}, **body}
    if check is not None:
        check(record)
    write_cell(path, record)
    CELLS_READ.found[path] = (cost["cpu_seconds"], record["provenance"].get("cpu"))
    return {**record, "digest": cell_digest(record)}


def seal_cells(root: Path) -> list[Path]:
    """Give every cell under ``root`` without a digest its digest (cells written before digests existed), leaving
    its content as it is; returns the cells it sealed. A cell that does not parse is left alone (and reported)."""
    sealed = []
    for path in sorted(Path(root).rglob("*.json")):
        try:
            record = json.loads(path.read_text())
        except json.JSONDecodeError:
            print(f"seal: {path} is not valid JSON, left as it is")
            continue
        if isinstance(record, dict) and "key" in record and "digest" not in record:
            write_cell(path, record)
            sealed.append(path)
    return sealed


def write_table(df: pd.DataFrame, name: str, parameters: dict[str, Any], checkpoints: dict[str, str],
                results_dir: Path = RESULTS_DIR) -> Path:
    """A table as ``<name>.csv`` with ``<name>.json`` beside it holding its provenance."""
    out, text = Path(results_dir) / f"{name}.csv", df.to_csv(index=False)
    if out.exists() and out.with_suffix(".json").exists() and out.read_text() == text:
        try:
            old = json.loads(out.with_suffix(".json").read_text())
        except json.JSONDecodeError:
            old = {}
        # the same numbers from the same inputs: the provenance of the table stays that of its first computation,
        # so a build that only renders leaves the tracked files as they were
        if old.get("parameters") == json.loads(json.dumps(parameters)) and old.get("checkpoints") == (checkpoints or {}):
            return out
    write_atomic(out, text)
    write_atomic(out.with_suffix(".json"), json.dumps(provenance(parameters, checkpoints), indent=1, sort_keys=True) + "\n")
    return out


def save_figure(fig, name: str, results_dir: Path = RESULTS_DIR, show: bool = True) -> list[Path]:
    """A matplotlib figure as PNG and SVG under ``results_dir``, the same bytes for the same figure; in a notebook
    (``show``) the saved PNG is also shown on the page, where the text around it speaks of it (figures are drawn
    with matplotlib's Agg backend, which shows nothing by itself)."""
    import matplotlib.pyplot as plt

    paths = []
    for ext in ("png", "svg"):
        path = Path(results_dir) / f"{name}.{ext}"
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.stem}.tmp.{ext}")
        # no date and fixed ids in the SVG, so an unchanged figure is unchanged bytes (nothing new for git)
        with plt.rc_context({"svg.hashsalt": name}):
            fig.savefig(tmp, dpi=110, bbox_inches="tight", metadata={"Date": None} if ext == "svg" else None)
        tmp.replace(path)
        paths.append(path)
    if show and _in_notebook():
        from IPython.display import Image, display

        display(Image(filename=str(paths[0])))
    plt.close(fig)  # shown once: an open figure would be drawn again by a notebook's inline backend at the cell's end
    return paths


def _in_notebook() -> bool:
    """Whether this runs in a Jupyter kernel (papermill's included), not a plain Python process."""
    try:
        from IPython import get_ipython
    except ImportError:
        return False
    shell = get_ipython()
    return shell is not None and "IPKernelApp" in getattr(shell, "config", {})


def provenance_note(checkpoints: dict[str, str]) -> str:
    """The last line of every page: the checkpoints it was computed from, by the first 12 digits of their sha256;
    the full hashes follow in an HTML comment the page does not show, where ``barrel_lib.report.book.page_checkpoints``
    reads them back (so a test can tell a committed page computed from a checkpoint that has changed since).
    Commit, date, CPU and package versions are in each table's JSON beside its CSV: the page names none of
    them, so a page rendered again from the same cells is the same file."""
    short = ", ".join(f"`{k}` (`{v[:12]}`)" for k, v in sorted(checkpoints.items())) or "no checkpoint"
    full = "; ".join(f"`{k}` sha256 `{v}`" for k, v in sorted(checkpoints.items()))
    return (f"<small>Computed from {short}, float32; commit, date, CPU and package versions of each table in its "
            f"JSON beside the CSV in `data/results/`.</small>" + (f"\n<!-- {full} -->" if full else ""))


def page_table(df: pd.DataFrame, columns: list[str]) -> str:
    """Markdown of a page's table: the rows computed (``status`` "ours") in ``columns``, whole numbers shown
    as such, then the rows not computed or not trained yet, with the command that fills them in."""
    has = "status" in df
    ours = df[df.status == Status.OURS] if has else df.iloc[0:0]
    ours = ours[[c for c in columns if c in ours]].copy()
    if "eps" in ours:
        ours["eps"] = ours["eps"].map(eps_label)
    for c in ours.columns:  # counts that pandas made float (NaN rows elsewhere) print as whole numbers
        if ours[c].dtype.kind == "f" and ours[c].notna().all() and (ours[c] % 1 == 0).all() and c in INTEGER_COLUMNS:
            ours[c] = ours[c].astype(int)
    text = ours.to_markdown(index=False, floatfmt=".2f") if len(ours) else "Nothing computed yet."
    todo = df[df.status != Status.OURS] if has else df.iloc[0:0]
    if len(todo):
        cols = [c for c in ("game", "regime", "status", "command") if c in todo]
        text += "\n\nNot yet:\n\n" + todo[cols].drop_duplicates().to_markdown(index=False)
    return text


def reader_table(df: pd.DataFrame, columns: dict[str, Any], csv: str, d: int = 2) -> str:
    """A page's short table for reading: each header (the reader's words, with units) takes a column name, an
    ``(estimate, low, high)`` triple shown as ``x [low, high]``, or a ``(mean, std)`` pair shown as ``m ± s``; a
    missing number shows as a dash, ``regime`` shows as the paper's agent name and ``eps`` as ``eps_label``
    writes it. Rows whose ``status`` is not ours follow under "Not yet" with the command that fills them in.
    The full table is named below it (``csv``, under ``data/results/``); columns of a known kind show as
    ``COLUMN_FORMATS`` says."""
    def num(x: Any) -> str:
        if x is None or (isinstance(x, float) and x != x):
            return "–"
        if isinstance(x, (bool, np.bool_)):
            return "yes" if x else "no"
        if isinstance(x, (int, np.integer)):
            return f"{x:,}"
        return f"{x:,.{d}f}" if isinstance(x, (float, np.floating)) else str(x)

    def cell(row: pd.Series, spec: Any) -> str:
        if isinstance(spec, tuple) and len(spec) == 3:
            est, lo, hi = (row.get(c) for c in spec)
            return "–" if num(est) == "–" else f"{num(est)} [{num(lo)}, {num(hi)}]" if num(lo) != "–" else num(est)
        if isinstance(spec, tuple):
            m, sd = (row.get(c) for c in spec)
            return "–" if num(m) == "–" else f"{num(m)} ± {num(sd)}"
        v = row.get(spec)
        shown = COLUMN_FORMATS[spec](v) if spec in COLUMN_FORMATS else None
        return num(v) if shown is None else shown

    ours = df[df.status == Status.OURS] if "status" in df and len(df) else df
    bar = lambda t: str(t).replace("|", "\\|")  # a | inside a header or cell would end it  # noqa: E731
    out = pd.DataFrame([{bar(h): bar(cell(r, spec)) for h, spec in columns.items()} for _, r in ours.iterrows()],
                       columns=[bar(h) for h in columns])
    # the cells are formatted here (digits, thousands, dashes): tabulate must not parse them back into numbers
    text = (out.to_markdown(index=False, disable_numparse=True) if len(out) else "Nothing computed yet.") + \
        f"\n\nEvery column of the table: `data/results/{csv}`."
    todo = df[~df.index.isin(ours.index)]
    if len(todo):
        keep = [c for c in ("game", "regime", "eps", "reading", "actions", "status", "command") if c in todo]
        # an agent not trained yet has no epsilon of its own (a NaN there is not the clean setting)
        eps = [("" if e != e and st == Status.NOT_TRAINED else eps_label(e)) for e, st in zip(todo["eps"], todo["status"])] \
            if "eps" in keep else None
        todo = todo[keep].assign(**({"eps": eps} if eps is not None else {}))
        text += "\n\nNot yet:\n\n" + todo.drop_duplicates().to_markdown(index=False, disable_numparse=True)
    return text


def eps_label(e: float) -> str:
    """An epsilon as a reader knows it: ``1/255``, ``3/255`` for whole grey levels below 0.02, else ``0.05``;
    "clean" for none."""
    if e is None or e != e:
        return "clean"
    grey = e * 255
    return f"{round(grey)}/255" if e < 0.02 and abs(grey - round(grey)) < 1e-6 else f"{e:g}"


INTEGER_COLUMNS = {"steps", "restarts", "n_states", "n", "n_games", "bin", "truncated", "batch", "baselines"}


def agent_label(regime: Any) -> str | None:
    """A regime as the paper names its agent (``BAM-CNN-Adv.``), or None for anything else."""
    from barrel_lib.core.paper import REGIME_LABELS

    return REGIME_LABELS.get(regime) if isinstance(regime, str) else None


def whole_number(x: Any) -> str | None:
    """A count that pandas made float (NaN rows elsewhere) as the whole number it is, or None if it is not one."""
    return f"{int(x):,}" if isinstance(x, float) and x == x and x % 1 == 0 else None


# how a reader table shows a column of a known kind (None from a format: the plain number or text)
COLUMN_FORMATS: dict[str, Callable[[Any], str | None]] = {
    "regime": agent_label, "best_baseline": agent_label, "eps": eps_label, **dict.fromkeys(INTEGER_COLUMNS, whole_number)}


def _measured(root: Path) -> list[dict[str, Any]]:
    """The cells under ``root`` that record what they took to compute (``provenance.seconds`` and ``cpu_seconds``,
    recorded since the cells carry them), each with its kind (``reward``, ``defense``, ...), game, file stem and
    key."""
    rows = []
    for path in sorted(Path(root).rglob("*.json")):
        try:
            record = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            continue
        prov = record.get("provenance", {}) if isinstance(record, dict) else {}
        if isinstance(prov, dict) and "seconds" in prov:
            rel = path.relative_to(root).parts
            rows.append({"kind": rel[0], "game": rel[1] if len(rel) > 2 else "", "cell": path.stem,
                         "seconds": prov["seconds"], "cpu_seconds": prov.get("cpu_seconds"), "cpu": prov.get("cpu"),
                         "date": prov.get("date"), "key": record.get("key", {})})
    return rows


def cell_costs(root: Path) -> pd.DataFrame:
    """What each cached cell under ``root`` took to compute, where it says: one row per cell with its kind
    (``reward``, ``states``, ...), game, file stem, wall and CPU seconds, CPU and date. The stem without its block
    seed (``-s1010``) names the kind of block."""
    columns = ["kind", "game", "cell", "seconds", "cpu_seconds", "cpu", "date"]
    return pd.DataFrame([{c: r[c] for c in columns} for r in _measured(root)], columns=columns)


def attack_family(key: dict[str, Any]) -> str:
    """What a cell's compute time mostly depends on besides its kind and game: its attack with its iterations,
    restarts and source (``clean``, ``pgd-40``, ``pgd-10``, ``fgsm``, ``pgd-40-transfer``, ...; ``random`` for
    random play), read from the key's setting slug (``decide.Setting.slug``); not its epsilon, reading or agent."""
    if "setting" not in key:
        return "random" if key.get("policy") == "uniform random" else "clean"
    slug = str(key["setting"])
    if slug.startswith("clean"):
        return "clean"
    prefixes = {v: k for k, v in SLUG_PREFIX.items()}
    prefix = max((p for p in prefixes if slug.startswith(p)), key=len, default=slug.split("-")[0])
    family = prefix
    if prefixes.get(prefix) in ITERATIVE:
        steps = re.search(r"-s(\d+)(?=-|$)", slug)
        family += f"-{steps.group(1) if steps else PGD_STEPS}"
    restarts = re.search(r"-r(\d+)(?=-|$)", slug)
    family += f"-r{restarts.group(1)}" if restarts else ""
    return family + ("-transfer" if "-from" in slug else "") + ("-adaptive" if slug.endswith("-adaptive") else "")


def _without_seed(key: dict[str, Any]) -> str:
    return json.dumps({k: v for k, v in key.items() if k != "seed"}, sort_keys=True)


def cost_left(not_found: dict[Path, dict[str, Any]] | None = None) -> pd.DataFrame:
    """What computing the cells ``not_found`` (path -> key; default ``CELLS_READ.missing``, those this process asked for)
    costs at the CPU seconds their cache's measured cells recorded (``_measured``): per kind, game and
    ``attack_family``, the cells missing (``cells``), the measured cells the estimate stands on (``measured``),
    the estimated CPU hours on one thread (NaN where no cell of that kind, game and family records its
    seconds) and the CPUs measured. A missing cell whose key differs from measured ones only in its block seed
    (a later block of the same cell) takes their median CPU seconds; any other the median of its kind, game and
    family (a transfer attack's, while none is measured, that of the same attack crafted on the target itself:
    the same iterations on another agent of the game)."""
    not_found = CELLS_READ.missing if not_found is None else not_found
    measured: dict[Path, pd.DataFrame] = {}
    rows = []
    for path, key in not_found.items():
        root = Path(path).parents[2]  # <results>/cells/<kind>/<game>/<cell>.json
        if root not in measured:
            m = pd.DataFrame(_measured(root), columns=["kind", "game", "key", "cpu_seconds", "cpu"])
            m = m[m.cpu_seconds.notna()]
            measured[root] = m.assign(family=[attack_family(k) for k in m.key], same=[_without_seed(k) for k in m.key])
        m = measured[root]
        kind, game, family = Path(path).parts[-3], Path(path).parts[-2], attack_family(key)
        like = m[(m.kind == kind) & (m.game == game) & (m.family == family)]
        if not len(like) and family.endswith("-transfer"):  # no transfer cell measured yet: the attack crafted on the target
            like = m[(m.kind == kind) & (m.game == game) & (m.family == family.removesuffix("-transfer"))]
        same = like[like.same == _without_seed(key)]
        basis = same if len(same) else like
        rows.append({"kind": kind, "game": game, "attack": family, "cpu_seconds": basis.cpu_seconds.median(),
                     "basis": set(basis.index), "cpus": set(basis.cpu.dropna())})
    columns = ["kind", "game", "attack", "cells", "measured", "cpu_hours", "cpus"]
    if not rows:
        return pd.DataFrame(columns=columns)
    df = pd.DataFrame(rows)
    out = df.groupby(["kind", "game", "attack"], sort=True).agg(
        cells=("cpu_seconds", "size"), cpu_hours=("cpu_seconds", lambda s: s.sum(min_count=len(s)) / 3600),
        measured=("basis", lambda b: len(set().union(*b))), cpus=("cpus", lambda c: ", ".join(sorted(set().union(*c))))
    ).reset_index()
    return out[columns]


def cost_left_note(not_found: dict[Path, dict[str, Any]] | None = None) -> str:
    """The cells missing rows need (``cost_left``) in words: per game, kind and attack how many, and about how
    many CPU hours on one thread at what the measured cells of the same kind, game and attack took; "" if none
    is missing."""
    df = cost_left(not_found)
    if not len(df):
        return ""
    kinds = {"reward": "block{} of 10 games", "defense": "state cell{}", "figure2": "Figure 2 cell{}",
             "attention": "attention cell{}"}
    what = lambda r: kinds.get(r.kind, r.kind + " cell{}").format("" if r.cells == 1 else "s")  # noqa: E731
    parts = [f"{r.game}, {r.cells:,} {what(r)} under {r.attack}: "
             + (f"about {r.cpu_hours:,.1f} CPU hours (from {r.measured:,} measured)" if r.cpu_hours == r.cpu_hours
                else "no cell of that kind measured yet") for r in df.itertuples()]
    known = df[df.cpu_hours.notna()]
    cpus = sorted({c for cs in known.cpus for c in cs.split(", ") if c})
    total = (f"In all about {known.cpu_hours.sum():,.1f} hours of one thread{' on ' + ', '.join(cpus) if cpus else ''}"
             + (f" for the {known.cells.sum():,} cells of a measured kind" if len(known) < len(df) else "")
             + "; a job beside the training queue gets part of a core, so it takes longer in wall time.") if len(known) else ""
    return "**Left to compute**: " + "; ".join(parts) + ". " + total


def cost_note(read: CellsRead | None = None) -> str:
    """A page's closing words on what its numbers cost: how many cells it read (``read``, default ``CELLS_READ``:
    this process's), the CPU hours the ones that recorded it took to compute and on which CPUs, then what its
    missing cells will take (``cost_left_note``) or that none is missing."""
    read = CELLS_READ if read is None else read
    timed = [(s, c) for s, c in read.found.values() if s is not None]
    cpus = sorted({c for _, c in timed if c})
    n = len(read.found)
    took = (f"This page reads {n:,} cached cell{'s' if n != 1 else ''}" + (
        f"; {('it' if n == 1 else 'they') if len(timed) == n else f'the {len(timed):,} that recorded it'} took about "
        f"{sum(s for s, _ in timed) / 3600:,.1f} CPU hours to compute{' on ' + ', '.join(cpus) if cpus else ''}."
        if timed else ", none of which recorded what it took to compute.")) if n else "This page reads no cached cell."
    left = cost_left_note(read.missing)
    return took + " " + (left if left else "Every cell it needs is computed.")


USAGE = ("usage: python -m barrel_lib.analysis.results --seal   (digest every cell under data/results/cells)\n"
         "       python -m barrel_lib.analysis.results --costs  (the seconds each cell took, where it recorded them)")

if __name__ == "__main__":
    import sys

    if sys.argv[1:] == ["--seal"]:
        print(f"sealed {len(seal_cells(RESULTS_DIR / 'cells'))} cells")
    elif sys.argv[1:] == ["--costs"]:
        costs = cell_costs(RESULTS_DIR / "cells")
        print(costs.to_string(index=False) if len(costs) else "no cell records its seconds yet")
    else:
        raise SystemExit(USAGE)
