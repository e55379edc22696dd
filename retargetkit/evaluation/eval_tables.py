"""The result of ``retargetkit eval`` as text: strict JSON (:func:`to_json`) and the table (:func:`format_table`)."""

from __future__ import annotations

import math
from typing import Any, Mapping


def to_json(result: Mapping[str, Any]) -> str:
    """The result as strict JSON: non-finite numbers (a retargeter that produced NaN) become null."""
    import json

    def clean(v: Any) -> Any:
        if isinstance(v, float):
            return v if math.isfinite(v) else None
        if isinstance(v, Mapping):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v

    return json.dumps(clean(result), indent=1, allow_nan=False)


def _f(v: float | None, fmt: str = "{:.1f}") -> str:
    return "-" if v is None else fmt.format(v)


def format_table(result: Mapping[str, Any]) -> str:
    """The paper's Table I layout: rows = retargeters, columns = head / L hand / R hand, plus the rest;
    with several subsets, one block per subset (e.g. in-distribution ``test`` next to ``unseen``)."""
    h = result["human"]
    blocks: list[tuple[str, int, dict[str, Mapping[str, Any]]]] = []
    if h.get("subsets"):
        for sub, names in h["subsets"].items():
            blocks.append((f"subset {sub}: {len(names)} clips", len(names),
                           {n: r["subsets"][sub] for n, r in result["retargeters"].items()}))
    else:
        blocks.append((f"{len(h['clips'])} clips", len(h["clips"]),
                       {n: r["summary"] for n, r in result["retargeters"].items()}))
    lines: list[str] = []
    for title, _, sums in blocks:
        frames = next(iter(sums.values()))["frames"] if sums else 0
        lines += [f"{title} ({frames} frames) from {', '.join(h.get('dirs') or [h['dir']])} onto {result['robot']}",
                  f"{'':<12} {'ee error vs human (cm)':^22}  {'ee vs IK targets (cm)':^22}  {'hand deg':^11}"
                  f"  {'cycle':>6}  {'limit':>6}  {'vel.':>6}  {'vel.':>5}  {'self-':>6}  {'jerk':>8}  {'ms per':>6}",
                  f"{'retargeter':<12} {'head':>6} {'L hand':>7} {'R hand':>7}  {'head':>6} {'L hand':>7} {'R hand':>7}"
                  f"  {'L':>5} {'R':>5}  {'mm':>6}  {'viol.':>6}  {'viol.':>6}  {'feas.':>5}  {'coll.':>6}"
                  f"  {'rad/s^3':>8}  {'frame':>6}"]
        for name, s in sums.items():
            ee, tg, ori = s["ee_error_cm"], s["ee_target_error_cm"], s.get("hand_orientation_error_deg", {})
            feas = s.get("velocity_feasible_share")
            lines.append(
                f"{name:<12} {_f(ee.get('head')):>6} {_f(ee.get('left_hand')):>7} {_f(ee.get('right_hand')):>7}"
                f"  {_f(tg.get('head')):>6} {_f(tg.get('left_hand')):>7} {_f(tg.get('right_hand')):>7}"
                f"  {_f(ori.get('left_hand'), '{:.0f}'):>5} {_f(ori.get('right_hand'), '{:.0f}'):>5}"
                f"  {_f(s['cycle_error_mm']):>6}  {s['joint_limit_violations']:>6}  {s['velocity_limit_violations']:>6}"
                f"  {_f(None if feas is None else 100 * feas, '{:.0f}%'):>5}"
                f"  {s['self_collision_frames']:>6}  {s['jerk_rms']:>8.0f}"
                f"  {s['ms_per_frame']:>6.2f}")
        legged = {n: s for n, s in sums.items() if s.get("whole_body")}
        if legged:  # a floating base: the feet, the floor, the root
            lines.append(f"{'':<12} {'feet vs human (cm)':^15}  {'sliding':>7}  {'floating':>8}  {'below floor':>11}"
                         f"  {'root err':>8}")
            for name, s in legged.items():
                fe, w = s.get("foot_error_cm", {}), s["whole_body"]
                lines.append(f"{name:<12} {_f(fe.get('left_foot')):>7} {_f(fe.get('right_foot')):>7}"
                             f"  {100 * w['foot_sliding_share']:>6.1f}%  {100 * w['floating_share']:>7.1f}%"
                             f"  {100 * w['penetration_share']:>10.1f}%  {100 * w['root_error_m']:>6.1f}cm")
        lines.append("")
    lines.append("ee error: limb-relative (each end effector from its limb base, limb-length scaled, one rotation);"
                 " ee vs IK targets: head/palm frames vs each retargeter's own targets (else the scaled-human ones);"
                 " hand deg: hand orientation vs the human hand's (mean); cycle: human -> robot -> human"
                 " (retargeters that can reconstruct); violations in joint-frames; vel. feas.: frames with no joint"
                 " at its velocity limit; self-coll. in frames; feet (a floating base): ankles from the hips, limb-relative;"
                 " sliding: contact frames with the toes moving > 1 cm/s; floating: contact soles > 2 cm above the floor;"
                 " below floor: frames with a geom > 1 cm below it; root err: the pelvis against its scaled target")
    return "\n".join(lines)


__all__ = ["format_table", "to_json"]
