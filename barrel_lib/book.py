"""Build the report book: execute every notebook with papermill into ``book/pages/``, then Jupyter Book.

``python -m barrel_lib.book`` (what ``make book`` runs). Each page is executed into a temporary file and
moved into place only when it ran through, so a failing notebook leaves its last good page (and its last
good results in ``data/results/``); the build reports the failures and exits non-zero after building the
site from what it has. ``--quick`` executes every notebook with tiny parameters (a smoke test of the
whole pipeline in a few minutes, into a separate results folder).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

from barrel_lib.checkpoints import REPO_ROOT
from barrel_lib.envs import GAMES
from barrel_lib.queue import cells, cell_state
from barrel_lib.results import RESULTS_DIR, write_atomic

NOTEBOOKS_DIR = REPO_ROOT / "notebooks"
BOOK_DIR = REPO_ROOT / "book"
# page name -> (notebook, parameters); the defense table is one page per game
PAGES: dict[str, tuple[str, dict[str, Any]]] = {
    "architecture": ("architecture", {}),
    "training_curves": ("training_curves", {}),
    "reward_table": ("reward_table", {}),
    **{f"defense_{g}": ("defense_table", {"game": g}) for g in GAMES},
    "summary_table": ("summary_table", {}),
    "qualitative": ("qualitative", {}),
    "attention": ("attention", {}),
}
QUICK = {  # tiny parameters per notebook: every code path, minutes not hours
    "reward_table": {"episodes": 2, "actions": ["sampled"], "max_steps": 200, "attacked_max_steps": 50, "pgd_steps": 2},
    "defense_table": {"episodes": 1, "max_states": 16, "pgd_steps": 2},
    "summary_table": {"episodes": 2, "max_steps": 50, "pgd_steps": 2},
    "qualitative": {"n_states": 2},
    "attention": {"episodes": 1, "max_states": 16},
}


def execute(notebook: str, page: Path, parameters: dict[str, Any]) -> str | None:
    """Execute one notebook into ``page``; None on success, else the error (the old page is kept)."""
    import papermill as pm

    page.parent.mkdir(parents=True, exist_ok=True)
    tmp = page.with_name(f".{page.stem}.running.ipynb")
    try:
        pm.execute_notebook(str(NOTEBOOKS_DIR / f"{notebook}.ipynb"), str(tmp), parameters=parameters,
                            cwd=str(REPO_ROOT), progress_bar=False, kernel_name="python3")
    except Exception as err:  # papermill raises PapermillExecutionError with the cell's traceback
        tmp.unlink(missing_ok=True)
        return f"{type(err).__name__}: {str(err)[-2000:]}"
    for_the_book(tmp, parameters.get("game"))
    tmp.replace(page)
    return None


def for_the_book(path: Path, game: str | None = None) -> None:
    """Tag every code cell ``hide-input`` (the page shows tables, figures and verdicts, code on a click) and
    name the game in the title of a page executed for one game."""
    import nbformat

    nb = nbformat.read(path, as_version=4)
    titled = game is None
    for cell in nb.cells:
        if cell.cell_type == "code":
            tags = cell.metadata.setdefault("tags", [])
            if "hide-input" not in tags:
                tags.append("hide-input")
        elif not titled and cell.source.startswith("# "):
            head, _, rest = cell.source.partition("\n")
            cell.source = f"{head}: {game}\n{rest}"
            titled = True
    nbformat.write(nb, path)


def status_page(path: Path) -> Path:
    """The training status as a Markdown page, from the queue (computed at build time)."""
    lines = ["# Training status", "", "The twelve agents of the paper's grid, in the training queue's order "
             "(`python -m barrel_lib.train --status` prints the same). A page whose agent is not trained shows a "
             "row saying so.", "", "| game | regime | state | steps | last run | precision | evaluation (sampled) |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for cfg in cells():
        s = cell_state(cfg)
        rate = f"{s['steps_per_s']} steps/s on {s.get('cpu')}" if s.get("steps_per_s") else ""
        ev = f"{s['evaluation']:.1f}" if s["state"] == "done" else ""
        lines.append(f"| {cfg.game} | {cfg.regime} | {s['state']} | {s['steps']:,} | {rate} | {s.get('precision', '')} | {ev} |")
    lines += ["", "Train the rest with `make train` (resumable; one queue at a time)."]
    return write_atomic(path, "\n".join(lines) + "\n")


def build(quick: bool = False, results_dir: Path | None = None, book_dir: Path = BOOK_DIR,
          only: list[str] | None = None, html: bool = True) -> list[str]:
    """Execute the pages (all, or ``only``) and build the site; returns the failures."""
    book_dir = Path(book_dir)
    pages = book_dir / "pages"
    failures = []
    for name, (notebook, params) in PAGES.items():
        if only and name not in only:
            continue
        p = {**params, **(QUICK.get(notebook, {}) if quick else {})}
        if results_dir is not None:
            p["results_dir"] = str(results_dir)
        print(f"book: executing {name} ({notebook}, {p or 'defaults'})", flush=True)
        err = execute(notebook, pages / f"{name}.ipynb", p)
        if err:
            kept = "kept its last good page" if (pages / f"{name}.ipynb").exists() else "no page yet"
            lines = [l for l in err.splitlines() if l.strip()]
            culprit = next((l for l in reversed(lines) if "Error" in l), lines[-1] if lines else "")
            failures.append(f"{name}: {culprit.strip()} ({kept})")
            print(f"book: {name} FAILED ({kept}):\n{err}", file=sys.stderr, flush=True)
    status_page(pages / "status.md")
    for name in PAGES:  # a page that never ran still needs a file for the table of contents
        if (pages / f"{name}.ipynb").exists():
            (pages / f"{name}.md").unlink(missing_ok=True)
        else:
            write_atomic(pages / f"{name}.md", f"# {name}\n\nThis page has not been built yet: "
                         f"`python -m barrel_lib.book --only {name}`.\n")
    if html:
        jb = Path(sys.executable).with_name("jupyter-book")
        out = subprocess.run([str(jb), "build", "-W", "-n", "--keep-going", str(book_dir)], capture_output=True, text=True)
        print(out.stdout[-1500:], flush=True)
        if out.returncode != 0:
            failures.append(f"jupyter-book build: exit {out.returncode}: {out.stderr[-1500:]}")
    return failures


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Execute the notebooks and build the report book.")
    parser.add_argument("--quick", action="store_true", help="tiny parameters (smoke test of the whole pipeline)")
    parser.add_argument("--results-dir", type=Path, default=None, help=f"where results go (default {RESULTS_DIR})")
    parser.add_argument("--book-dir", type=Path, default=BOOK_DIR)
    parser.add_argument("--only", nargs="*", choices=list(PAGES), help="execute only these pages")
    parser.add_argument("--no-html", action="store_true", help="execute the pages but do not build the site")
    a = parser.parse_args(argv)
    if a.quick and a.results_dir is None:
        raise SystemExit("book: --quick writes tiny-parameter results; give --results-dir so data/results keeps the real ones")
    failures = build(a.quick, a.results_dir, a.book_dir, a.only, not a.no_html)
    if failures:
        raise SystemExit("book: these pages failed:\n" + "\n".join(failures))
    print(f"book: built {a.book_dir / '_build' / 'html' / 'index.html'}")


if __name__ == "__main__":
    main()
