"""Cached cells are verified on every read (issue 37): each holds a digest of its content, a broken one names
its file and the fix, a computing build recomputes it, and its shape is checked against its game."""

import json

import pytest

from barrel_lib.report.figures import check_attention_cell, check_figure2_cell
from barrel_lib.analysis.results import (CELLS_READ, CellError, attack_family, cached, cell_costs, cell_digest, cost_left,
                                         cost_left_note, cost_note, read_cell, seal_cells, write_cell)
from barrel_lib.analysis.tables import RESULTS_DIR, check_reward_cell, check_state_cell

KEY = {"game": "MsPacman", "what": "test"}


def state_cell(n=4):
    return {"clean": [1] * n, "attacked": [2] * n, "recovered": [1] * n, "clean_top2": [[1, 3]] * n, "game": [0] * n}


def make(tmp_path, content=None):
    path = tmp_path / "cell.json"
    cached(path, KEY, lambda: content or state_cell(), check=check_state_cell("MsPacman"))
    return path


def test_a_cell_holds_the_digest_of_its_content_and_reads_back(tmp_path):
    path = make(tmp_path)
    record = read_cell(path)
    assert record["digest"] == cell_digest(record) and record["clean"] == [1] * 4
    assert cached(path, KEY, lambda: pytest.fail("recomputed a good cell"), allow_compute=False)["key"] == KEY


def test_a_computed_cell_records_its_seconds_and_cell_costs_lists_them(tmp_path):
    import time

    def slow():
        time.sleep(0.2)
        return state_cell()

    root = tmp_path / "cells"
    path = root / "states" / "MsPacman" / "bam_adv-pgd0.1-n4.json"
    path.parent.mkdir(parents=True)
    cached(path, KEY, slow)
    prov = read_cell(path)["provenance"]
    assert prov["seconds"] >= 0.2 and 0 <= prov["cpu_seconds"] < prov["seconds"]  # a sleep waits, it spends no CPU
    costs = cell_costs(root)
    assert costs[["kind", "game", "cell"]].values.tolist() == [["states", "MsPacman", "bam_adv-pgd0.1-n4"]]
    assert costs.seconds.iloc[0] >= 0.2


def test_the_attack_family_of_a_cell_is_its_attack_and_iterations_not_its_epsilon_or_reading():
    assert attack_family({"setting": "clean-mask"}) == attack_family({"setting": "clean"}) == "clean"
    assert attack_family({"policy": "uniform random"}) == "random"
    assert attack_family({"setting": "pgd0.00392157-literal-skip"}) == attack_family({"setting": "pgd0.05"}) == "pgd-40"
    assert attack_family({"setting": "pgd0.00392157-s10"}) == "pgd-10"
    assert attack_family({"setting": "l2pgd0.05-s100-r3"}) == "l2pgd-100-r3"
    assert attack_family({"setting": "fgsm0.01-mask"}) == "fgsm"
    assert attack_family({"setting": "pgd0.05-mask-fromnature_adv"}) == "pgd-40-transfer"


