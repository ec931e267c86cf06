"""Where the book's numbers are kept: ``data/results/``, every file with its provenance.

A result is computed once per *key* (the checkpoint's sha256 and every parameter that changes it) and
stored as JSON; a notebook run finds it and reuses it, or computes it when the key differs (a retrained
agent, other parameters). Files are written atomically and only after their computation succeeded, so a
failed or killed run leaves the last good result in place.
"""

from __future__ import annotations

import datetime as dt
import json
import os
from pathlib import Path
from typing import Any, Callable

import pandas as pd

from barrel_lib.checkpoints import REPO_ROOT, git_commit, package_versions
from barrel_lib.precision import cpu_name

RESULTS_DIR = Path(os.environ.get("BARREL_RESULTS_DIR", REPO_ROOT / "data" / "results"))


def provenance(parameters: dict[str, Any], checkpoints: dict[str, str] | None = None) -> dict[str, Any]:
    """Who computed a result from what: parameters, checkpoint sha256s, packages, commit, date, CPU."""
    return {"parameters": parameters, "checkpoints": checkpoints or {}, "package_versions": package_versions(),
            "git_commit": git_commit(), "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
            "cpu": cpu_name(), "precision": "float32"}


def write_atomic(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file, so a reader never sees half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path


def cached(path: Path, key: dict[str, Any], compute: Callable[[], dict[str, Any]],
           checkpoints: dict[str, str] | None = None, allow_compute: bool = True) -> dict[str, Any] | None:
    """The stored result at ``path`` if it was computed for ``key``, else ``compute()``, stored with provenance
    (or None without computing, if ``allow_compute`` is False)."""
    path = Path(path)
    if path.exists():
        old = json.loads(path.read_text())
        if old.get("key") == key:
            return old
    if not allow_compute:
        return None
    record = {"key": key, "provenance": provenance(key, checkpoints), **compute()}
    write_atomic(path, json.dumps(record, indent=1, sort_keys=True) + "\n")
    return record


def write_table(df: pd.DataFrame, name: str, parameters: dict[str, Any], checkpoints: dict[str, str],
                results_dir: Path = RESULTS_DIR) -> Path:
    """A table as ``<name>.csv`` with ``<name>.json`` beside it holding its provenance."""
    out = write_atomic(Path(results_dir) / f"{name}.csv", df.to_csv(index=False))
    write_atomic(out.with_suffix(".json"), json.dumps(provenance(parameters, checkpoints), indent=1, sort_keys=True) + "\n")
    return out


def save_figure(fig, name: str, results_dir: Path = RESULTS_DIR) -> list[Path]:
    """A matplotlib figure as PNG and SVG under ``results_dir``, the same bytes for the same figure."""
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
    return paths


def provenance_note(checkpoints: dict[str, str]) -> str:
    """The last line of every page: which checkpoints (sha256), commit, date and CPU computed it.

    ``barrel_lib.book.page_checkpoints`` reads the checkpoints back from an executed page, so a test can
    tell a committed page computed from a checkpoint that has changed since.
    """
    p = provenance({}, checkpoints)
    ck = "; ".join(f"`{k}` sha256 `{v}`" for k, v in sorted(checkpoints.items())) or "no checkpoint"
    return (f"**Computed from:** {ck}. Commit `{p['git_commit'][:12]}`, {p['date']}, {p['cpu']}, float32. "
            "Results with full provenance in `data/results/`.")


def page_table(df: pd.DataFrame, columns: list[str]) -> str:
    """Markdown of a page's table: the rows computed (``status`` "ours") in ``columns``, whole numbers shown
    as such, then the rows not computed or not trained yet, with the command that fills them in."""
    has = "status" in df
    ours = df[df.status == "ours"] if has else df.iloc[0:0]
    ours = ours[[c for c in columns if c in ours]].copy()
    if "eps" in ours:
        ours["eps"] = ours["eps"].map(eps_label)
    for c in ours.columns:  # counts that pandas made float (NaN rows elsewhere) print as whole numbers
        if ours[c].dtype.kind == "f" and ours[c].notna().all() and (ours[c] % 1 == 0).all() and c in INTEGER_COLUMNS:
            ours[c] = ours[c].astype(int)
    text = ours.to_markdown(index=False, floatfmt=".2f") if len(ours) else "Nothing computed yet."
    todo = df[df.status != "ours"] if has else df.iloc[0:0]
    if len(todo):
        cols = [c for c in ("game", "regime", "status", "command") if c in todo]
        text += "\n\nNot yet:\n\n" + todo[cols].drop_duplicates().to_markdown(index=False)
    return text


def eps_label(e: float) -> str:
    """An epsilon as a reader knows it: ``1/255``, ``3/255`` for whole grey levels below 0.02, else ``0.05``;
    "clean" for none."""
    if e is None or e != e:
        return "clean"
    grey = e * 255
    return f"{round(grey)}/255" if e < 0.02 and abs(grey - round(grey)) < 1e-6 else f"{e:g}"


INTEGER_COLUMNS = {"steps", "restarts", "n_states", "n", "n_games", "bin", "truncated", "batch"}
