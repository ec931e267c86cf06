"""Build the report book: execute every notebook with papermill into ``book/pages/``, then Jupyter Book.

``python -m barrel_lib.book`` (what ``make book`` runs). Each page is executed into a temporary file and
moved into place only when it ran through, so a failing notebook leaves its last good page (and its last
good results in ``data/results/``); the build reports the failures and exits non-zero after building the
site from what it has. ``--quick`` executes each notebook once with tiny parameters (a smoke test of the
whole pipeline in a few minutes, into a separate results folder).
"""

from __future__ import annotations

import argparse
import json
import fnmatch
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from barrel_lib.core import registry
from barrel_lib.core.registry import PAPER_STRENGTH_STEPS, Trained
from barrel_lib.training.checkpoints import REPO_ROOT, read_sidecar
from barrel_lib.method.envs import GAMES
from barrel_lib.training.queue import cell_state, cells, committed_state, interim_agents, shipped_snapshots, snapshot_state
from barrel_lib.analysis.results import RESULTS_DIR, write_atomic

NOTEBOOKS_DIR = REPO_ROOT / "notebooks"
BOOK_DIR = REPO_ROOT / "book"
# page name -> (notebook, parameters), and notebook -> the shipped cells it is computed from: both from the
# registry (``barrel_lib.core.registry``), where a new page is one entry
PAGES: dict[str, tuple[str, dict[str, Any]]] = {p.name: (p.notebook, p.params) for p in registry.PAGES}
USES: dict[str, tuple[str, ...]] = {n.name: n.uses for n in registry.NOTEBOOKS.values()}


def page_uses(name: str, games: list[str] | None = None) -> tuple[str, ...]:
    """The ``Game/cell`` patterns of the shipped cells page ``name`` is computed from (``USES``), for the page's
    game, or with ``games`` (a page run on some games only) those games' cells of each ``*/`` pattern."""
    notebook, params = PAGES[name]
    patterns = tuple(pattern.format(game=params.get("game", "*")) for pattern in USES[notebook])
    if games is None:
        return patterns
    return tuple(dict.fromkeys(f"{g}/{p[2:]}" if p.startswith("*/") else p for p in patterns for g in games))


def page_games(page: Path) -> list[str] | None:
    """The games an executed multi-game page was computed for, from papermill's record of its parameters: its
    ``-p games``, or with ``-p quick True`` the quick profile's; None for the notebook's own (every game)."""
    params = json.loads(Path(page).read_text()).get("metadata", {}).get("papermill", {}).get("parameters", {})
    if params.get("games") is not None:
        return list(params["games"])
    if params.get("quick") and page.stem in PAGES:
        return registry.NOTEBOOKS[PAGES[page.stem][0]].quick.get("games")
    return None


def running_page(page: Path) -> Path:
    """Where ``execute`` writes ``page`` while its notebook runs: a dot-file beside it, which ``executed_pages``
    leaves out (a run killed outright leaves it behind; the next run of the page overwrites it)."""
    return page.with_name(f".{page.stem}.running.ipynb")


def executed_pages(pages: Path) -> list[Path]:
    """The executed pages in ``pages``, by name: every ``*.ipynb`` but a page still running (``running_page``)."""
    return sorted(p for p in Path(pages).glob("*.ipynb") if not p.name.startswith("."))


def execute(notebook: str, page: Path, parameters: dict[str, Any]) -> str | None:
    """Execute one notebook into ``page``; None on success, else the error (the old page is kept; so it is when
    the run is interrupted, which then goes on to raise)."""
    import papermill as pm

    page.parent.mkdir(parents=True, exist_ok=True)
    tmp = running_page(page)
    try:
        pm.execute_notebook(str(NOTEBOOKS_DIR / f"{notebook}.ipynb"), str(tmp), parameters=parameters,
                            cwd=str(REPO_ROOT), progress_bar=False, kernel_name="python3")
    except Exception as err:  # papermill raises PapermillExecutionError with the cell's traceback
        tmp.unlink(missing_ok=True)
        return f"{type(err).__name__}: {str(err)[-2000:]}"
    except BaseException:  # Ctrl-C: no half-run page is left beside the last good one
        tmp.unlink(missing_ok=True)
        raise
    for_the_book(tmp, parameters.get("game"))
    tmp.replace(page)
    return None


