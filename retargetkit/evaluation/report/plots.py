"""The report's figures (matplotlib, Agg backend, imported when a figure is drawn)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from retargetkit.evaluation.report.run import EE_ROLES, RunEntry

COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf"]
#: retargeters often agree closely: each gets its own dash pattern so that overlapping lines stay visible
STYLES = [dict(ls="-", lw=2.4, alpha=0.75), dict(ls="--", lw=1.5), dict(ls=":", lw=1.8), dict(ls="-.", lw=1.3)]


def _style(i: int) -> dict:
    return dict(color=COLORS[i % len(COLORS)], **STYLES[i % len(STYLES)])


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


#: names a root target may have in targets.csv (the robot's pelvis frame first)
ROOT_TARGETS = ("pelvis", "root")


def root_target(entries: list[RunEntry], robot=None):
    """``(name, times, (T, 3))`` of the scaled-human root target in a targets.csv, or None."""
    names = list(ROOT_TARGETS)
    if robot is not None and getattr(robot, "base_body", None):
        names += [f for f, spec in robot.frames.items() if spec.body == robot.base_body and f not in names]
    for e in entries:
        for n in names:
            if e.targets is not None and e.targets.get(n) is not None:
                return n, e.targets.times, e.targets.get(n)
    return None


def plot_root(entries: list[RunEntry], robot, path: Path) -> bool:
    """Top view of each floating-base robot's root path (joints.csv) against the scaled-human root
    target (targets.csv's pelvis, where it has one; else the head target and each robot's head)."""
    have = [e for e in entries if e.root_pos is not None and len(e.root_pos)]
    if not have:
        return False
    plt = _pyplot()
    xy = np.concatenate([e.root_pos[:, :2] for e in have])
    span = np.ptp(xy, axis=0) + 1.0
    fig, ax = plt.subplots(figsize=(9, float(np.clip(9 * span[1] / span[0], 3.4, 7.0))))  # a long walk: a wide one
    target = root_target(entries, robot)
    if target is not None:
        ax.plot(target[2][:, 0], target[2][:, 1], color="black", ls=(0, (1, 1)), lw=1.6,
                label="human root (scaled target)", zorder=5)
        title = "root path, top view: robot vs the scaled-human root target (m)"
    else:
        frame = _role_frame("head", robot)
        head = next((e for e in entries if e.targets is not None and e.targets.get(frame) is not None
                     and e.ee is not None and e.ee.get("head") is not None), None)
        if head is not None:
            tgt = head.targets.get(_role_frame("head", robot))
            ax.plot(tgt[:, 0], tgt[:, 1], color="black", ls=(0, (1, 1)), lw=1.4, label="human head (scaled target)",
                    zorder=5)
        title = "root path, top view (m; targets.csv has no root target" + (": head target for reference)"
                                                                            if head is not None else ")")
    for i, e in enumerate(have):
        st = _style(i)
        p = e.root_pos
        ax.plot(p[:, 0], p[:, 1], label=f"{e.name} root", **st)
        ax.plot(p[0, 0], p[0, 1], "o", color=st["color"], ms=6)
        ax.plot(p[-1, 0], p[-1, 1], "s", color=st["color"], ms=6)
        if target is None and e.ee is not None and e.ee.get("head") is not None:
            h = e.ee.get("head")
            ax.plot(h[:, 0], h[:, 1], color=st["color"], lw=0.8, alpha=0.6, label=f"{e.name} head")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.set_title(title + "; o start, \u25a1 end", fontsize=10)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True
