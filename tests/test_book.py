"""The book: every notebook executes (tiny parameters), the site builds, and each page says what it should."""

import json
import re
import shutil
import subprocess
from fnmatch import fnmatchcase
from html import unescape
from pathlib import Path

import pytest

from barrel_lib.core import registry
from barrel_lib.report import book
from barrel_lib.training.checkpoints import REGIMES, REPO_ROOT, train_command
from barrel_lib.method.envs import GAMES
from barrel_lib.analysis.tables import shipped

# What the pages must say about missing agents follows what is shipped when the test runs: the training
# queue ships agents between commits, so no assertion names a cell as "not trained" by hand.
UNSHIPPED = [(g, r) for g in GAMES for r in REGIMES if not shipped(g, r)]


def names(page: str, game: str, regime: str) -> bool:
    """Whether a page gives the command that trains this cell (not a longer command it begins, as ``--adv``'s)."""
    return re.search(re.escape(train_command(game, regime)) + r"(?! --)", page) is not None


def text(path):
    return unescape(re.sub(r"<[^>]+>", " ", path.read_text()))


def tree_state() -> tuple[str, dict[str, str]]:
    """``git status --porcelain`` of the repository and the sha256 of each file it lists: equal before and after
    a command that writes nothing tracked (or untracked) into the work tree."""
    import hashlib

    status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=REPO_ROOT,
                            capture_output=True, text=True, check=True).stdout
    paths = [REPO_ROOT / line[3:].split(" -> ")[-1].strip('"') for line in status.splitlines()]
    return status, {str(p): hashlib.sha256(p.read_bytes()).hexdigest() for p in paths if p.is_file()}


@pytest.fixture(scope="session")  # session: made once per pytest-xdist worker (`--dist loadfile` keeps a file on one worker)
def built(tmp_path_factory):
    """The README's quick command (``python -m barrel_lib.book --quick``, results in a temporary folder), run
    in-process; it writes its pages to a temporary copy of the book, and nothing into the work tree."""
    results = tmp_path_factory.mktemp("results")
    made = []
    real = book.scratch_book
    book.scratch_book = lambda *a: made.append(real(*a)) or made[-1]
    before = tree_state()
    try:
        book.main(["--quick", "--results-dir", str(results)])
        failures = []
    except SystemExit as err:
        failures = [str(err)]
    finally:
        book.scratch_book = real
    after = tree_state()
    (root,) = made
    shutil.copytree(results, root / "results")
    return root, failures, (before, after)


def test_the_quick_build_writes_a_book_of_its_own_and_leaves_the_work_tree_as_it_was(built):
    root, _, (before, after) = built
    assert root.resolve() != (REPO_ROOT / "book").resolve() and (root / "pages" / "defense_MsPacman.ipynb").exists()
    assert before == after, "the quick build changed the work tree"


def test_a_quick_build_is_refused_in_the_committed_book(tmp_path):
    with pytest.raises(book.CommittedBook, match="--quick pages come from tiny runs"):
        book.build(quick=True, results_dir=tmp_path, book_dir=REPO_ROOT / "book", only=["architecture"], html=False)
    with pytest.raises(SystemExit, match="not writing into the committed book"):
        book.main(["--results-dir", str(tmp_path), "--book-dir", str(REPO_ROOT / "book"), "--only", "architecture"])


def test_every_notebook_executes_once_and_the_site_builds(built):
    """The quick build executes each notebook once (a per-game one on ``registry.QUICK_GAME``'s game, so that the
    three games are all played); the other per-game pages are placeholders that say how to build them."""
    root, failures, _ = built
    assert failures == []
    html = root / "_build" / "html"
    for name in list(book.PAGES) + ["status"]:
        assert (html / "pages" / f"{name}.html").exists(), name
    executed = {p.stem for p in book.executed_pages(root / "pages")}
    assert executed == set(registry.quick_pages()) and {book.PAGES[p][0] for p in executed} == set(registry.NOTEBOOKS)
    assert set(registry.QUICK_GAME.values()) == set(GAMES)
    for name in set(book.PAGES) - executed:
        assert f"python -m barrel_lib.book --only {name}" in (root / "pages" / f"{name}.md").read_text()
    assert (html / "intro.html").exists() and (html / "readings.html").exists()