def for_the_book(path: Path, game: str | None = None) -> None:
    """Tag every code cell ``remove-input`` (the page shows tables, figures and verdicts; the code is the
    notebook's, in ``notebooks/``), drop what cells wrote to stderr (progress bars: a computing run's page then
    reads as a cached one's) and the times of the execution (a page rendered again from the same cells is the
    same file), and name the game in the title of a page executed for one game."""
    import nbformat

    nb = nbformat.read(path, as_version=4)
    titled = game is None
    for meta in [nb.metadata.get("papermill", {})] + [c.metadata.get("papermill", {}) for c in nb.cells]:
        for k in ("start_time", "end_time", "duration"):  # when it ran is not what it shows: a re-render is the same bytes
            meta.pop(k, None)
    pm = nb.metadata.get("papermill", {})
    for k in ("input_path", "output_path"):  # where the clone lies neither: paths relative to the repository
        if pm.get(k) and Path(pm[k]).is_absolute() and Path(pm[k]).is_relative_to(REPO_ROOT):
            pm[k] = Path(pm[k]).relative_to(REPO_ROOT).as_posix()
    for cell in nb.cells:
        cell.metadata.pop("execution", None)
        if "injected-parameters" in cell.metadata.get("tags", []):  # papermill gives it a new random id on every run
            cell["id"] = "injected-parameters"
        if cell.cell_type == "code":
            cell.outputs = [o for o in cell.outputs if not (o.get("output_type") == "stream" and o.get("name") == "stderr")]
            tags = [t for t in cell.metadata.get("tags", []) if t != "hide-input"]
            cell.metadata["tags"] = tags + ["remove-input"] if "remove-input" not in tags else tags
        elif not titled and cell.source.startswith("# "):
            head, _, rest = cell.source.partition("\n")
            cell.source = f"{head}: {game}\n{rest}"
            titled = True
    nbformat.write(nb, path)


SHA_RE = re.compile(r"`([A-Za-z]+/[a-z0-9_-]+)` sha256 `([0-9a-f]{64})`")


def page_checkpoints(page: Path) -> dict[str, str]:
    """The checkpoints (``Game/regime`` -> sha256) an executed page says it was computed from."""
    import nbformat

    found: dict[str, str] = {}
    for cell in nbformat.read(page, as_version=4).cells:
        for out in cell.get("outputs", []):
            found.update(SHA_RE.findall(str(out.get("data", {}).get("text/markdown", ""))))
    return found


def shipped_agents() -> dict[str, str]:
    """Every shipped agent of the queue's cells, ``Game/name`` -> sha256: each finished cell's checkpoint and the
    snapshot agents a run exported on the way (``-at<step>``), in the queue's order."""
    out = {}
    for c in cells():
        for path in (*(c.snapshot_checkpoint(s) for s in c.snapshots), c.checkpoint):
            if path.exists():
                out[f"{c.game}/{path.stem}"] = read_sidecar(path)["sha256"]
    return out


def stale(pages: Path) -> dict[str, list[str]]:
    """Each page (of ``PAGES``) that is out of date, with why: computed from a checkpoint that has changed since,
    or without a shipped agent it uses (``page_uses``), such as one the queue has just exported."""
    shipped = shipped_agents()
    out: dict[str, list[str]] = {}
    for page in executed_pages(pages):
        if page.stem not in PAGES:
            continue
        used = page_checkpoints(page)
        why = [f"computed from {key} {sha[:12]}, shipped is {str(shipped.get(key))[:12]}"
               for key, sha in used.items() if shipped.get(key) != sha]
        why += [f"does not include shipped {key} yet" for key in shipped
                if key not in used and any(fnmatch.fnmatchcase(key, p) for p in page_uses(page.stem, page_games(page)))]
        if why:
            out[page.stem] = why
    return out


def stale_pages(pages: Path) -> list[str]:
    """``stale`` as lines: ``page: why``."""
    return [f"{name}: {why}" for name, whys in stale(pages).items() for why in whys]


def missing_agents(pages: Path) -> list[str]:
    """Shipped agents that no executed page includes yet (the book is older than the agent)."""
    used = set()
    for page in executed_pages(pages):
        used |= set(page_checkpoints(page))
    return [key for key in shipped_agents() if key not in used]


