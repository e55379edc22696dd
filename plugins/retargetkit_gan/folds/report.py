"""The protocol's report: every fold x list, then the mean and the worst over the folds.

Read from each fold's ``eval.json``: the gan (the first retargeter of type ``gan``) and the baseline
(``evaluation.baseline``) on each list. Columns: hand orientation L/R (deg), hands L/R (limb-relative
cm) and their ratio to the baseline's, jerk (rad/s^3) and its ratio, self-collision frames, cycle (mm).
``mean``: the mean of the folds' values; ``worst``: each column's worst fold (the largest value). The
``all`` fold (every content trained) is listed but not in the mean or the worst. The acceptance of
issue 21 is checked on the held-out contents (``unseen``): hand orientation <= 15 deg per hand,
jerk <= 1.2 x, hands <= 1.0 x the baseline's (mean and worst), 0 self-collision frames and
cycle <= 30 mm in the worst fold. Written to ``<run_root>/summary.json`` and ``summary.md``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable, Mapping

from .config import FoldsConfig
from .families import ALL
from .splits import write_text

#: (key, header, format) of the table's value columns
COLUMNS = (("ori_l", "ori L deg", "{:.1f}"), ("ori_r", "ori R deg", "{:.1f}"),
           ("hand_l", "hand L cm", "{:.1f}"), ("hand_r", "hand R cm", "{:.1f}"),
           ("hand_l_ratio", "L x base", "{:.2f}"), ("hand_r_ratio", "R x base", "{:.2f}"),
           ("jerk", "jerk", "{:.0f}"), ("jerk_ratio", "jerk x base", "{:.2f}"),
           ("self_collision_frames", "self-coll.", "{:.0f}"), ("cycle_mm", "cycle mm", "{:.1f}"))
#: (criterion, column keys, limit, over: which aggregate rows)
ACCEPTANCE = (("hand orientation <= 15 deg per hand", ("ori_l", "ori_r"), 15.0, ("mean", "worst")),
              ("jerk <= 1.2 x baseline", ("jerk_ratio",), 1.2, ("mean", "worst")),
              ("hands <= 1.0 x baseline (limb-relative)", ("hand_l_ratio", "hand_r_ratio"), 1.0, ("mean", "worst")),
              ("0 self-collision frames", ("self_collision_frames",), 0.0, ("worst",)),
              ("cycle <= 30 mm", ("cycle_mm",), 30.0, ("worst",)))


def _ratio(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None or b == 0 else a / b


def row_of(gan: Mapping[str, Any], base: Mapping[str, Any]) -> dict[str, Any]:
    """One table row from the gan's and the baseline's summaries of one list."""
    ori, ee, bee = gan.get("hand_orientation_error_deg", {}), gan.get("ee_error_cm", {}), base.get("ee_error_cm", {})
    return {"clips": gan["clips"], "frames": gan["frames"],
            "ori_l": ori.get("left_hand"), "ori_r": ori.get("right_hand"),
            "hand_l": ee.get("left_hand"), "hand_r": ee.get("right_hand"),
            "base_hand_l": bee.get("left_hand"), "base_hand_r": bee.get("right_hand"),
            "hand_l_ratio": _ratio(ee.get("left_hand"), bee.get("left_hand")),
            "hand_r_ratio": _ratio(ee.get("right_hand"), bee.get("right_hand")),
            "jerk": gan.get("jerk_rms"), "base_jerk": base.get("jerk_rms"),
            "jerk_ratio": _ratio(gan.get("jerk_rms"), base.get("jerk_rms")),
            "self_collision_frames": gan.get("self_collision_frames"),
            "base_self_collision_frames": base.get("self_collision_frames"),
            "cycle_mm": gan.get("cycle_error_mm")}


def fold_rows(fold: str, result: Mapping[str, Any], baseline: str) -> list[dict[str, Any]]:
    """A row per list of one fold's evaluation result."""
    rts = result["retargeters"]
    gan = next((n for n, r in rts.items() if r.get("type") == "gan"), None)
    if gan is None or baseline not in rts:
        raise ValueError(f"needs a gan and the baseline {baseline!r} (has {', '.join(rts)})")
    return [{"fold": fold, "list": sub, **row_of(rts[gan]["subsets"][sub], rts[baseline]["subsets"][sub])}
            for sub in result["human"].get("subsets", {})]


