"""One registry of notebooks and pages (issue 39): the table of contents, the intro's commands, the book's pages,
their uses and quick profiles all come from ``barrel_lib.core.registry``."""

from pathlib import Path

from barrel_lib.report import book
from barrel_lib.core import registry
from barrel_lib.core.paths import REPO_ROOT


def test_every_notebook_has_one_entry_and_every_page_one_place_in_the_table_of_contents():
    on_disk = {p.stem for p in (REPO_ROOT / "notebooks").glob("*.ipynb")}
    assert set(registry.NOTEBOOKS) == on_disk
    assert {p.notebook for p in registry.PAGES} == on_disk
    files = [f for _, fs in registry.TOC for f in fs]
    assert len(files) == len(set(files))
    assert {f"pages/{p.name}" for p in registry.PAGES} <= set(files)
    for f in files:  # every entry is a page, a generated page or a chapter of the book
        assert f.removeprefix("pages/") in registry.PAGE or f in ("pages/claims", "pages/findings", "pages/status") \
            or (REPO_ROOT / "book" / f"{f}.md").exists(), f


def test_the_committed_table_of_contents_and_intro_commands_are_the_registrys():
    assert (REPO_ROOT / "book" / "_toc.yml").read_text() == registry.toc_yaml(), "run `python -m barrel_lib.book` to write it"
    intro = (REPO_ROOT / "book" / "intro.md").read_text()
    table = intro.split(book.COMMANDS[0])[1].split(book.COMMANDS[1])[0].strip()
    assert table == registry.commands_table()
    assert all(f"notebooks/{n}.ipynb" in table for n in registry.NOTEBOOKS)


def test_the_book_reads_its_pages_uses_and_profiles_from_the_registry(tmp_path):
    assert list(book.PAGES) == [p.name for p in registry.PAGES]
    assert book.page_uses("defense_Breakout")[:2] == ("Breakout/bam_adv", "Breakout/bam_adv-seed1")  # every training it reads
    assert "Breakout/bam_adv-t10000000" in book.page_uses("defense_Breakout")
    assert set(book.CACHED_ONLY) == {n for n, nb in registry.NOTEBOOKS.items() if nb.cached_only}
    profile = registry.quick_profile("defense_table", str(tmp_path))
    assert profile == {"episodes": 1, "max_states": 16, "pgd_steps": 2, "results_dir": str(tmp_path)}
    intro = tmp_path / "intro.md"
    intro.write_text(f"# x\n\n{book.COMMANDS[0]}\n| old |\n{book.COMMANDS[1]}\n\nafter\n")
    book.write_commands(intro)
    assert "| old |" not in intro.read_text() and intro.read_text().endswith("\n\nafter\n")
    assert Path(intro).read_text().count("papermill notebooks/") == len(registry.NOTEBOOKS)