def test_a_cached_only_read_records_each_missing_cell_and_cost_left_prices_it_by_the_measured_ones(tmp_path):
    """A later block of a measured cell costs what that cell took; another cell what the cells of its kind,
    game and attack took (their median); a cell of a kind none has measured is counted, not priced."""
    folder = tmp_path / "cells" / "reward" / "Breakout"
    folder.mkdir(parents=True)

    def measured(name, setting, cpu):
        key = {"game": "Breakout", "regime": "bam_adv", "setting": setting, "seed": 1000}
        record = {"key": key, "provenance": {"seconds": 2 * cpu, "cpu_seconds": cpu, "cpu": "Test CPU"}, "scores": [1.0]}
        write_cell(folder / f"{name}.json", record)
        return key

    first = measured("bam_adv-pgd0.01-sampled", "pgd0.01", 1800.0)
    measured("bam_adv-pgd0.05-sampled", "pgd0.05", 5400.0)
    measured("bam_adv-pgd0.05-mask-sampled", "pgd0.05-mask", 9000.0)
    CELLS_READ.clear()
    try:
        for path, key in [(folder / "bam_adv-pgd0.01-sampled-s1010.json", {**first, "seed": 1010}),  # its first block's
                          (folder / "bam_adv-pgd0.00392157-sampled.json", {**first, "setting": "pgd0.00392157"}),  # the median
                          (folder / "bam_adv-fgsm0.01-sampled.json", {**first, "setting": "fgsm0.01"})]:  # none measured
            assert cached(path, key, lambda: pytest.fail("a cached-only read computed"), allow_compute=False) is None
        assert len(CELLS_READ.missing) == 3
        left = cost_left().set_index("attack")
        assert left.loc["pgd-40", "cells"] == 2 and left.loc["pgd-40", "measured"] == 3
        assert left.loc["pgd-40", "cpu_hours"] == pytest.approx((1800 + 5400) / 3600)
        assert left.loc["fgsm", "cells"] == 1 and left.loc["fgsm", "cpu_hours"] != left.loc["fgsm", "cpu_hours"]
        note = cost_left_note()
        assert "Breakout, 2 blocks of 10 games under pgd-40: about 2.0 CPU hours (from 3 measured)" in note
        assert "Breakout, 1 block of 10 games under fgsm: no cell of that kind measured yet" in note
        assert "for the 2 cells of a measured kind" in note and "Test CPU" in note
        assert cost_note().startswith("This page reads no cached cell. **Left to compute**: Breakout, 1 block of 10 games")
        assert cached(folder / "bam_adv-pgd0.01-sampled.json", first, pytest.fail, allow_compute=False)["scores"] == [1.0]
        assert cost_note().startswith("This page reads 1 cached cell; it took about 0.5 CPU hours to compute on Test CPU.")
        CELLS_READ.missing.clear()
        assert cost_note().endswith("Every cell it needs is computed.")
    finally:
        CELLS_READ.clear()
    assert cost_left_note() == "" and not len(cost_left())


def test_a_truncated_cell_names_its_file_and_the_fix_and_a_computing_build_recomputes_it(tmp_path, capsys):
    path = make(tmp_path)
    path.write_text(path.read_text()[:50])
    with pytest.raises(CellError, match=rf"cached cell {path} is not valid JSON.*rm {path}.*git checkout -- {path}"):
        cached(path, KEY, state_cell, allow_compute=False)
    assert cached(path, KEY, state_cell)["clean"] == [1] * 4 and "recomputing it" in capsys.readouterr().out
    assert read_cell(path)["clean"] == [1] * 4


def test_a_cell_whose_recovered_decisions_were_replaced_is_refused(tmp_path):
    path = make(tmp_path)
    record = json.loads(path.read_text())
    record["recovered"] = record["clean"][:]  # as though recovery restored every clean action
    record["recovered"][0] = 5
    path.write_text(json.dumps(record))
    with pytest.raises(CellError, match="was changed after it was computed"):
        cached(path, KEY, state_cell, allow_compute=False)


def test_a_resealed_cell_out_of_shape_is_refused_by_its_checks(tmp_path):
    path = make(tmp_path)
    record = read_cell(path)
    write_cell(path, {**record, "recovered": record["recovered"][:-1]})  # one state short, digest made anew
    with pytest.raises(CellError, match=r"out of shape \(4 clean decisions but \{'recovered': 3\}\)"):
        cached(path, KEY, state_cell, allow_compute=False, check=check_state_cell("MsPacman"))
    write_cell(path, {**record, "attacked": [9, 2, 2, 2]})  # MsPacman has actions 0..8
    with pytest.raises(CellError, match="actions outside 0..8"):
        cached(path, KEY, state_cell, allow_compute=False, check=check_state_cell("MsPacman"))
    with pytest.raises(ValueError, match="3 scores for 10 games"):
        check_reward_cell(10)({"scores": [1, 2, 3], "n_episodes": 3, "mean": 2.0})