def page_title(pages: Path, name: str) -> str:
    """The title of an executed page (its first Markdown heading), or its name if it has none yet."""
    import nbformat

    path = Path(pages) / f"{name}.ipynb"
    if path.exists():
        for cell in nbformat.read(path, as_version=4).cells:
            if cell.cell_type == "markdown" and cell.source.startswith("# "):
                return cell.source.partition("\n")[0][2:].strip()
    return name


def page_file(pages: Path, name: str) -> str:
    """The file a link to page ``name`` points at: its executed notebook, or the placeholder a build writes for a
    page it did not execute (a quick build executes each notebook once)."""
    return f"{name}.ipynb" if (Path(pages) / f"{name}.ipynb").exists() or name not in PAGES else f"{name}.md"


def claim_number(x: float) -> str:
    """A number of the claims table as a reader compares it with the paper's: a whole number exactly, with thousands
    separators (a parameter count: 1,993, not 1.99e+03), a large one rounded to a whole number, anything else to
    three significant digits."""
    if float(x).is_integer() or abs(x) >= 1000:
        return f"{round(x):,}"
    return f"{x:.3g}"


def claims_page(path: Path, results_dir: Path) -> Path:
    """The claims, grouped as the paper makes them, each marked from our numbers; the findings beyond the paper
    on a page of their own (``findings.md`` beside it); the shipped agents the built pages do not include."""
    from barrel_lib.report.answer import SECTIONS, section_of
    from barrel_lib.report.findings import beyond_findings
    from barrel_lib.report.verdicts import agents_line, claims, tally

    df = claims(results_dir)
    counts = tally(df)
    # the verdicts at the paper-strength budget, where the pages judge it (Tables 1-3): a column beside the 2M one
    strength = Trained(PAPER_STRENGTH_STEPS)
    at = claims(results_dir, strength)
    at_column = f"at {strength.steps / 1e6:g}M steps"
    verdict_at = dict(zip(at.claim, at.verdict)) if len(at) else {}
    df = df.assign(**{at_column: [verdict_at.get(c, "(2M only)") for c in df.claim]}) if len(df) else df
    titles = {p: page_title(path.parent, p) for p in set(df.page)} if len(df) else {}
    shown = df.assign(page=df.page.map(lambda p: f"[{titles[p]}]({page_file(path.parent, p)})"),
                      ours=[("" if o != o else f"{claim_number(o)} [{claim_number(lo)}, {claim_number(hi)}]" if lo == lo
                             else claim_number(o)) for o, lo, hi in zip(df.ours, df.ci_low, df.ci_high)] if len(df) else [],
                      paper=[("" if p != p else claim_number(p)) for p in df.paper] if len(df) else [],
                      section=[section_of(c) for c in df.claim] if len(df) else [])
    lines = ["# The paper's claims, checked", "",
             "Each claim is a quantity with a direction (a difference, a ratio, a rate against its no-recovery "
             "baseline), computed with its own 95% interval (bootstrap over evaluation games). **Reproduced**: the "
             "interval lies on the claimed side; **contradicted**: it lies on the other side (for a claim of no cost: "
             "the cost's interval excludes 0); **inconclusive**: it spans both. Beside it, whether the paper's own number "
             "lies in our interval. Bars that are ours, not the paper's, are declared on [the readings page](../readings.md). "
             "Controls (argmax play, BAM-CNN's maps) are shown and not counted. Generated at build time from the results "
             "folder; what the tests beyond the paper found is on [its own page](findings.md).", "", agents_line(results_dir), "",
             "Tally of the paper's claims, each counted once: " + (", ".join(f"**{k}** {v}" for k, v in counts.items()) or "none") + ".",
             "", f"The column *{at_column}* judges the claims of Tables 1-3 by the same rules on the agents trained "
             f"{strength.steps:,} steps (the RL Zoo's budget; their pages show them beside the 2M agents); the other "
             "claims stand on the 2M agents only. Its tally: " + (", ".join(f"**{k}** {v}" for k, v in tally(at).items()) or "none") + "."]
    order = [s for s, _ in SECTIONS] + sorted(set(shown.section) - {s for s, _ in SECTIONS}) if len(df) else []
    heading = dict(SECTIONS)
    for section in order:
        part = shown[shown.section == section]
        if len(part):
            lines += ["", f"## {heading.get(section, section)}", "",
                      part[["claim", "verdict", at_column, "ours", "paper", "paper_in_interval", "counted", "page", "evidence"]]
                      .rename(columns={"ours": "ours [95% interval]", "paper_in_interval": "paper's number in our interval"})
                      .to_markdown(index=False, disable_numparse=True)]  # the numbers as written here
    missing = missing_agents(path.parent)
    lines += ["", "Shipped agents this build's pages do not include yet: " + (", ".join(missing) if missing else "none") + "."]
    extra = beyond_findings(results_dir)
    findings = ["# Beyond the paper: what the extra tests found", "",
                "Questions the paper leaves open (its discussion names the adaptive attack); each row is a measured "
                "number with its 95% interval, not a verdict on a claim of the paper. Generated at build time from the "
                "results folder.", ""]
    findings += [extra.assign(page=extra.page.map(lambda p: f"[{page_title(path.parent, p)}]({page_file(path.parent, p)})")).to_markdown(index=False)
                 if len(extra) else "No chapter beyond the paper has been computed yet."]
    write_atomic(path.with_name("findings.md"), "\n".join(findings) + "\n")
    return write_atomic(path, "\n".join(lines) + "\n")