def test_pages_show_ours_beside_the_paper_with_verdicts_and_missing_agents(built):
    root, _, _ = built
    pages = root / "_build" / "html" / "pages"
    t3 = text(pages / "defense_MsPacman.html")
    assert "Reversed-TOP-1" in t3 and "34.627" in t3 and re.search(r"(reproduced|contradicted|inconclusive|not computed yet)\.", t3)  # the paper's digits
    t2 = text(pages / "reward_table.html")
    at_2m = t2.split("At other budgets and seeds")[0]  # the paper's budget; the other trainings' rows follow
    assert "At other budgets and seeds" in t2 and ("not trained yet" in at_2m) == bool(UNSHIPPED)
    assert all(names(t2, g, r) for g, r in UNSHIPPED)
    assert "1,826.0" in t2  # the paper's MsPacman BAM-CNN-Adv. score beside ours
    t1 = text(pages / "summary_table.html")
    assert "ratio" in t1 and ("pending" in t1) == any(not shipped(g, "bam_adv") for g in GAMES)
    game = registry.QUICK_GAME["defense_table"]
    assert ("Pending" in text(pages / f"defense_{game}.html")) == (not shipped(game, "bam_adv")), game
    assert "2,246,416" in text(pages / "architecture.html")
    status = text(pages / "status.html")
    assert status.count("not started") + status.count("partial") + status.count("done") >= 12


def test_the_beyond_pages_compare_their_settings_and_say_what_is_missing(built):
    root, _, _ = built
    pages = root / "_build" / "html" / "pages"
    adaptive = text(pages / "beyond_adaptive.html")
    assert "adaptive (PGD through Algorithm 1)" in adaptive and "paper's attack (on the plain policy)" in adaptive
    assert "adaptive attack + recovery" in adaptive  # the whole-game scores
    game = registry.QUICK_GAME["attack_sweep"]
    sweep = text(pages / f"beyond_sweep_{game}.html")
    assert all(k in sweep for k in ("L-inf PGD (the paper's attack)", "uniform noise", "clean action kept"))
    assert re.search(r"\b0\.1\b", sweep) and "Every column of the table" in sweep
    none_yet = not any(shipped(game, r) for r in REGIMES)
    assert ("No shipped agent of this game yet" in sweep) == none_yet, game
    ablation = text(pages / "beyond_ablation.html")
    assert all(r in ablation for r in ("mask-skip", "literal-skip", "none (plain policy)"))
    # BAM-CNN trained without attacks: its rows, or the command that trains it
    assert names(ablation, "MsPacman", "bam") == (not shipped("MsPacman", "bam"))
    assert "--bam-form product" in " ".join(text(pages / "beyond_bam_form.html").split())  # a code span's words are spans
    assert "ratio_to_nature" in text(pages / "beyond_inference.html")
    claims = (root / "pages" / "claims.md").read_text()
    findings = (root / "pages" / "findings.md").read_text()
    assert "Adaptive attack, MsPacman" in findings and "Adaptive attack" not in claims and "marginal inference time" in claims
    assert (root / "_build" / "html" / "pages" / "findings.html").exists()


def test_the_intro_opens_with_the_answer_from_the_claims_pages_numbers(built):
    root, _, _ = built
    intro, claims = (root / "intro.md").read_text(), (root / "pages" / "claims.md").read_text()
    tally = re.search(r"\*\*reproduced\*\* \d+, \*\*contradicted\*\* \d+, \*\*inconclusive\*\* \d+", claims)
    assert tally and tally.group(0) in intro.split("## Reproduce one page")[0]
    assert intro.index("## The answer") < intro.index("This book checks") and (root / "pages" / "verdicts.png").exists()
    assert intro.count(book_answer().START) == 1  # a rebuild replaces the block, it does not add a second
    headings = re.findall(r"^## (.+)$", claims, re.M)
    order = [h for _, h in book_answer().SECTIONS]  # grouped as the paper makes its claims, in its order
    assert "Table 3: attack and recovery on states" in headings and headings == [h for h in order if h in headings]