def aggregate(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per list, the ``mean`` and the ``worst`` over the folds (``all`` left out)."""
    out = []
    lists = list(dict.fromkeys(r["list"] for r in rows))
    for sub in lists:
        rs = [r for r in rows if r["list"] == sub and r["fold"] != ALL]
        if not rs:
            continue
        for what in ("mean", "worst"):
            agg: dict[str, Any] = {"fold": what, "list": sub, "folds": len(rs), "clips": sum(r["clips"] for r in rs),
                                   "frames": sum(r["frames"] for r in rs)}
            for k in rs[0]:
                if k in agg or k in ("fold", "list"):
                    continue
                vals = [r[k] for r in rs if r.get(k) is not None]
                agg[k] = None if not vals else (sum(vals) / len(vals) if what == "mean" else max(vals))
            out.append(agg)
    return out


def acceptance(agg: list[dict[str, Any]], folds_total: int, list_name: str = "unseen") -> list[dict[str, Any]]:
    """The issue's criteria on ``list_name``'s mean and worst rows."""
    rows = {r["fold"]: r for r in agg if r["list"] == list_name}
    out = []
    for text, keys, limit, over in ACCEPTANCE:
        values = {f"{w} {k}": rows.get(w, {}).get(k) for w in over for k in keys}
        known = [v for v in values.values() if v is not None]
        complete = len(known) == len(values) and all(rows.get(w, {}).get("folds") == folds_total for w in over)
        out.append({"criterion": text, "list": list_name, "limit": limit, "values": values,
                    "pass": (all(v <= limit for v in known) if complete else None)})
    return out


def _cell(v: Any, fmt: str) -> str:
    return "-" if v is None else fmt.format(v)


def markdown(summary: Mapping[str, Any]) -> str:
    """The table (and the acceptance) as Markdown."""
    head = ["fold", "list", "clips", *[h for _, h, _ in COLUMNS]]
    lines = [f"# {summary['name']}: gan ({summary['gan']}) vs {summary['baseline']}, every fold", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in [*summary["rows"], *summary["aggregate"]]:
        fold = f"**{r['fold']}**" if r["fold"] in ("mean", "worst") else r["fold"]
        lines.append("| " + " | ".join([fold, r["list"], str(r["clips"]),
                                         *[_cell(r.get(k), f) for k, _, f in COLUMNS]]) + " |")
    lines += ["", "hands: limb-relative end-effector error; x base: the gan's over the baseline's; mean: over the "
              "folds; worst: each column's worst fold; 'all' (every content trained) is not in mean / worst."]
    if summary["missing"]:
        lines += ["", f"folds without an evaluation yet: {', '.join(summary['missing'])}"]
    lines += ["", "| acceptance (held-out contents, 'unseen') | values | pass |", "|---|---|---|"]
    for a in summary["acceptance"]:
        vals = ", ".join(f"{k} {_cell(v, '{:.2f}')}" for k, v in a["values"].items())
        verdict = "incomplete" if a["pass"] is None else "yes" if a["pass"] else "**no**"
        lines.append(f"| {a['criterion']} | {vals} | {verdict} |")
    return "\n".join(lines) + "\n"


def write_report(cfg: FoldsConfig, say: Callable[[str], None] = print) -> dict[str, Any]:
    """Read every fold's ``eval.json`` under ``run_root``; write and return the summary."""
    from retargetkit.errors import RetargetkitError

    from .families import load_families

    root = Path(cfg.run_root)
    folds = list(cfg.folds or load_families().folds)
    rows, missing, gan_name = [], [], None
    for fold in [*folds, *([ALL] if ALL not in folds else [])]:
        p = root / fold / "eval.json"
        if not p.is_file():
            if fold != ALL:
                missing.append(fold)
            continue
        try:
            result = json.loads(p.read_text(encoding="utf-8"))
            rows += fold_rows(fold, result, cfg.evaluation.baseline)
        except (ValueError, KeyError) as e:
            raise RetargetkitError(f"{p}: not an evaluation of a gan and {cfg.evaluation.baseline}: {e}") from None
        gan_name = gan_name or next(n for n, r in result["retargeters"].items() if r.get("type") == "gan")
    agg = aggregate(rows)
    summary = {"name": cfg.name, "gan": gan_name or "-", "baseline": cfg.evaluation.baseline, "folds": folds,
               "missing": missing, "rows": rows, "aggregate": agg,
               "acceptance": acceptance(agg, len([f for f in folds if f != ALL]))}
    write_text(root / "summary.json", json.dumps(summary, indent=1, allow_nan=False) + "\n")
    md = markdown(summary)
    write_text(root / "summary.md", md)
    say(md)
    say(f"gan-folds: report in {root / 'summary.json'} and {root / 'summary.md'}")
    return summary
