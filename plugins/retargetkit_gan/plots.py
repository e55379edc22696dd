"""Loss-curve and validation plots of a run folder (matplotlib, Agg backend)."""

from __future__ import annotations

import csv
from pathlib import Path


def _read(path: Path) -> dict[str, list[float]]:
    if not path.exists():
        return {}
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if len(rows) < 2:
        return {}
    cols = {h: [] for h in rows[0]}
    for r in rows[1:]:
        for h, v in zip(rows[0], r):
            try:
                cols[h].append(float(v))
            except ValueError:
                cols[h].append(float("nan"))
    return cols


def plot_run(run_dir: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    tr = _read(run_dir / "train.csv")
    va = _read(run_dir / "val.csv")
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.5))
    ax = axes[0]
    if tr:
        for k in ("total", "rec1", "rec2", "rec3", "ltc", "adv", "ee", "limb", "d_human", "d_robot", "limits", "cycle", "collision", "orient", "root"):
            if k in tr and any(v > 0 for v in tr[k]):
                ax.plot(tr["step"], tr[k], label=k, lw=1)
        ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_title("training losses (unweighted terms, weighted total)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, ncol=2)
    ax = axes[1]
    if va:
        ax.plot(va["step"], va["cycle_mm"], "o-", label="cycle h->r->h (feasible robot) mm")
        ax.plot(va["step"], va["cycle_raw_mm"], ".-", label="cycle h->r->h (raw) mm", alpha=0.6)
        ax.plot(va["step"], va["ae_mm"], "s-", label="autoencoding h->h mm")
        ax.plot(va["step"], [10 * v for v in va["limb_cm"]], "^-", label="limb-relative ee h vs h->r (mm)")
    ax.set_xlabel("step")
    ax.set_title("validation (held-out clips)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    out = run_dir / "losses.png"
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
