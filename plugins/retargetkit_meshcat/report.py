"""``retargetkit report RUN_DIR``: an HTML and a markdown report of a run's outputs.

RUN_DIR is what the ``files`` sink writes: one folder per retargeter with
``joints.csv`` and ``metrics.json`` (and ``targets.csv`` / ``ee.csv`` for the
trajectory plots, ``contact_sheet.png`` / ``render.mp4`` from the MuJoCo
sink). The report holds a comparison table (one row per retargeter), one
detailed table per retargeter, and plots: human (scaled target) against
robot end-effector paths per role, end-effector error over time, and joint
angles against their limits; the MuJoCo contact sheets are embedded.
``index.html`` is self-contained (images inline); ``report.md`` links the
PNG files next to it.
"""

from __future__ import annotations

import argparse
import base64
import csv
import html
import json
import math
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from retargetkit.errors import RetargetkitError

EE_ROLES = ("head", "left_hand", "right_hand")
COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf"]
#: retargeters often agree closely: each gets its own dash pattern so that overlapping lines stay visible
STYLES = [dict(ls="-", lw=2.4, alpha=0.75), dict(ls="--", lw=1.5), dict(ls=":", lw=1.8), dict(ls="-.", lw=1.3)]


def _style(i: int) -> dict:
    return dict(color=COLORS[i % len(COLORS)], **STYLES[i % len(STYLES)])


# -- reading a run ----------------------------------------------------------------------------
@dataclass
class Positions:
    times: np.ndarray
    names: list[str]
    values: np.ndarray  # (T, K, 3)

    def get(self, name: str) -> np.ndarray | None:
        return self.values[:, self.names.index(name)] if name in self.names else None


@dataclass
class RunEntry:
    name: str
    folder: Path
    metrics: dict[str, Any] = field(default_factory=dict)
    joint_names: list[str] = field(default_factory=list)
    times: np.ndarray | None = None
    q: np.ndarray | None = None
    targets: Positions | None = None
    ee: Positions | None = None
    contact_sheet: Path | None = None
    video: Path | None = None
    notes: list[str] = field(default_factory=list)


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows or not rows[0] or rows[0][0] != "time":
        raise RetargetkitError(f"{path}: expected a header starting with 'time'")
    try:
        data = np.array(rows[1:], dtype=float).reshape(-1, len(rows[0]))
    except ValueError:
        raise RetargetkitError(f"{path}: rows must hold {len(rows[0])} numbers each") from None
    return rows[0], data


def _read_positions(path: Path) -> Positions | None:
    if not path.is_file():
        return None
    header, data = _read_csv(path)
    cols = header[1:]
    names = []
    for i in range(0, len(cols) - 2, 3):
        base = cols[i][:-2]
        if cols[i:i + 3] != [f"{base}_x", f"{base}_y", f"{base}_z"]:
            raise RetargetkitError(f"{path}: expected <name>_x,<name>_y,<name>_z column triples, got {cols[i:i + 3]}")
        names.append(base)
    return Positions(data[:, 0], names, data[:, 1:1 + 3 * len(names)].reshape(len(data), len(names), 3))


def load_run(run_dir: str | os.PathLike) -> list[RunEntry]:
    """Every retargeter folder of ``run_dir`` (one holding joints.csv or metrics.json)."""
    root = Path(run_dir)
    if not root.is_dir():
        raise RetargetkitError(f"{run_dir}: no such run directory")
    entries = []
    for folder in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        joints, metrics = folder / "joints.csv", folder / "metrics.json"
        if not joints.is_file() and not metrics.is_file():
            continue
        e = RunEntry(folder.name, folder)
        if metrics.is_file():
            try:
                e.metrics = json.loads(metrics.read_text())
            except json.JSONDecodeError as err:
                raise RetargetkitError(f"{metrics}: invalid JSON ({err.msg} at line {err.lineno})") from None
        else:
            e.notes.append("no metrics.json")
        if joints.is_file():
            header, data = _read_csv(joints)
            e.joint_names = [h for h in header[1:] if h != "seq"]
            e.times, e.q = data[:, 0], data[:, 1:1 + len(e.joint_names)]
        else:
            e.notes.append("no joints.csv")
        e.targets = _read_positions(folder / "targets.csv")
        e.ee = _read_positions(folder / "ee.csv")
        if e.targets is None or e.ee is None:
            e.notes.append("no targets.csv / ee.csv (written by the files sink since the report was added): "
                           "no trajectory plots")
        sheet, video = folder / "contact_sheet.png", folder / "render.mp4"
        e.contact_sheet = sheet if sheet.is_file() else None
        e.video = video if video.is_file() else None
        entries.append(e)
    if not entries:
        raise RetargetkitError(
            f"{run_dir}: no retargeter outputs (expected {run_dir}/<retargeter>/joints.csv and metrics.json, "
            "as the files sink of `retargetkit run PIPELINE.yaml` writes them)")
    return entries