def status_page(path: Path) -> Path:
    """The training status as a Markdown page, from the queue (computed at build time)."""
    lines = ["# Training status", "", "Every cell of the training queue, in its order (`python -m barrel_lib.train --status` "
             "prints the same): the paper's twelve agents at 2M steps first, then the experiments and the "
             "paper-strength cells; a run that keeps snapshots lists each one it has exported below its own row. "
             "A page whose agent is not trained shows a row saying so.", "",
             "| game | regime | state | steps | last run | precision | evaluation (sampled) |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for cfg in cells():
        state, steps, s = committed_state(cfg, cell_state(cfg))
        rate = f"{s.steps_per_s} steps/s on {s.cpu}" if s.steps_per_s else ""
        ev = f"{s.evaluation:.1f}" if s.done else ""
        lines.append(f"| {cfg.game} | {cfg.name} | {state} | {steps:,} | {rate} | {s.precision or ''} | {ev} |")
        for step, meta in shipped_snapshots(cfg):
            lines.append(f"| {cfg.game} | {cfg.snapshot_checkpoint(step).stem} | {snapshot_state(cfg, step)} | "
                         f"{meta['timesteps']:,} |  | {meta.get('precision', 'float32')} | {meta['evaluation']['mean']:.1f} |")
    lines += [""] + [f"- {line}" for line in interim_agents()]
    left = [c for c in cells() if not cell_state(c).done]
    lines += ["", f"{len(left)} of {len(cells())} cells are not done yet: `make train` trains them in this order "
              "(resumable; one queue at a time)." if left else "Every cell of the queue is done."]
    return write_atomic(path, "\n".join(lines) + "\n")


def record_time(results_dir: Path, page: str, seconds: float, mode: str) -> None:
    """Keep the last execution time of each page (and how it ran, on which CPU) in ``build_times.csv``, a local
    file that git ignores (every build changes it; the per-notebook timings of docs/lab-notes.md came from
    there). A full-mode time covers whatever the cache lacked."""
    import datetime as dt

    import pandas as pd

    from barrel_lib.core.provenance import cpu_name

    path = Path(results_dir) / "build_times.csv"
    old = pd.read_csv(path) if path.exists() else pd.DataFrame(columns=["page", "mode"])
    row = {"page": page, "mode": mode, "seconds": round(seconds, 1), "cpu": cpu_name(),
           "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")}
    keep = old[~((old["page"] == page) & (old["mode"] == mode))]
    write_atomic(path, pd.concat([keep, pd.DataFrame([row])], ignore_index=True).sort_values(["page", "mode"]).to_csv(index=False))


CACHED_ONLY = tuple(n.name for n in registry.NOTEBOOKS.values() if n.cached_only)  # notebooks with a cached_only parameter


class CommittedBook(ValueError):
    """A build that is not the book's own (quick, or into another results folder) was pointed at ``book/``."""


def scratch_book(book_dir: Path = BOOK_DIR) -> Path:
    """A temporary copy of the book's skeleton (``_config.yml``, ``_toc.yml``, the Markdown chapters; no pages, no
    site), for a build whose pages must not replace the committed ones."""
    root = Path(tempfile.mkdtemp(prefix="barrel-book-"))
    for item in Path(book_dir).iterdir():
        if item.is_file():
            shutil.copy2(item, root / item.name)
    return root