def book_answer():
    from barrel_lib.report import answer

    return answer


def test_the_claims_page_marks_every_claim_from_the_numbers(built):
    root, _, _ = built
    claims = (root / "pages" / "claims.md").read_text()
    rows = [l for l in claims.splitlines() if l.startswith("| Table") or l.startswith("| Method")]
    assert len(rows) >= 12
    marks = ("reproduced", "contradicted", "inconclusive", "not yet trained", "not computed yet")
    status = [[c.strip() for c in r.split("|")][2] for r in rows]
    assert all(s in marks for s in status), status
    assert "Tally of the paper's claims, each counted once:" in claims and "no (control)" in claims
    assert all(f"Table 3, {g}" in claims for g in GAMES)
    for g in GAMES:  # Table 3 needs only the game's BAM-CNN-Adv.
        table3 = [st for r, st in zip(rows, status) if r.startswith(f"| Table 3, {g}")]
        assert len(table3) == 2 and ("not yet trained" in table3) == (not shipped(g, "bam_adv")), (g, table3)
    if all(shipped(g, r) for g in GAMES for r in REGIMES):
        assert "not yet trained" not in status


def test_pages_name_the_checkpoints_they_were_computed_from(built):
    root, _, _ = built
    used = book.page_checkpoints(root / "pages" / "defense_MsPacman.ipynb")
    # Table 3's page is computed from every shipped BAM-CNN-Adv. agent of its game (each budget a column): the
    # 2M agent always, a 10M twin once shipped; and from nothing else
    expected = {k for k in book.shipped_agents() if any(fnmatchcase(k, p) for p in book.page_uses("defense_MsPacman"))}
    assert "MsPacman/bam_adv" in expected and all(k.startswith("MsPacman/bam_adv") for k in expected)
    assert set(used) == expected and book.stale_pages(root / "pages") == []
    assert book.missing_agents(root / "pages") == []


def test_committed_pages_were_computed_from_the_shipped_checkpoints():
    pages = REPO_ROOT / "book" / "pages"
    assert [p.stem for p in book.executed_pages(pages)] == sorted(book.PAGES), "run `make book` and commit book/pages"
    assert book.stale_pages(pages) == [], "pages out of date: run `python -m barrel_lib.book --stale` and commit them"
    for page in book.executed_pages(pages):  # book.USES names every cell a page is computed from, and no other
        undeclared = [k for k in book.page_checkpoints(page) if not any(fnmatchcase(k, p) for p in book.page_uses(page.stem))]
        assert undeclared == [], f"{page.stem} is computed from {undeclared}, which book.USES does not list for it"


def test_a_newly_shipped_agent_makes_just_the_pages_that_use_it_stale(tmp_path, capsys):
    """The committed pages less one shipped agent in their "Computed from" lines: what the book looked like just
    before the queue exported it. ``--stale`` then selects exactly the pages whose ``USES`` match that agent."""
    cell = "MsPacman/nature"
    shutil.copytree(REPO_ROOT / "book" / "pages", tmp_path / "pages")
    for page in book.executed_pages(tmp_path / "pages"):
        page.write_text(re.sub(rf"`{re.escape(cell)}` sha256 `[0-9a-f]{{64}}`;? ?", "", page.read_text()))
    expected = {"training_curves", "reward_table", "summary_table", "beyond_sweep_MsPacman", "beyond_strength",
                "beyond_suite", "beyond_transfer"}
    assert set(book.stale(tmp_path / "pages")) == expected
    assert all(w == [f"does not include shipped {cell} yet"] for w in book.stale(tmp_path / "pages").values())
    assert book.stale(REPO_ROOT / "book" / "pages") == {}
    book.main(["--stale", "--book-dir", str(REPO_ROOT / "book"), "--no-html"])  # nothing stale: executes nothing
    assert "no page is stale" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="one of --only, --game and --stale"):
        book.main(["--stale", "--game", "MsPacman", "--no-html"])


