"""The report's documents: ``index.html`` (self-contained, images inline) and ``report.md`` (PNG files beside it)."""

from __future__ import annotations

import base64
import html
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from retargetkit.evaluation.report.plots import plot_ee, plot_error, plot_joints, plot_root
from retargetkit.evaluation.report.run import EE_ROLES, find_robot, load_run
from retargetkit.evaluation.report.tables import detail_rows, summary_rows, whole_body_detail_rows, whole_body_rows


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


WHOLE_BODY_NOTE = ("A floating base's metrics (metrics.json's whole_body group): foot sliding and floating count the "
                   "frames a human foot is in contact; penetration, the frames with any collision geom below the "
                   "floor (z = 0); the root and the feet (relative to their hips) are measured against the "
                   "scaled-human targets.")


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
    robot = find_robot(joint_union, floating=any(e.root_pos is not None for e in entries))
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
    root_fig = Figure("plot-root", "root path, top view: robot vs target", "root_path.png")
    if not plot_root(entries, robot, out / root_fig.file):
        root_fig = None
    header, rows = summary_rows(entries)
    whole = whole_body_rows(entries)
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
    if whole is not None or root_fig is not None:
        h.append("<h2 id='whole-body-metrics'>Whole body</h2>")
        if whole is not None:
            h += [_html_table(*whole, "whole-body", "metrics"), f"<p class='note'>{html.escape(WHOLE_BODY_NOTE)}</p>"]
        if root_fig is not None:
            h.append(_img(out, root_fig))
    for e in entries:
        h.append(f"<h2 id='retargeter-{html.escape(e.name)}'>{html.escape(e.name)}</h2>")
        h.append(_html_table(["metric", "value"], detail_rows(e), f"metrics-{e.name}", "metrics retargeter"))
        wb_rows = whole_body_detail_rows(e)
        if wb_rows:
            h.append("<h3>Whole body</h3>")
            h.append(_html_table(["metric", "value"], wb_rows, f"whole-body-{e.name}", "metrics retargeter whole-body"))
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
    if whole is not None or root_fig is not None:
        md += ["## Whole body", ""]
        if whole is not None:
            md += [_md_table(*whole), "", WHOLE_BODY_NOTE, ""]
        if root_fig is not None:
            md += [f"![{root_fig.title}]({root_fig.file})", ""]
    for e in entries:
        md += [f"## {e.name}", "", _md_table(["metric", "value"], detail_rows(e)), ""]
        wb_rows = whole_body_detail_rows(e)
        if wb_rows:
            md += ["### Whole body", "", _md_table(["metric", "value"], wb_rows), ""]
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