def find_robot(joint_names: list[str]):
    """The installed robot bundle whose joints include every column of joints.csv, or None."""
    from retargetkit import registry
    from retargetkit.robots.bundle import get_robot

    if not joint_names:
        return None
    for name in sorted(registry.all_registered("robot")):
        try:
            bundle = get_robot(name)
        except RetargetkitError:
            continue
        if set(joint_names) <= set(bundle.joint_names):
            return bundle
    return None


# -- metrics ------------------------------------------------------------------------------------
def _find_cycle(metrics: Any, prefix: str = "") -> dict[str, float]:
    """Cycle-consistency figures anywhere in metrics.json (the gan retargeter's), by dotted key."""
    out: dict[str, float] = {}
    if isinstance(metrics, dict):
        for k, v in metrics.items():
            key = f"{prefix}{k}"
            if "cycle" in str(k).lower() and isinstance(v, (int, float)) and not isinstance(v, bool):
                out[key] = float(v)
            elif isinstance(v, dict):
                out.update(_find_cycle(v, key + "."))
    return out


def _fmt(v: Any, digits: int = 2) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        if abs(v) >= 1000:
            return f"{v:,.0f}"
        return f"{v:.{digits}f}"
    return str(v)


def summary_rows(entries: list[RunEntry]) -> tuple[list[str], list[list[str]]]:
    roles = [r for r in EE_ROLES if any(r in e.metrics.get("ee_error_cm", {}) for e in entries)]
    cycle_any = any(_find_cycle(e.metrics) for e in entries)
    physics_any = any("tracking_rms_rad" in e.metrics.get("mujoco", {}) for e in entries)
    header = ["retargeter", "frames"] + [f"{r} error mean / p95 (cm)" for r in roles] + [
        "joint-limit violations", "velocity violations (max ratio)", "jerk rms (rad/s³)",
        "self-collision frames", "compute (frames/s)"]
    if physics_any:
        header.append("physics tracking rms (rad)")
    if cycle_any:
        header.append("cycle error")
    rows = []
    for e in entries:
        m = e.metrics
        ee = m.get("ee_error_cm", {})
        row = [e.name, _fmt(m.get("frames", None if e.q is None else len(e.q)))]
        for r in roles:
            row.append(f"{_fmt(ee[r]['mean'])} / {_fmt(ee[r]['p95'])}" if r in ee else "–")
        vel = m.get("velocity_limit_violations")
        ratio = m.get("max_velocity_ratio")
        row += [_fmt(m.get("joint_limit_violations")),
                f"{_fmt(vel)} ({_fmt(ratio)})" if vel is not None else "–",
                _fmt(m.get("jerk_rms"), 1), _fmt(m.get("self_collision_frames")), _fmt(m.get("compute_fps"), 0)]
        if physics_any:
            row.append(_fmt(m.get("mujoco", {}).get("tracking_rms_rad"), 3))
        if cycle_any:
            cyc = _find_cycle(m)
            row.append(", ".join(f"{k} {_fmt(v)}" for k, v in cyc.items()) or "–")
        rows.append(row)
    return header, rows


