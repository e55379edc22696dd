"""The report's tables: one comparison row per retargeter and one detailed table each, as text cells."""

from __future__ import annotations

import math
from typing import Any

from retargetkit.evaluation.metrics import physics_tracking
from retargetkit.evaluation.report.run import EE_ROLES, RunEntry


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
    limb_roles = [r for r in EE_ROLES if any(r in e.metrics.get("limb_relative_cm", {}) for e in entries)]
    hands = [r for r in ("left_hand", "right_hand")
             if any(r in e.metrics.get("hand_orientation_error_deg", {}) for e in entries)]
    cycle_any = any(_find_cycle(e.metrics) for e in entries)
    physics_any = any(physics_tracking(e.metrics) for e in entries)
    # the figures eval reports, the same for every retargeter, first; then each one's error against its own targets
    header = (["retargeter", "frames"] + [f"{r} limb-relative (cm, as eval)" for r in limb_roles]
              + [f"{r} orientation mean (deg)" for r in hands]
              + [f"{r} vs own targets mean / p95 (cm)" for r in roles] + [
        "joint-limit violations", "velocity violations (max ratio)", "jerk rms (rad/s³)",
        "self-collision frames", "compute (frames/s)"])
    if physics_any:
        header.append("physics tracking rms (rad)")
    if cycle_any:
        header.append("cycle error")
    rows = []
    for e in entries:
        m = e.metrics
        ee = m.get("ee_error_cm", {})
        row = [e.name, _fmt(m.get("frames", None if e.q is None else len(e.q)))]
        limb = m.get("limb_relative_cm", {})
        row += [_fmt(limb[r]) if r in limb else "–" for r in limb_roles]
        orient = m.get("hand_orientation_error_deg", {})
        row += [_fmt(orient[r]["mean"], 1) if r in orient else "–" for r in hands]
        for r in roles:
            row.append(f"{_fmt(ee[r]['mean'])} / {_fmt(ee[r]['p95'])}" if r in ee else "–")
        vel = m.get("velocity_limit_violations")
        ratio = m.get("max_velocity_ratio")
        row += [_fmt(m.get("joint_limit_violations")),
                f"{_fmt(vel)} ({_fmt(ratio)})" if vel is not None else "–",
                _fmt(m.get("jerk_rms"), 1), _fmt(m.get("self_collision_frames")), _fmt(m.get("compute_fps"), 0)]
        if physics_any:
            row.append(_fmt(physics_tracking(m).get("tracking_rms_rad"), 3))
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
    mj = physics_tracking(m)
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


# -- the whole body -------------------------------------------------------------------------------
def _whole_body(e: RunEntry) -> dict[str, Any]:
    wb = e.metrics.get("whole_body")
    return wb if isinstance(wb, dict) else {}


def _pct(v: Any) -> str:
    return "–" if not isinstance(v, (int, float)) or isinstance(v, bool) else f"{100.0 * v:.1f} %"


def _num(v: Any, scale: float = 1.0, digits: int = 2) -> str:
    return "–" if not isinstance(v, (int, float)) or isinstance(v, bool) else _fmt(float(v) * scale, digits)


def _travel(wb: dict[str, Any]) -> str:
    got, want = wb.get("root_travel_m"), wb.get("root_target_travel_m")
    if not isinstance(got, (int, float)):
        return "–"
    if not isinstance(want, (int, float)):
        return _num(got)
    ratio = f" ({100.0 * got / want:.0f} %)" if want > 1e-6 else ""
    return f"{_num(got)} / {_num(want)}{ratio}"


def _feet(wb: dict[str, Any]) -> list[str]:
    return list(wb.get("foot_error_cm", {})) or [f"{s}_foot" for s in wb.get("feet", {})]


def whole_body_rows(entries: list[RunEntry]) -> tuple[list[str], list[list[str]]] | None:
    """The whole-body comparison (one row per retargeter with a ``whole_body`` group in metrics.json:
    a floating-base run), or None when no retargeter has one."""
    have = [e for e in entries if _whole_body(e)]
    if not have:
        return None
    feet = list(dict.fromkeys(f for e in have for f in _feet(_whole_body(e))))
    header = ["retargeter", "foot sliding (contact frames > 1 cm/s)", "floating (contact frames > 2 cm up)",
              "penetration (frames > 1 cm below) / max depth (cm)", "root error mean / p95 (cm)",
              "root travel / target (m)"] + [f"{f.replace('_', ' ')} error mean / p95 (cm)" for f in feet]
    rows = []
    for e in have:
        wb = _whole_body(e)
        root = wb.get("root_error_m", {})
        row = [e.name, _pct(wb.get("foot_sliding_share")), _pct(wb.get("floating_share")),
               f"{_pct(wb.get('penetration_share'))} / {_num(wb.get('penetration_max_m'), 100.0)}",
               f"{_num(root.get('mean'), 100.0, 1)} / {_num(root.get('p95'), 100.0, 1)}", _travel(wb)]
        err = wb.get("foot_error_cm", {})
        row += [f"{_num(err[f].get('mean'), 1.0, 1)} / {_num(err[f].get('p95'), 1.0, 1)}" if f in err else "–"
                for f in feet]
        rows.append(row)
    return header, rows


def whole_body_detail_rows(e: RunEntry) -> list[list[str]]:
    """One retargeter's whole-body metrics, per foot too (empty for a fixed-base run)."""
    wb = _whole_body(e)
    if not wb:
        return []
    stats = lambda s, scale=1.0: " · ".join(f"{k} {_num(v, scale)}" for k, v in s.items()) or "–"
    rows = [["foot sliding share (contact frames, toe faster than 1 cm/s)", _pct(wb.get("foot_sliding_share"))],
            ["floating share (contact frames, sole more than 2 cm above the floor)", _pct(wb.get("floating_share"))],
            ["ground penetration share (frames, a geom more than 1 cm below the floor)",
             _pct(wb.get("penetration_share"))],
            ["ground penetration max depth (cm)", _num(wb.get("penetration_max_m"), 100.0)],
            ["root error vs the scaled-human root target (cm)", stats(wb.get("root_error_m", {}), 100.0)],
            ["root travel / target travel (m)", _travel(wb)]]
    for f, s in wb.get("foot_error_cm", {}).items():
        rows.append([f"{f.replace('_', ' ')} error relative to its hip (cm)", stats(s)])
    for side, f in wb.get("feet", {}).items():
        rows.append([f"{side} foot", f"contact frames {_fmt(f.get('contact_frames'))} · sliding "
                                     f"{_pct(f.get('sliding_share'))} (mean {_num(f.get('sliding_speed_mean'), 100.0)} "
                                     f"cm/s) · floating {_pct(f.get('floating_share'))}"])
    if "leg_scale" in wb:
        rows.append(["leg scale (robot / human)", _num(wb["leg_scale"], 1.0, 3)])
    return rows
