"""Where the repository and its data lie (the one module every other imports its paths from), and how a file is
written there so that a reader never sees half of it."""

from __future__ import annotations

import os
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
DATA_DIR = REPO_ROOT / "data"
# computed tables, cells and figures; BARREL_RESULTS_DIR moves them (a scratch build, the tests)
RESULTS_DIR = Path(os.environ.get("BARREL_RESULTS_DIR", DATA_DIR / "results"))


def write_atomic(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file, so a reader never sees half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path