def detail_rows(e: RunEntry) -> list[list[str]]:
    m = e.metrics
    rows: list[list[str]] = []
    for role, s in m.get("ee_error_cm", {}).items():
        rows.append([f"{role} end-effector error (cm)",
                     " · ".join(f"{k} {_fmt(v)}" for k, v in s.items())])
    for key, label in (("joint_limit_violations", "joint-limit violations (joint-frames)"),
                       ("velocity_limit_violations", "velocity-limit violations (joint-frames)"),
                       ("max_velocity_ratio", "max velocity / limit"), ("nan_values", "NaN values"),
                       ("jerk_rms", "jerk rms (rad/s³)"), ("jerk_max", "jerk max (rad/s³)"),
                       ("self_collision_frames", "self-collision frames"),
                       ("self_collision_contacts", "self-collision contacts"),
                       ("compute_fps", "compute (frames/s)"), ("frame_ms_p50", "frame time p50 (ms)"),
                       ("frame_ms_p99", "frame time p99 (ms)")):
        if key in m:
            rows.append([label, _fmt(m[key], 3 if "ratio" in key else 2)])
    mj = m.get("mujoco", {})
    if "tracking_rms_rad" in mj:
        rows.append(["physics tracking rms / max (rad)",
                     f"{_fmt(mj['tracking_rms_rad'], 3)} / {_fmt(mj.get('tracking_max_rad'), 3)}"])
    if mj.get("self_collision_pairs"):
        rows.append(["self-collision pairs (frames)",
                     ", ".join(f"{k}: {v}" for k, v in mj["self_collision_pairs"].items())])
    for k, v in _find_cycle(m).items():
        rows.append([f"cycle error ({k})", _fmt(v)])
    scales = m.get("scaling", {}).get("scales")
    if scales:
        rows.append(["human-to-robot scales", ", ".join(f"{k} {_fmt(v)}" for k, v in scales.items())])
    for n in e.notes:
        rows.append(["note", n])
    return rows


# -- plots ---------------------------------------------------------------------------------------
def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _role_frame(role: str, robot) -> str:
    if robot is not None and role in robot.end_effectors:
        return robot.end_effectors[role]
    return role


def plot_ee(entries: list[RunEntry], role: str, robot, path: Path) -> bool:
    """x/y/z over time of the scaled human target and each robot's end effector ``role``."""
    have = [e for e in entries if e.ee is not None and e.ee.get(role) is not None]
    target_src = next((e for e in entries if e.targets is not None and e.targets.get(_role_frame(role, robot)) is not None), None)
    if not have or target_src is None:
        return False
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(9, 6.5), sharex=True)
    tgt = target_src.targets.get(_role_frame(role, robot))
    for a, ax in enumerate(axes):
        ax.plot(target_src.targets.times, tgt[:, a] * 100, color="black", ls=(0, (1, 1)), lw=1.4,
                label="human (scaled target)", zorder=5)
        for i, e in enumerate(have):
            ax.plot(e.ee.times, e.ee.get(role)[:, a] * 100, label=e.name, **_style(i))
        ax.set_ylabel(f"{'xyz'[a]} (cm)")
        ax.grid(alpha=0.3)
    axes[0].set_title(f"{role}: human target vs robot (robot world, cm)")
    axes[0].legend(loc="upper right", fontsize=8, ncol=len(have) + 1)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