def check_book_dir(book_dir: Path, quick: bool, results_dir: Path | None) -> None:
    """The committed book (``book/``) is written only by a build over ``data/results``, full or cached: a quick
    build, or one into another results folder, is refused there (its pages would replace the committed ones)."""
    if Path(book_dir).resolve() != BOOK_DIR.resolve():
        return
    other = results_dir is not None and Path(results_dir).resolve() != RESULTS_DIR.resolve()
    if quick or other:
        why = "--quick pages come from tiny runs" if quick else f"its pages would come from {results_dir}, not data/results"
        raise CommittedBook(f"book: not writing into the committed book {BOOK_DIR}: {why}. Leave --book-dir out (the "
                            "build then writes a temporary copy of the book) or give a folder of your own")


def build(quick: bool = False, results_dir: Path | None = None, book_dir: Path = BOOK_DIR,
          only: list[str] | None = None, html: bool = True, cached_only: bool = False, all_games: bool = False,
          compute: tuple[str, ...] = ()) -> list[str]:
    """Execute the pages (all, or ``only``) and build the site; returns the failures. A quick build, or one into
    another results folder, never writes into the committed book (``check_book_dir``); a quick build without
    ``only`` executes each notebook once (``registry.quick_pages``: a per-game notebook on one game), or every page
    with ``all_games``. A pending page (``registry.PENDING``) renders from its cached cells unless it is in
    ``compute`` (the pages named with ``--only``) or the build is quick."""
    book_dir = Path(book_dir)
    check_book_dir(book_dir, quick, results_dir)
    pages = book_dir / "pages"
    failures = []
    if quick and not only and not all_games:
        only = list(registry.quick_pages())
        print(f"book: a quick build executes {len(only)} of {len(PAGES)} pages, each notebook once (per-game notebooks on "
              f"{', '.join(f'{n} {g}' for n, g in registry.QUICK_GAME.items())}; --all-games executes every page)", flush=True)
    for name, (notebook, params) in PAGES.items():
        if only and name not in only:
            continue
        pending = name in registry.PENDING and name not in compute and not quick
        p = {**params, **({"quick": True} if quick else {}),
             **({"cached_only": True} if (cached_only or pending) and notebook in CACHED_ONLY else {})}
        if results_dir is not None:
            p["results_dir"] = str(results_dir)
        print(f"book: executing {name} ({notebook}, {p or 'defaults'})", flush=True)
        started = time.perf_counter()
        err = execute(notebook, pages / f"{name}.ipynb", p)
        record_time(Path(results_dir) if results_dir is not None else RESULTS_DIR, name, time.perf_counter() - started,
                    "failed" if err else ("cached-only" if p.get("cached_only") else "quick" if quick else "full"))
        if err:
            kept = "kept its last good page" if (pages / f"{name}.ipynb").exists() else "no page yet"
            lines = [l for l in err.splitlines() if l.strip()]
            culprit = next((l for l in reversed(lines) if "Error" in l), lines[-1] if lines else "")
            failures.append(f"{name}: {culprit.strip()} ({kept})")
            print(f"book: {name} FAILED ({kept}):\n{err}", file=sys.stderr, flush=True)
    status_page(pages / "status.md")
    claims_page(pages / "claims.md", Path(results_dir) if results_dir is not None else RESULTS_DIR)
    if (book_dir / "intro.md").exists():  # the first screen: the conclusion and the verdict figure, from the claims
        from barrel_lib.report.answer import write_intro

        write_intro(book_dir / "intro.md", Path(results_dir) if results_dir is not None else RESULTS_DIR, pages)
    for name in PAGES:  # a page that never ran still needs a file for the table of contents
        if (pages / f"{name}.ipynb").exists():
            (pages / f"{name}.md").unlink(missing_ok=True)
        else:
            write_atomic(pages / f"{name}.md", f"# {name}\n\nThis page has not been built yet: "
                         f"`python -m barrel_lib.book --only {name}`.\n")
    write_atomic(book_dir / "_toc.yml", registry.toc_yaml())  # the table of contents and the intro's commands: from the registry
    if (book_dir / "intro.md").exists():
        write_commands(book_dir / "intro.md")
    for page in executed_pages(pages):  # pages executed before a change of tags read as today's
        for_the_book(page)
    if html:
        jb = Path(sys.executable).with_name("jupyter-book")
        out = subprocess.run([str(jb), "build", "-W", "-n", "--keep-going", str(book_dir)], capture_output=True, text=True)
        print(out.stdout[-1500:], flush=True)
        if out.returncode != 0:
            failures.append(f"jupyter-book build: exit {out.returncode}: {out.stderr[-1500:]}")
    return failures