def test_a_cell_without_a_digest_is_refused_until_sealed(tmp_path):
    path = tmp_path / "old.json"
    path.write_text(json.dumps({"key": KEY, **state_cell()}))
    with pytest.raises(CellError, match="has no digest"):
        read_cell(path)
    assert seal_cells(tmp_path) == [path] and read_cell(path)["key"] == KEY


def test_every_committed_cell_is_sealed_and_in_shape():
    for path in sorted((RESULTS_DIR / "cells").rglob("*.json")):
        record = read_cell(path)
        if path.parts[-3] == "defense":
            check_state_cell(path.parts[-2])(record)
        elif path.parts[-3] == "attention":
            check_attention_cell(record)
        elif path.parts[-3] == "figure2":
            check_figure2_cell(record)
        else:
            check_reward_cell(record["key"]["episodes"])(record)


def test_a_table_rendered_again_with_the_same_numbers_keeps_its_provenance(tmp_path):
    import pandas as pd

    from barrel_lib.analysis.results import write_table

    df = pd.DataFrame({"a": [1.5, 2.0]})
    out = write_table(df, "t", {"eps": [0.1]}, {"MsPacman/bam_adv": "ab"}, tmp_path)
    meta = out.with_suffix(".json").read_bytes()
    old = json.loads(meta)
    old["date"] = "2000-01-01T00:00:00+00:00"  # as though computed long ago
    out.with_suffix(".json").write_text(json.dumps(old))
    write_table(df, "t", {"eps": [0.1]}, {"MsPacman/bam_adv": "ab"}, tmp_path)
    assert json.loads(out.with_suffix(".json").read_text())["date"] == "2000-01-01T00:00:00+00:00"
    write_table(df.assign(a=[1.5, 2.5]), "t", {"eps": [0.1]}, {"MsPacman/bam_adv": "ab"}, tmp_path)  # new numbers
    assert json.loads(out.with_suffix(".json").read_text())["date"] != "2000-01-01T00:00:00+00:00"


def test_a_reader_table_joins_estimates_with_their_intervals_and_shows_a_dash_for_what_is_missing():
    import pandas as pd

    from barrel_lib.analysis.results import reader_table

    df = pd.DataFrame([{"game": "MsPacman", "m": 568.0, "s": 220.9, "r": 1.39, "lo": 0.95, "hi": 1.95},
                       {"game": "Breakout", "m": 0.0, "s": 0.0, "r": float("nan"), "lo": float("nan"), "hi": float("nan")}])
    text = reader_table(df, {"game": "game", "score": ("m", "s"), "ratio [95%]": ("r", "lo", "hi")}, "t.csv")
    rows = [l for l in text.splitlines() if l.startswith("|")]
    assert "568.00 ± 220.90" in rows[2] and "1.39 [0.95, 1.95]" in rows[2]
    assert rows[3].rstrip(" |").endswith("–") and "nan" not in text and "`data/results/t.csv`" in text


def test_a_transfer_cell_is_priced_as_the_same_attack_on_the_target_until_a_transfer_cell_is_measured(tmp_path):
    folder = tmp_path / "cells" / "reward" / "MsPacman"
    folder.mkdir(parents=True)
    key = {"game": "MsPacman", "regime": "bam_adv", "setting": "pgd0.05", "seed": 1000}
    write_cell(folder / "bam_adv-pgd0.05-sampled.json",
               {"key": key, "provenance": {"seconds": 1.0, "cpu_seconds": 720.0, "cpu": "Test CPU"}, "scores": [1.0]})
    missing = {folder / "bam_adv-pgd0.05-fromnature-sampled.json": {**key, "setting": "pgd0.05-fromnature"}}
    assert cost_left(missing).cpu_hours.tolist() == [0.2]
    write_cell(folder / "bam_adv-pgd0.05-fromnature_adv-sampled.json",
               {"key": {**key, "setting": "pgd0.05-fromnature_adv"}, "scores": [1.0],
                "provenance": {"seconds": 1.0, "cpu_seconds": 360.0, "cpu": "Test CPU"}})
    assert cost_left(missing).cpu_hours.tolist() == [0.1]
