"""Robot motion sets for training: IK of the robot-source clips plus smooth random joint motions.

Configuration (``retargetkit robot-data CONFIG.yaml``; all keys but ``out`` optional)::

    robot: torobo
    out: runs/robot_data/torobo          # written here (git-ignored runs/)
    human_dir: ../shared/data/human/bandai2
    profile: bandai
    split: null                          # default: the bundled splits/bandai2.json
    ik:
      enabled: true
      retargeter: mink
      config: {}                         # the retargeter's own settings
      max_clips: null                    # cap, for quick runs
    random:
      clips: 60                          # number of random clips
      seconds: 8.0
      fps: 30.0
      seed: 0
      velocity_scale: 0.5                # fraction of each joint's velocity limit (peak)
      margin: 0.05                       # rad kept away from the joint limits
      home_fraction: 0.5                 # knots drawn near home (Gaussian) vs uniform in range
      home_sigma: 0.25                   # std of the near-home knots, fraction of the range

Output: ``out/ik/<clip>/`` and ``out/random/<clip>/`` each with
``joints.csv`` (the public ``time,<joint...>`` contract) and ``motion.bvh`` on
the robot's intermediate skeleton, plus ``out/manifest.json``. Existing clips
are kept, so an interrupted run resumes.

Random motions: every joint moves on its own through random knots with
minimum-jerk segments (zero velocity and acceleration at the knots); each
segment lasts ``1.875 * |dq| / (velocity_scale * v_max)`` (the peak speed of a
minimum-jerk segment is 1.875 times its mean), so the velocity limits hold
by construction and the positions stay within the limits minus ``margin``.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from retargetkit.config import Checker, Config

from .config import FileRecipe
from retargetkit.errors import ConfigError
from retargetkit.trajectory import JointTrajectory

def min_jerk(s: np.ndarray) -> np.ndarray:
    return s ** 3 * (10 - 15 * s + 6 * s ** 2)


def random_joint_motion(lo: np.ndarray, hi: np.ndarray, vmax: np.ndarray, home: np.ndarray, n_frames: int,
                        fps: float, rng: np.random.Generator, velocity_scale: float = 0.5, margin: float = 0.05,
                        home_fraction: float = 0.5, home_sigma: float = 0.25) -> np.ndarray:
    """``(n_frames, n)`` smooth joint values within ``[lo + margin, hi - margin]`` and ``velocity_scale * vmax``."""
    n = len(lo)
    a = lo + margin
    b = np.maximum(hi - margin, a)
    t = np.arange(n_frames) / fps
    q = np.empty((n_frames, n))
    for j in range(n):
        def knot():
            if rng.random() < home_fraction:
                return float(np.clip(home[j] + rng.normal() * home_sigma * (b[j] - a[j]), a[j], b[j]))
            return float(rng.uniform(a[j], b[j]))

        cur = float(np.clip(home[j] + rng.normal() * 0.1 * (b[j] - a[j]), a[j], b[j]))
        t0 = 0.0
        k = 0
        while k < n_frames:
            nxt = knot()
            dq = nxt - cur
            dur = max(1.875 * abs(dq) / (velocity_scale * vmax[j]), 0.3)
            hold = rng.uniform(0.0, 0.5)
            # frames of this segment, then the hold at the new knot
            while k < n_frames and t[k] < t0 + dur:
                q[k, j] = cur + dq * min_jerk(np.array((t[k] - t0) / dur))
                k += 1
            while k < n_frames and t[k] < t0 + dur + hold:
                q[k, j] = nxt
                k += 1
            cur = nxt
            t0 += dur + hold
    return q


def _write_clip(folder: Path, robot, traj: JointTrajectory, fps: float) -> None:
    from retargetkit.formats.bvh import write_bvh
    from retargetkit.formats.runfolder import write_joints_csv

    tmp = folder.with_name(folder.name + ".partial")
    tmp.mkdir(parents=True, exist_ok=True)
    write_joints_csv(tmp / "joints.csv", traj)
    write_bvh(robot.trajectory_motion(traj, fps), tmp / "motion.bvh")
    if folder.exists():
        import shutil

        shutil.rmtree(folder)
    tmp.rename(folder)


def load_robot_trajectories(root: str | Path, robot) -> tuple[list[JointTrajectory], list[str]]:
    """Every ``joints.csv`` under ``root``, its joints in the robot's order (with its root pose, if any)."""
    from retargetkit.formats.runfolder import read_joints_csv

    trajs, names = [], []
    for csv in sorted(Path(root).glob("*/*/joints.csv")):
        traj = read_joints_csv(csv)
        idx = [traj.joint_names.index(n) for n in robot.joint_names]
        trajs.append(JointTrajectory(tuple(robot.joint_names), traj.times, traj.q[:, idx],
                                     root_pos=traj.root_pos, root_quat=traj.root_quat))
        names.append(f"{csv.parent.parent.name}/{csv.parent.name}")
    return trajs, names


def load_robot_clips(root: str | Path, robot) -> tuple[list[np.ndarray], list[str]]:
    """Every ``joints.csv`` under ``root`` as ``(T, n)`` arrays in the robot's joint order."""
    trajs, names = load_robot_trajectories(root, robot)
    return [t.q for t in trajs], names


@dataclass
class IKClips(Config):
    """``ik:`` the robot-source clips of the split retargeted by ``retargeter`` with ``config``."""

    enabled: bool = True
    retargeter: str = "mink"
    config: dict[str, Any] = field(default_factory=dict)
    max_clips: int | None = None