COMMANDS = ("<!-- commands: generated from barrel_lib.core.registry, do not edit -->", "<!-- commands: end -->")


def write_commands(intro: Path) -> Path:
    """Replace the intro's table of commands (between the ``COMMANDS`` markers) by the registry's."""
    text = Path(intro).read_text()
    if COMMANDS[0] not in text:
        return Path(intro)
    head, rest = text.split(COMMANDS[0], 1)
    return write_atomic(Path(intro), f"{head}{COMMANDS[0]}\n{registry.commands_table()}\n{COMMANDS[1]}{rest.split(COMMANDS[1], 1)[1]}")


def pages_for(game: str) -> list[str]:
    """The pages that show ``game``: its per-game pages and every page whose notebook covers all games."""
    return [name for name, (_, params) in PAGES.items() if params.get("game", game) == game]


def main(argv: list[str] | None = None) -> Path:
    """The command line; returns the book folder it wrote (a temporary one for ``--quick``)."""
    parser = argparse.ArgumentParser(description="Execute the notebooks and build the report book.")
    parser.add_argument("--quick", action="store_true", help="tiny parameters (smoke test of the whole pipeline; each "
                        "notebook once, a per-game one on one game)")
    parser.add_argument("--all-games", action="store_true", help="with --quick: execute every page, every game")
    parser.add_argument("--results-dir", type=Path, default=None, help=f"where results go (default {RESULTS_DIR})")
    parser.add_argument("--book-dir", type=Path, default=None, help=f"where the pages and site go (default {BOOK_DIR}; "
                        "with --quick or another --results-dir, a temporary copy of it)")
    parser.add_argument("--only", nargs="*", choices=list(PAGES), help="execute only these pages")
    parser.add_argument("--game", choices=list(GAMES), help="execute only the pages that show this game (its own "
                        "pages and every page over all games): what a newly shipped agent of that game changes")
    parser.add_argument("--stale", action="store_true", help="execute only the pages that are out of date: computed "
                        "from a checkpoint that changed, or without a shipped agent they use (what a newly shipped "
                        "agent changes, and nothing else)")
    parser.add_argument("--no-html", action="store_true", help="execute the pages but do not build the site")
    parser.add_argument("--cached-only", action="store_true",
                        help="render only the cells data/results holds (rows say which are missing); no PGD games")
    a = parser.parse_args(argv)
    if sum(map(bool, (a.only, a.game, a.stale))) > 1:
        raise SystemExit("book: give one of --only, --game and --stale")
    if a.game is not None:
        a.only = pages_for(a.game)
    if a.quick and a.results_dir is None:
        a.results_dir = Path(tempfile.mkdtemp(prefix="barrel-quick-"))  # data/results keeps the real ones
    if a.book_dir is None:
        try:
            check_book_dir(BOOK_DIR, a.quick, a.results_dir)
            a.book_dir = BOOK_DIR
        except CommittedBook:
            a.book_dir = scratch_book()
            print(f"book: writing this build's pages to {a.book_dir} (the committed book keeps its own)", flush=True)
    try:
        check_book_dir(a.book_dir, a.quick, a.results_dir)
    except CommittedBook as err:
        raise SystemExit(str(err)) from None
    if a.stale:
        out_of_date = stale(a.book_dir / "pages")
        for name, whys in out_of_date.items():
            print(f"book: {name} is stale: {'; '.join(whys)}", flush=True)
        if not out_of_date:
            print("book: no page is stale", flush=True)
            return a.book_dir
        a.only = list(out_of_date)
    if a.all_games and not a.quick:
        raise SystemExit("book: --all-games goes with --quick (a full build executes every page anyway)")
    named = tuple(a.only or ()) if not (a.game or a.stale) else ()  # pending pages named with --only are computed
    failures = build(a.quick, a.results_dir, a.book_dir, a.only, not a.no_html, a.cached_only, a.all_games, named)
    if failures:
        raise SystemExit("book: these pages failed:\n" + "\n".join(failures))
    pages = a.book_dir / "pages"
    print(f"book: executed pages in {pages}" if a.no_html else f"book: built {a.book_dir / '_build' / 'html' / 'index.html'}")
    return a.book_dir


if __name__ == "__main__":
    main()
