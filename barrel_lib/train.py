"""Command line: ``python -m barrel_lib.train --game MsPacman --arch bam --adv [--resume]``, or the queue.

``--all`` trains every unfinished cell of the queue (``barrel_lib.training.queue``), ``--status`` prints it.
Every other option is a field of ``TrainConfig``, with its default from there.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from barrel_lib.core.alloc import keep_freed_memory
from barrel_lib.method.envs import GAMES
from barrel_lib.method.models import ARCHITECTURES
from barrel_lib.core.precision import CHOICES
from barrel_lib.training.queue import run_queue, status
from barrel_lib.training.config import TrainConfig
from barrel_lib.training.resume import park
from barrel_lib.training.run import train

CELL = ("game", "arch", "adversarial")
MODEL_OPTIONS = ("bam_form",)  # pick one cell's model: no setting for every cell of the queue (each cell has its own)


def parse_bool(text: str) -> bool:
    """yes/no, true/false, 1/0 (any case), as ``--fire`` takes them."""
    value = {"yes": True, "true": True, "1": True, "no": False, "false": False, "0": False}.get(text.lower())
    if value is None:
        raise argparse.ArgumentTypeError(f"expected yes or no, got {text!r}")
    return value


def parse_steps(text: str) -> tuple[int, ...]:
    """Comma-separated step counts, as ``--snapshots 2000000,4000000`` takes them (underscores allowed)."""
    try:
        return tuple(int(part.replace("_", "")) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated step counts such as 2000000,4000000, got {text!r}") from None


def parser() -> argparse.ArgumentParser:
    """The argument parser; the options after the cell are generated from ``TrainConfig``'s fields."""
    p = argparse.ArgumentParser(description="Train BARReL regimes with PPO: one cell, or the whole queue.")
    p.add_argument("--game", choices=list(GAMES))
    p.add_argument("--arch", choices=list(ARCHITECTURES))
    p.add_argument("--adv", dest="adversarial", action="store_true", help="adversarial training (PGD every --adv-period steps)")
    p.add_argument("--all", action="store_true", help="train every unfinished cell of the queue, in order")
    p.add_argument("--status", action="store_true", help="print the queue: done / partial / not started")
    p.add_argument("--resume", action="store_true", help="continue the run folder's resume point, or the parked copy")
    p.add_argument("--park", action="store_true", help="only copy the run's resume point to --parked-dir (to commit it; with --all: "
                   "every unfinished cell's that has one), "
                   "without its Adam moments and with float16 weights (a sixth the size; see training.compact_resume_point), "
                   "stored as differences from the run's newest snapshot where it has one (training.park_by_delta)")
    p.add_argument("--full-park", action="store_true", help="with --park: copy the resume point as it is (Adam's state, float32 weights)")
    p.add_argument("--park-from", type=Path, metavar="FOLDER", help="with --park, one cell: park the resume point in FOLDER, a "
                   "copy of the run folder taken while it stood at one of the cell's snapshot steps, by delta from that "
                   "snapshot (its weights are the snapshot's: the differences are zeros; see training.park_at_snapshot)")
    p.add_argument("--convert-zip", type=Path, metavar="FOLDER", help="convert a run folder's or park's SB3 latest.zip "
                   "(as runs saved before) into latest.safetensors, once; this unpickles the zip: only for one you trust")
    for f in dataclasses.fields(TrainConfig):
        if f.name in CELL:
            continue
        kind = {"bool": parse_bool, "steps": parse_steps}.get(f.metadata.get("parse")) or (Path if f.type in ("Path", Path) else type(f.default))
        extra = {"choices": list(CHOICES)} if f.name == "precision" else {}
        p.add_argument(f"--{f.name.replace('_', '-')}", type=kind, default=None,
                       help=f"{f.metadata.get('help', '')} (default {f.default})".strip(), **extra)
    return p


# where a cell's files lie: the options a rewrite of the models table takes from a park (a budget or seed given
# to pick the parked cell names that cell, not every cell of the queue)
FOLDERS = ("runs_dir", "models_dir", "training_dir", "parked_dir")