@dataclass
class RandomClips(Config):
    """``random:`` smooth random joint motions (module docstring). ``clips`` and ``seed`` are read as
    numbers and their whole part is used."""

    clips: float = field(default=60, metadata={"minimum": 0})
    seconds: float = field(default=8.0, metadata={"minimum": 0.5})
    fps: float = field(default=30.0, metadata={"minimum": 1.0})
    seed: float = 0
    velocity_scale: float = field(default=0.5, metadata={"minimum": 0.01, "maximum": 1.0})
    margin: float = field(default=0.05, metadata={"minimum": 0.0})
    home_fraction: float = field(default=0.5, metadata={"minimum": 0.0, "maximum": 1.0})
    home_sigma: float = field(default=0.25, metadata={"minimum": 0.0})

    def check(self, c: Checker, context: Any = None) -> None:
        self.clips, self.seed = int(self.clips), int(self.seed)


@dataclass
class RobotDataConfig(FileRecipe, Config):
    """A ``retargetkit robot-data`` file (the module docstring)."""

    out: str
    robot: str = "torobo"
    human_dir: str | list = "../shared/data/human/bandai2"  # a folder or a list of folders
    profile: str = "bandai"
    split: Any = None
    ik: IKClips = field(default_factory=IKClips)
    random: RandomClips = field(default_factory=RandomClips)

    def record(self) -> dict[str, Any]:
        """The settings as written to ``manifest.json``."""
        d = self.to_dict()
        return {k: d[k] for k in ("robot", "out", "human_dir", "profile", "split", "ik", "random")}


def parse_config(path: str | Path, overrides: Sequence[str] = ()) -> RobotDataConfig:
    """Read and check a robot-data YAML, after ``--set`` ``overrides``."""
    return RobotDataConfig.load(path, overrides)


def resolve_config_path(p: str | None, base: str | Path) -> Path | None:
    """A config path: as given (absolute or relative to the current directory), else relative
    to the config's folder or a folder above it; None stays None."""
    if p is None:
        return None
    q = Path(p).expanduser()
    if q.is_absolute() or q.exists():
        return q
    for b in [Path(base), *Path(base).resolve().parents]:  # the config's folder, then the folders above it
        if (b / q).exists():
            return b / q
    return q


def build_robot_data(cfg: RobotDataConfig, progress: bool = True) -> dict:
    from tqdm import tqdm

    from retargetkit import registry
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.context import BuildContext
    from retargetkit.humans.profiles import with_profile
    from retargetkit.robots.bundle import get_robot

    from .data import DEFAULT_SPLIT, load_split

    robot = get_robot(cfg.robot)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {"robot": robot.name, "joint_names": list(robot.joint_names), "ik": {}, "random": {}}

    # (b) random smooth joint-space motions
    r = cfg.random
    rng = np.random.default_rng(r.seed)
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    n_frames = int(round(r.seconds * r.fps))
    frames = 0
    for i in tqdm(range(r.clips), desc="random motions", disable=not progress):
        q = random_joint_motion(lo, hi, robot.velocity_limits, robot.home, n_frames, r.fps, rng,
                                r.velocity_scale, r.margin, r.home_fraction, r.home_sigma)
        folder = out / "random" / f"random_{i:04d}"
        if not (folder / "joints.csv").exists():
            traj = JointTrajectory(robot.joint_names, np.arange(n_frames) / r.fps, q)
            _write_clip(folder, robot, traj, r.fps)
        frames += n_frames
    summary["random"] = {"clips": r.clips, "frames": frames}

    # (a) IK of the robot-source clips
    if cfg.ik.enabled:
        split = load_split(resolve_config_path(cfg.split, cfg.base) if cfg.split else DEFAULT_SPLIT)
        hd = cfg.human_dir
        human_dirs = [resolve_config_path(str(d), cfg.base) for d in ([hd] if isinstance(hd, str) else hd)]
        names = split["robot_source"]
        if cfg.ik.max_clips is not None:
            names = names[: int(cfg.ik.max_clips)]
        for human_dir in human_dirs:
            if not human_dir.is_dir():
                raise ConfigError(f"human clip folder {human_dir} not found", cfg.source, "human_dir")

        def locate(name: str) -> Path:
            from retargetkit.evaluation.splits import find_clip

            found = find_clip(name, human_dirs)
            if found is None:
                raise ConfigError(f"robot-source clip {name} is in none of {', '.join(map(str, human_dirs))}",
                                  cfg.source, "human_dir")
            return found
        retargeter = None
        frames, seconds = 0, 0.0
        for name in tqdm(names, desc="IK clips", disable=not progress):
            folder = out / "ik" / Path(name).stem
            if (folder / "joints.csv").exists():
                continue
            m = read_bvh(str(locate(name)))
            m = m.with_skeleton(with_profile(m.skeleton, cfg.profile))
            if retargeter is None:
                ctx = BuildContext(robot=robot, human=m.skeleton, fps=m.fps, key="ik")
                retargeter = registry.build("retargeter", cfg.ik.retargeter, dict(cfg.ik.config), ctx)
            t0 = time.perf_counter()
            traj = retargeter.retarget(m)
            seconds += time.perf_counter() - t0
            frames += traj.n_frames
            # a floating base's root pose is kept (the whole-body gan learns how the pelvis travels)
            _write_clip(folder, robot, JointTrajectory(traj.joint_names, traj.times, traj.q,
                                                       root_pos=traj.root_pos, root_quat=traj.root_quat), m.fps)
        summary["ik"] = {"clips": len(names), "new_frames": frames,
                         "ms_per_frame": 1000 * seconds / frames if frames else None,
                         "retargeter": cfg.ik.retargeter}
    with open(out / "manifest.json", "w") as f:
        json.dump({"config": cfg.record(), **summary}, f, indent=2)
    return summary
