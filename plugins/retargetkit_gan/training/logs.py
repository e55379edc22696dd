"""A run folder's CSV logs: ``train.csv`` (losses) and ``val.csv`` (validation), resumable."""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Mapping

from .validation import METRICS

TRAIN_COLUMNS = ["step", "wall_s", "windows_per_s", "total", "rec1", "rec2", "rec3", "ltc", "adv", "ee", "limb",
                 "d_human", "d_robot", "limits", "cycle", "collision", "orient", "root"]
VAL_COLUMNS = ["step", "wall_s", *METRICS]


class RunLogs:
    """Opened at ``step`` (0: new files; later: a resumed run keeps the rows up to ``step``).
    Only the writer (rank 0) touches the files."""

    def __init__(self, run_dir: Path, step: int, writer: bool = True):
        self.train_csv = run_dir / "train.csv"
        self.val_csv = run_dir / "val.csv"
        self.writer = writer
        new_file = not self.train_csv.exists() or step == 0
        if writer and not new_file:
            self._keep_rows_up_to(step)
        self._f = open(self.train_csv, "w" if new_file else "a", newline="") if writer else open(os.devnull, "w")
        self._w = csv.writer(self._f)
        if new_file:
            self._w.writerow(TRAIN_COLUMNS)
        if writer and (not self.val_csv.exists() or step == 0):
            with open(self.val_csv, "w", newline="") as f:
                csv.writer(f).writerow(VAL_COLUMNS)

    def _keep_rows_up_to(self, step: int) -> None:
        """A resumed run: the rows up to ``step``, under the current header."""
        with open(self.train_csv, newline="") as f:
            rows = list(csv.reader(f))
        old = rows[0] if rows else TRAIN_COLUMNS
        kept = [dict(zip(old, r)) for r in rows[1:] if r and r[0].isdigit() and int(r[0]) <= step]
        with open(self.train_csv, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(TRAIN_COLUMNS)
            for r in kept:
                w.writerow([r.get(c, "") for c in TRAIN_COLUMNS])

    def losses(self, step: int, wall: float, windows_per_s: float, row: Mapping[str, float]) -> None:
        if not self.writer:
            return
        self._w.writerow([step, f"{wall:.1f}", f"{windows_per_s:.1f}"]
                         + [f"{row.get(c, float('nan')):.6g}" for c in TRAIN_COLUMNS[3:]])
        self._f.flush()

    def validation(self, step: int, wall: float, v: Mapping[str, float]) -> None:
        with open(self.val_csv, "a", newline="") as f:
            csv.writer(f).writerow([step, f"{wall:.1f}"] + [f"{v[k]:.6g}" for k in METRICS])

    def close(self) -> None:
        self._f.close()


def wall_offset(run_dir: Path, step: int) -> float:
    """Seconds of training already done (for resumed runs), from the last train.csv row."""
    p = run_dir / "train.csv"
    if step == 0 or not p.exists():
        return 0.0
    try:
        rows = list(csv.reader(open(p)))
        return float(rows[-1][1]) if len(rows) > 1 else 0.0
    except (ValueError, IndexError, OSError):
        return 0.0