def test_results_carry_provenance(built):
    root, _, _ = built
    meta = json.loads((root / "results" / "table3_defense_MsPacman.json").read_text())
    assert {"git_commit", "date", "package_versions", "checkpoints", "parameters", "cpu"} <= set(meta)
    assert meta["parameters"]["max_states"] == 16 and len(meta["checkpoints"]["MsPacman/bam_adv"]) == 64
    for fig in ("figure1_architecture", "figure2_MsPacman", "training_curves"):
        assert (root / "results" / f"{fig}.png").exists() and (root / "results" / f"{fig}.svg").exists()


def test_a_failing_notebook_keeps_the_last_good_page(tmp_path):
    page = tmp_path / "pages" / "defense_X.ipynb"
    page.parent.mkdir()
    page.write_text("last good page")
    err = book.execute("defense_table", page, {"game": "Pong", "results_dir": str(tmp_path / "r")})
    assert err is not None and "unknown game" in err
    assert page.read_text() == "last good page" and not list(tmp_path.glob("pages/.*"))


def test_an_interrupted_page_run_keeps_the_last_good_page_and_a_killed_one_is_not_read_as_a_page(tmp_path, monkeypatch):
    """Ctrl-C during a page's run removes its half-written file and re-raises; a run killed outright leaves its
    running file, which ``executed_pages`` (and so ``stale``, ``missing_agents``, the build) does not read."""
    import papermill

    page = tmp_path / "pages" / "defense_X.ipynb"
    page.parent.mkdir()
    page.write_text("last good page")

    def interrupted(_notebook, out, **_kw):
        Path(out).write_text("{half a notebook")
        raise KeyboardInterrupt

    monkeypatch.setattr(papermill, "execute_notebook", interrupted)
    with pytest.raises(KeyboardInterrupt):
        book.execute("defense_table", page, {"game": "MsPacman"})
    assert page.read_text() == "last good page" and not book.running_page(page).exists()
    shutil.copy(REPO_ROOT / "book" / "pages" / "reward_table.ipynb", tmp_path / "pages" / "reward_table.ipynb")
    book.running_page(tmp_path / "pages" / "summary_table.ipynb").write_text("{half a notebook")  # killed: no cleanup ran
    assert [p.name for p in book.executed_pages(tmp_path / "pages")] == ["defense_X.ipynb", "reward_table.ipynb"]
    page.unlink()
    with_running = book.missing_agents(tmp_path / "pages")  # the half-written file is not parsed
    book.running_page(tmp_path / "pages" / "summary_table.ipynb").unlink()
    assert with_running == book.missing_agents(tmp_path / "pages") != []


CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def test_the_built_index_and_defense_page_render_in_a_headless_browser(built, tmp_path):
    root, _, _ = built
    assert shutil.which(CHROMIUM), "no chromium: `make test` installs Debian's chromium before the tests"
    html = root / "_build" / "html"
    run = lambda *args: subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={tmp_path / 'profile'}", *args],
                                       capture_output=True, text=True, timeout=120)
    dom = run("--dump-dom", (html / "pages" / "defense_MsPacman.html").as_uri()).stdout
    tables = re.findall(r"<table.*?</table>", dom, flags=re.S)
    assert any("Reversed-TOP-1" in t and "eps=0.05" in t for t in tables), "the Table 3 grid did not render"
    index = run("--dump-dom", (html / "intro.html").as_uri()).stdout
    assert "BARReL, replicated" in index and "defense_MsPacman.html" in index
    shot = REPO_ROOT / "build" / "screenshots" / "defense_MsPacman.png"
    shot.parent.mkdir(parents=True, exist_ok=True)
    run(f"--screenshot={shot}", "--window-size=1280,1800", (html / "pages" / "defense_MsPacman.html").as_uri())
    assert shot.exists() and shot.stat().st_size > 10_000  # kept for a look: build/screenshots/
    for name in ("intro", "pages/claims", "pages/qualitative_MsPacman"):
        page = html / f"{name}.html"
        dom = run("--dump-dom", page.as_uri()).stdout
        assert "Show code cell source" not in dom and "cell_input" not in dom, f"{name} shows code"
        shot = REPO_ROOT / "build" / "screenshots" / f"{name.split('/')[-1]}.png"
        run(f"--screenshot={shot}", "--window-size=1400,1800", page.as_uri())
        assert shot.exists() and shot.stat().st_size > 10_000
    assert re.search(r'<img[^>]+verdicts\.png', run("--dump-dom", (html / "intro.html").as_uri()).stdout), "no verdict figure"


