"""`retargetkit robot init` + `robot check` on every robot description at hand: time to draft, the
skeleton's FK error against the model, and the IK's limb-relative hand error on the demo clip.

    python benchmarks/robot_init.py [--json] [--models M.xml ...]

Models: Torobo's MJCF, the shared Unitree G1 MJCF and URDF (skipped when ../shared is absent),
and the synthetic humanoids of tests/synthetic_robots.py, plus any ``--models``. A legged model is
drafted twice: the whole body on a floating base (the default) and ``--upper-body``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
sys.path.insert(0, str(ROOT / "tests"))


def models(extra: list[str]) -> list[tuple[str, Path | str, bool]]:
    """(name, MJCF/URDF path or MJCF text, legged)."""
    from synthetic_robots import Humanoid

    out: list[tuple[str, Path | str, bool]] = [("torobo", ROOT / "robots/torobo/retargetkit_robot_torobo/torobo.xml", False)]
    for name, rel in (("g1_mjcf", "reference/unitree_g1/g1_mocap_29dof.xml"),
                      ("g1_urdf", "reference/unitree_g1/g1_custom_collision_29dof.urdf")):
        if (SHARED / rel).is_file():
            out.append((name, SHARED / rel, True))
        else:
            print(f"skipped {name}: {SHARED / rel} not found", file=sys.stderr)
    for h in (Humanoid(arm_dof=4), Humanoid(arm_dof=5, waist=1), Humanoid(arm_dof=6, waist=0, head=0, legs=False, floating=False),
              Humanoid(opaque_names=True, rotated_frames=True, elbow_straight_at_zero=False, missing_mesh=True),
              Humanoid(leg_dof=6, toe=True, foot_geom="box"), Humanoid(leg_dof=6, foot_geom="none", floating=False, foot_tilt=0.2)):
        out.append((f"synthetic_{h.name()}", h.xml(), h.legs))
    out += [(Path(m).stem.replace("-", "_").lower(), Path(m), True) for m in extra]
    return out


def drafts(extra: list[str]) -> list[tuple[str, Path | str, bool]]:
    """(row name, source, upper_body): each model, and a legged one with ``--upper-body`` too."""
    out = []
    for name, src, legged in models(extra):
        out.append((name, src, False))
        if legged:
            out.append((f"{name} --upper-body", src, True))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--models", nargs="*", default=[])
    args = ap.parse_args()
    from retargetkit.robots.generator.package import draft_bundle, write_bundle
    from retargetkit.testing import check_robot_bundle

    rows = []
    for name, src, upper_body in drafts(args.models):
        with tempfile.TemporaryDirectory() as tmp:
            if isinstance(src, str):
                (Path(tmp) / "model.xml").write_text(src)
                src = Path(tmp) / "model.xml"
            t0 = time.perf_counter()
            try:
                draft = draft_bundle(src, "bench", upper_body=upper_body)
                out = write_bundle(draft, Path(tmp) / "bundle")
            except Exception as e:  # a failed draft is a row of the table, not the end of it
                rows.append({"model": name, "init_s": None, "ok": False, "error": " ".join(str(e).split())})
                continue
            t_init = time.perf_counter() - t0
            t0 = time.perf_counter()
            report = check_robot_bundle(out, seconds=6.0, strict=False)
            n = report.numbers
            rows.append({
                "model": name, "init_s": round(t_init, 2), "check_s": round(time.perf_counter() - t0, 1), "ok": report.ok,
                "base": "floating" if draft.whole_body else "fixed",
                "joints": len(draft.robot_yaml["intermediate_skeleton"]["tpose"]),
                "fk_error_mm": round(n.get("fk_error_mm", float("nan")), 4),
                **{f"{ik}_hands_cm": [round(n.get(f"{ik}.limb_error_cm.{r}", float("nan")), 1) for r in ("left_hand", "right_hand")]
                   for ik in ("mink", "placo")},
                "failed": [f"{c.name}: {c.detail}" for c in report.failures],
            })
    if args.json:
        print(json.dumps({"rows": rows}, indent=1))
        return 0
    print(f"{'model':<64} {'base':<8} {'init s':>6} {'check s':>7} {'joints':>6} {'FK mm':>7}  mink hands cm  placo hands cm  ok")
    for r in rows:
        if r["init_s"] is None:
            print(f"{r['model']:<64} init failed: {r['error']}")
            continue
        print(f"{r['model']:<64} {r['base']:<8} {r['init_s']:>6.2f} {r['check_s']:>7.1f} {r['joints']:>6} {r['fk_error_mm']:>7.4f}  "
              f"{r['mink_hands_cm'][0]:>5.1f} / {r['mink_hands_cm'][1]:<5.1f}  {r['placo_hands_cm'][0]:>5.1f} / {r['placo_hands_cm'][1]:<5.1f}   "
              f"{'yes' if r['ok'] else 'NO: ' + '; '.join(r['failed'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
