"""How much two draws of the same attack differ: the state cells of two results folders, cell by cell.

git archive 9b5da58 data/results/cells | tar -x -C /tmp/old
python -m benchmarks.draw_variation /tmp/old/data/results/cells data/results/cells
Pairs every state cell (``cells/defense/<Game>/<name>.json``) present in both folders under the same cache
key and whose ``provenance.date`` differs (a recomputed cell), and reports per pair: whether the clean
actions are the same on every state (the states replay), and successful attacks and Reversed-TOP-1 (over all
states, as Table 3) in each draw, with the difference in standard errors of a difference of two
proportions. Writes ``data/results/draw_variation.csv`` (with provenance) and prints a summary over the
pairs whose states replay. Reads files only (seconds).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from barrel_lib.method.metrics import Decisions, reversed_top1, successful
from barrel_lib.analysis.results import RESULTS_DIR, write_table


def rates(cell: dict) -> tuple[float, float]:
    """Successful attacks and Reversed-TOP-1 of a state cell, in percent over all its states."""
    d = Decisions(*(np.asarray(cell[k]) for k in ("clean", "attacked", "recovered", "clean_top2")))
    return 100.0 * successful(d).mean(), 100.0 * reversed_top1(d).mean()


def z_difference(a: float, b: float, n: int) -> float:
    """(b - a) in standard errors of the difference of two proportions (percent) over ``n`` states each."""
    p = (a + b) / 200.0
    se = 100.0 * math.sqrt(p * (1.0 - p) * 2.0 / n)
    return (b - a) / se if se > 0 else 0.0


def compare_cells(old_dir: Path, new_dir: Path) -> pd.DataFrame:
    """One row per recomputed state cell found in both folders (see the module docstring)."""
    rows = []
    for new_path in sorted(Path(new_dir).glob("defense/*/*.json")):
        old_path = Path(old_dir) / new_path.relative_to(new_dir)
        if not old_path.exists():
            continue
        old, new = json.loads(old_path.read_text()), json.loads(new_path.read_text())
        if old.get("key") != new.get("key") or old["provenance"]["date"] == new["provenance"]["date"]:
            continue  # another computation, or the very same one
        if old["key"]["setting"].startswith("clean"):
            continue  # nothing attacked: no draw
        n = len(new["clean"])
        (s_old, r_old), (s_new, r_new) = rates(old), rates(new)
        rows.append({"cell": f"{new_path.parent.name}/{new_path.stem}", "n_states": n,
                     "same_states": old["clean"] == new["clean"] and old.get("game") == new.get("game"),
                     "date_old": old["provenance"]["date"], "date_new": new["provenance"]["date"],
                     "successful_old": s_old, "successful_new": s_new, "z_successful": z_difference(s_old, s_new, n),
                     "reversed_top1_old": r_old, "reversed_top1_new": r_new,
                     "z_reversed_top1": z_difference(r_old, r_new, n)})
    return pd.DataFrame(rows)


def summary(df: pd.DataFrame) -> str:
    """The largest and mean absolute differences over the pairs whose states replay, and the others."""
    same = df[df.same_states]
    lines = [f"{len(df)} recomputed cells; the states replay in {len(same)}"
             + (f"; other states in: {', '.join(df.cell[~df.same_states])}" if len(same) < len(df) else "")]
    for m in ("successful", "reversed_top1"):
        diff = (same[f"{m}_new"] - same[f"{m}_old"]).abs()
        lines.append(f"{m}: largest difference {diff.max():.2f} points, mean {diff.mean():.2f}; "
                     f"|z| > 1.96 in {int((same[f'z_{m}'].abs() > 1.96).sum())} cells")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("old", type=Path, help="an earlier cells folder (e.g. from git archive)")
    parser.add_argument("new", type=Path, help="the cells folder to compare with it")
    parser.add_argument("--results-dir", type=Path, default=RESULTS_DIR)
    a = parser.parse_args()
    for folder in (a.old, a.new):
        if not (folder / "defense").is_dir():
            raise SystemExit(f"draw_variation: {folder} has no defense/ folder; give a results folder's cells/ "
                             "(for an earlier commit: git archive <commit> data/results/cells | tar -x -C /tmp/old)")
    df = compare_cells(a.old, a.new)
    if df.empty:
        raise SystemExit("draw_variation: no recomputed state cell is in both folders (same key, other date)")
    out = write_table(df, "draw_variation", {"old": str(a.old), "new": str(a.new)}, {}, a.results_dir)
    print(df.round(2).to_string(index=False))
    print(summary(df))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