def test_cached_only_renders_missing_cells_as_rows_and_computes_nothing(tmp_path):
    page = tmp_path / "pages" / "reward_table.ipynb"
    err = book.execute("reward_table", page, {"quick": True, "cached_only": True, "results_dir": str(tmp_path / "r"),
                                              "games": ["MsPacman"]})
    assert err is None
    assert "not computed yet" in page.read_text() and not (tmp_path / "r" / "cells").exists()


def test_a_bad_epsilon_stops_in_the_first_cell_with_what_to_do(tmp_path):
    err = book.execute("defense_table", tmp_path / "p.ipynb", {"eps": [0.05, 25.5], "results_dir": str(tmp_path / "r")})
    assert err is not None and "outside (0, 1]" in err and "25.5 grey levels" in err
    assert not (tmp_path / "r").exists()


def test_a_figure_saved_twice_is_the_same_bytes_so_a_rerender_adds_nothing_to_git(tmp_path):
    import hashlib

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from barrel_lib.analysis.results import save_figure

    digests = []
    for _ in range(2):
        fig, ax = plt.subplots()
        ax.imshow([[0, 1], [1, 0]])
        ax.plot([1, 2], [3, 4])
        digests.append([hashlib.sha256(p.read_bytes()).hexdigest() for p in save_figure(fig, "f", tmp_path)])
        plt.close(fig)
    assert digests[0] == digests[1] and len(digests[0]) == 2
    assert b"<dc:date>" not in (tmp_path / "f.svg").read_bytes()


def test_a_page_keeps_what_its_cells_show_but_not_their_progress_bars(tmp_path):
    import nbformat

    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_markdown_cell("# Sweep"), nbformat.v4.new_code_cell("x")])
    nb.cells[1].outputs = [nbformat.v4.new_output("stream", name="stderr", text="games:  10%|#   | 1/10"),
                           nbformat.v4.new_output("stream", name="stdout", text="kept"),
                           nbformat.v4.new_output("display_data", data={"text/markdown": "| a |"})]
    path = tmp_path / "page.ipynb"
    nbformat.write(nb, path)
    book.for_the_book(path, "Breakout")
    out = nbformat.read(path, as_version=4)
    assert [o.get("name", o["output_type"]) for o in out.cells[1].outputs] == ["stdout", "display_data"]
    assert out.cells[0].source.strip() == "# Sweep: Breakout" and "remove-input" in out.cells[1].metadata["tags"] and "hide-input" not in out.cells[1].metadata["tags"]


def test_a_game_selects_its_own_pages_and_every_page_over_all_games():
    pages = book.pages_for("Breakout")
    assert {"defense_Breakout", "beyond_sweep_Breakout", "qualitative_Breakout", "attention_Breakout", "summary_table"} <= set(pages)
    assert not any(g in p for p in pages for g in GAMES if g != "Breakout")
    with pytest.raises(SystemExit, match="one of --only, --game and --stale"):
        book.main(["--game", "Breakout", "--only", "reward_table", "--no-html"])


def test_the_notebooks_are_committed_without_outputs_and_with_cell_ids_and_a_parameters_cell_first():
    import nbformat

    for path in sorted((REPO_ROOT / "notebooks").glob("*.ipynb")):
        raw = json.loads(path.read_text())  # nbformat.read would add missing ids itself, with a warning
        # nbformat 4.5: every cell needs an id (a missing one is a warning today, an error later)
        assert all("id" in c for c in raw["cells"]), f"{path.name}: a cell without an id"
        nb = nbformat.reads(path.read_text(), as_version=4)
        nbformat.validate(nb)
        assert "parameters" in nb.cells[0].metadata.get("tags", []), f"{path.name}: the first cell is not tagged parameters"
        assert not any(c.get("outputs") or c.get("execution_count") for c in nb.cells if c.cell_type == "code"), \
            f"{path.name}: committed with outputs (clear them)"