def main(argv: list[str] | None = None) -> None:
    """Parse arguments; train one cell, park it, run the queue or print it."""
    a = parser().parse_args(argv)
    if a.convert_zip is not None:
        from barrel_lib.training.resume import convert_zip

        print(f"wrote {convert_zip(a.convert_zip)}")
        return
    if not a.status and not keep_freed_memory():  # the update reuses mapped pages (barrel_lib.core.alloc)
        print("train: glibc's mallopt not available here; memory is allocated as the C library does by default")
    overrides = {f.name: getattr(a, f.name) for f in dataclasses.fields(TrainConfig)
                 if f.name not in CELL and getattr(a, f.name) is not None}
    queue_overrides = {k: v for k, v in overrides.items() if k not in MODEL_OPTIONS}
    if (a.status or a.all) and queue_overrides != overrides:
        raise SystemExit("train: --bam-form picks one cell's model: give it with --game and --arch (the queue's "
                         "cells carry their own, e.g. MsPacman bam_adv-bamproduct)")
    if a.status:
        print(status(**overrides))
        return
    if a.all and a.park_from is not None:
        raise SystemExit("train: --park-from parks one cell: give it with --game and --arch, not --all")
    if a.all and a.park:
        parked = park_queue(**overrides)
        print("\n".join(f"wrote {p}" for p in parked) or "train: no unfinished queue cell has a resume point to park")
        if parked:
            from barrel_lib.training.queue import write_models_readme

            print(f"wrote {write_models_readme(**overrides)}")  # the queue's cells, with the overrides the park applied to them
        return
    if a.all:
        for line in run_queue(**overrides):
            print(line)
        print(status(**overrides))
        return
    if a.game is None or a.arch is None:
        raise SystemExit("train: give --game and --arch for one cell, or --all for the queue, or --status")
    if not a.park and "models_dir" not in overrides:  # one cell by hand: its export stays out of the repository
        runs = Path(overrides.get("runs_dir", TrainConfig.runs_dir))
        overrides.setdefault("models_dir", runs / "exports" / "models")
        overrides.setdefault("training_dir", runs / "exports" / "training")
        print(f"train: exporting into {overrides['models_dir']} (give --models-dir data/models to ship it; the queue, "
              "make train, ships into data/models)", flush=True)
    cfg = TrainConfig(a.game, a.arch, a.adversarial, **overrides)
    if (a.full_park or a.park_from) and not a.park:
        raise SystemExit("train: --full-park and --park-from only go with --park")
    if a.park_from is not None:
        from barrel_lib.training.resume import park_at_snapshot, resume_steps
        from barrel_lib.training.config import RESUME_FILE

        out = park_at_snapshot(a.park_from, cfg.parked, cfg.snapshot_checkpoint(resume_steps(a.park_from / RESUME_FILE)))
    else:
        out = (park(cfg.run_dir, cfg.parked, compact=not a.full_park, base=cfg.park_base()) if a.park
               else train(cfg, resume=a.resume))
    print(f"wrote {out}")
    if a.park:  # the models table says what git now holds of the cell; it lists the queue's cells as they are
        from barrel_lib.training.queue import write_models_readme

        print(f"wrote {write_models_readme(**{k: v for k, v in overrides.items() if k in FOLDERS})}")


def park_queue(**overrides) -> list[Path]:
    """Park every queue cell that is not shipped yet and has a resume point in its run folder (compact, as
    ``--park``, by its differences from the run's newest snapshot where it has one): what ``make park-every`` does
    every half hour while the queue trains."""
    from barrel_lib.training.config import RESUME_FILE
    from barrel_lib.training.queue import cells

    return [park(c.run_dir, c.parked, base=c.park_base()) for c in cells(**overrides)
            if not c.checkpoint.exists() and (c.run_dir / RESUME_FILE).exists()]


if __name__ == "__main__":
    main()