def plot_error(entries: list[RunEntry], robot, path: Path) -> bool:
    """End-effector distance to the target (cm) over time, one panel per role."""
    roles = [r for r in EE_ROLES if any(e.ee is not None and e.ee.get(r) is not None and e.targets is not None
                                        and e.targets.get(_role_frame(r, robot)) is not None for e in entries)]
    if not roles:
        return False
    plt = _pyplot()
    fig, axes = plt.subplots(len(roles), 1, figsize=(9, 2.2 * len(roles) + 0.6), sharex=True, squeeze=False)
    for ax, role in zip(axes[:, 0], roles):
        for i, e in enumerate(entries):
            if e.ee is None or e.targets is None or e.ee.get(role) is None:
                continue
            tgt = e.targets.get(_role_frame(role, robot))
            if tgt is None:
                continue
            n = min(len(tgt), len(e.ee.times))
            d = np.linalg.norm(e.ee.get(role)[:n] - tgt[:n], axis=-1) * 100
            ax.plot(e.ee.times[:n], d, label=f"{e.name} (mean {d.mean():.1f})", **_style(i))
        ax.set_ylabel(f"{role} (cm)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[0, 0].set_title("end-effector error: distance to the scaled human target")
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


def plot_joints(e: RunEntry, robot, path: Path) -> bool:
    """Every joint angle over time against its range (grey band outside the limits, red where violated)."""
    if e.q is None or not e.joint_names:
        return False
    plt = _pyplot()
    n = len(e.joint_names)
    cols = 4 if n > 6 else max(1, n)
    rows = int(math.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.1 * cols, 1.9 * rows + 0.6), sharex=True, squeeze=False)
    for k, name in enumerate(e.joint_names):
        ax = axes[k // cols, k % cols]
        q = e.q[:, k]
        ax.plot(e.times, q, color=COLORS[0], lw=1.1)
        if robot is not None and name in robot.joint_names:
            lo, hi = robot.joint_ranges[robot.joint_index(name)]
            pad = 0.1 * (hi - lo)
            ax.axhspan(hi, hi + pad, color="0.8")
            ax.axhspan(lo - pad, lo, color="0.8")
            ax.axhline(lo, color="0.4", lw=0.8)
            ax.axhline(hi, color="0.4", lw=0.8)
            bad = (q < lo - 1e-6) | (q > hi + 1e-6)
            if bad.any():
                ax.plot(e.times[bad], q[bad], "r.", ms=3)
            ax.set_ylim(min(lo - pad, q.min()), max(hi + pad, q.max()))
        ax.set_title(name, fontsize=8)
        ax.tick_params(labelsize=7)
    for k in range(n, rows * cols):
        axes[k // cols, k % cols].axis("off")
    for c in range(cols):
        axes[-1, c].set_xlabel("time (s)", fontsize=8)
    fig.suptitle(f"{e.name}: joint angles (rad) against their limits" + ("" if robot else " (robot unknown: no limits)"),
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return True


# -- writing --------------------------------------------------------------------------------------
@dataclass
class Figure:
    id: str
    title: str
    file: str


CSS = """
body { font-family: system-ui, sans-serif; margin: 24px auto; max-width: 1200px; color: #222; padding: 0 16px; }
table { border-collapse: collapse; margin: 8px 0 20px; font-size: 14px; }
th, td { border: 1px solid #ccc; padding: 4px 8px; text-align: left; vertical-align: top; }
th { background: #f0f3f7; }
td.num { text-align: right; }
img { max-width: 100%; border: 1px solid #ddd; margin: 4px 0 16px; }
h2 { border-bottom: 1px solid #ddd; padding-bottom: 4px; margin-top: 32px; }
.note { color: #666; font-size: 13px; }
"""


def _html_table(header: list[str] | None, rows: list[list[str]], table_id: str, cls: str) -> str:
    out = [f'<table id="{html.escape(table_id)}" class="{cls}">']
    if header:
        out.append("<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr>")
    for r in rows:
        out.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    esc = lambda s: s.replace("|", "\\|")
    lines = ["| " + " | ".join(esc(h) for h in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(esc(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _img(out: Path, fig: Figure) -> str:
    data = base64.b64encode((out / fig.file).read_bytes()).decode("ascii")
    return (f'<img id="{html.escape(fig.id)}" class="plot" alt="{html.escape(fig.title)}" '
            f'src="data:image/png;base64,{data}">')


def write_report(run_dir: str | os.PathLike, out_dir: str | os.PathLike | None = None) -> Path:
    """Write ``index.html`` and ``report.md`` (and the PNG plots) into ``out_dir``; return index.html's path."""
    entries = load_run(run_dir)
    run = Path(run_dir)
    out = Path(out_dir) if out_dir else run / "report"
    out.mkdir(parents=True, exist_ok=True)
    joint_union = sorted({n for e in entries for n in e.joint_names})
    robot = find_robot(joint_union)
    figs: list[Figure] = []
    for role in EE_ROLES:
        f = Figure(f"plot-ee-{role}", f"{role}: human target vs robot", f"ee_{role}.png")
        if plot_ee(entries, role, robot, out / f.file):
            figs.append(f)
    f = Figure("plot-error", "end-effector error over time", "ee_error.png")
    if plot_error(entries, robot, out / f.file):
        figs.append(f)
    joint_figs = {}
    for e in entries:
        f = Figure(f"plot-joints-{e.name}", f"{e.name}: joint angles against limits", f"joints_{e.name}.png")
        if plot_joints(e, robot, out / f.file):
            joint_figs[e.name] = f
    sheets = {}
    for e in entries:
        if e.contact_sheet is not None:
            f = Figure(f"sheet-{e.name}", f"{e.name}: MuJoCo contact sheet", f"contact_sheet_{e.name}.png")
            shutil.copyfile(e.contact_sheet, out / f.file)
            sheets[e.name] = f
    header, rows = summary_rows(entries)
    title = f"retargetkit report: {run.resolve().name}"
    robot_txt = robot.name if robot else "unknown (no installed robot has these joints)"
    names = ", ".join(e.name for e in entries)

    # html
    h = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
         f"<style>{CSS}</style></head><body>",
         f"<h1>{html.escape(title)}</h1>",
         f"<p>run directory <code>{html.escape(str(run))}</code> · robot <b>{html.escape(robot_txt)}</b> · "
         f"retargeters: {html.escape(names)}</p>",
         "<h2>Comparison</h2>", _html_table(header, rows, "summary", "metrics"),
         "<p class='note'>End-effector errors are distances to the scaled human targets (per-limb scaling, "
         "root-relative, heading removed); violations count joint-frames.</p>"]
    for e in entries:
        h.append(f"<h2 id='retargeter-{html.escape(e.name)}'>{html.escape(e.name)}</h2>")
        h.append(_html_table(["metric", "value"], detail_rows(e), f"metrics-{e.name}", "metrics retargeter"))
        if e.video is not None:
            rel = os.path.relpath(e.video, out)
            h.append(f"<p>video: <a href='{html.escape(rel)}'>{html.escape(rel)}</a></p>")
        if e.name in joint_figs:
            h.append(_img(out, joint_figs[e.name]))
        if e.name in sheets:
            h.append(f"<h3>MuJoCo contact sheet</h3>{_img(out, sheets[e.name])}")
    if figs:
        h.append("<h2>End-effector trajectories</h2>")
        h += [_img(out, f) for f in figs]
    else:
        h.append("<p class='note'>No trajectory plots: the run has no targets.csv / ee.csv.</p>")
    h.append("</body></html>")
    (out / "index.html").write_text("\n".join(h), encoding="utf-8")

    # markdown
    md = [f"# {title}", "", f"Run directory `{run}` · robot **{robot_txt}** · retargeters: {names}", "",
          "## Comparison", "", _md_table(header, rows), ""]
    for e in entries:
        md += [f"## {e.name}", "", _md_table(["metric", "value"], detail_rows(e)), ""]
        if e.video is not None:
            md += [f"Video: [{e.video.name}]({os.path.relpath(e.video, out)})", ""]
        if e.name in joint_figs:
            md += [f"![{joint_figs[e.name].title}]({joint_figs[e.name].file})", ""]
        if e.name in sheets:
            md += [f"![{sheets[e.name].title}]({sheets[e.name].file})", ""]
    if figs:
        md += ["## End-effector trajectories", ""] + [f"![{f.title}]({f.file})\n" for f in figs]
    (out / "report.md").write_text("\n".join(md), encoding="utf-8")
    return out / "index.html"


def cmd_report(args: argparse.Namespace) -> int:
    path = write_report(args.run_dir, args.out)
    print(f"wrote {path} and {path.with_name('report.md')}")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("report", help="HTML and markdown report of a run's outputs (tables, plots, contact sheets)")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a files sink's output folder, e.g. out/quickstart")
    p.add_argument("--out", metavar="REPORT_DIR", help="where to write index.html and report.md (default RUN_DIR/report)")
    p.set_defaults(func=cmd_report)