def test_every_page_that_saves_a_figure_shows_it(built):
    """A figure saved to data/results/ is also on its page (the text around it speaks of it)."""
    import nbformat

    root, _, _ = built
    for page in book.executed_pages(root / "pages"):
        cells = [c for c in nbformat.read(page, as_version=4).cells if c.cell_type == "code"]
        saves = sum(c.source.count("save_figure(") for c in cells)
        shown = sum("image/png" in o.get("data", {}) for c in cells for o in c.get("outputs", []))
        assert shown >= min(saves, 1), f"{page.name} saves {saves} figure(s) and shows {shown}"
        drawn = [sum("image/png" in o.get("data", {}) for o in c.get("outputs", [])) for c in cells if "save_figure(" in c.source]
        assert all(n <= c.source.count("save_figure(") for n, c in zip(drawn, [c for c in cells if "save_figure(" in c.source])), \
            f"{page.name}: a figure is shown twice"
        for c in cells:  # a reader who cannot see the figure gets its description (myst-nb's image alt)
            if "save_figure(" in c.source:
                alt = c.metadata.get("mystnb", {}).get("image", {}).get("alt", "")
                assert len(alt) > 40, f"{page.name}: the figure of cell {c.get('id')} has no alt text"
    html = root / "_build" / "html"
    imgs = [m for f in [*html.glob("*.html"), *html.glob("pages/*.html")] for m in re.findall(r"<img [^>]*>", f.read_text())]
    assert imgs and all(re.search(r'alt="[^"]{40,}"', m) for m in imgs if ".png" in m), \
        [m[:160] for m in imgs if not re.search(r'alt="[^"]{40,}"', m)][:3]


def test_a_page_names_no_absolute_path_and_its_injected_cell_keeps_one_id(tmp_path):
    """What a fresh clone's `make book` would write differently: the clone's absolute paths and papermill's random
    id of the injected-parameters cell (issue 37: a fresh-clone build leaves `git status` clean)."""
    import nbformat

    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("game = 'Pong'")])
    nb.cells[0].metadata["tags"] = ["injected-parameters"]
    nb.metadata["papermill"] = {"input_path": str(REPO_ROOT / "notebooks" / "x.ipynb"), "start_time": "now",
                                "output_path": str(REPO_ROOT / "book" / "pages" / ".x.running.ipynb")}
    path = tmp_path / "page.ipynb"
    nbformat.write(nb, path)
    book.for_the_book(path)
    out = nbformat.read(path, as_version=4)
    assert out.metadata.papermill == {"input_path": "notebooks/x.ipynb", "output_path": "book/pages/.x.running.ipynb"}
    assert out.cells[0].id == "injected-parameters"
    for page in book.executed_pages(REPO_ROOT / "book" / "pages"):
        text = page.read_text()  # any clone's path: a page rendered in another clone names that one
        assert str(REPO_ROOT) not in text and "PosixPath('/" not in text, f"{page.name} names the clone's path"


def test_a_full_build_renders_the_pending_pages_from_the_cache_and_computes_one_named_with_only(monkeypatch):
    """``make book`` plays no game: a pending page (hours of attacked games) executes cached-only in a full build,
    and with its cells computed only when named with ``--only``."""
    seen = {}
    monkeypatch.setattr(book, "execute", lambda notebook, page, params: seen.__setitem__(page.stem, params))
    monkeypatch.setattr(book, "record_time", lambda *a, **k: None)  # no page ran: keep data/results' build times
    root = book.scratch_book()
    try:
        book.main(["--book-dir", str(root), "--no-html"])
        assert set(seen) == set(book.PAGES) and registry.PENDING
        assert all(seen[name].get("cached_only") is True for name in registry.PENDING)
        assert "cached_only" not in seen["reward_table"]  # a page whose cells are all committed computes what is missing
        seen.clear()
        book.main(["--book-dir", str(root), "--no-html", "--only", "beyond_play"])
        assert list(seen) == ["beyond_play"] and "cached_only" not in seen["beyond_play"]
    finally:
        shutil.rmtree(root)
