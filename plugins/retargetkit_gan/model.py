"""Everything derived from (robot, human upper body, model settings): domains, FK, networks, statistics.

Shared by the trainer and the retargeter so that both build exactly the
same network from a checkpoint's metadata.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Mapping

import numpy as np
import torch

from retargetkit.config import Checker, Config
from retargetkit.errors import CheckpointError

from .angles import JointMap
from .checkpoint import skeleton_hash
from .data import window_signs
from .domain import Kinematics, make_domain, slot_positions
from .losses import EndEffectorTable
from .network import Discriminators, Generators
from .topology import check_common_primal


@dataclass
class ModelConfig(Config):
    """``model:`` of a training file, and ``model`` in a checkpoint's metadata (the network it holds).

    ``window`` frames per window (divisible by 2^len(pools)), ``kernel`` temporal kernel, one
    ``pools`` entry (``pair`` / ``collapse``) per encoder level, ``static_scale`` weight of the static
    input, ``root``: ``none``, ``window`` (human root channels relative to the window's first frame;
    the fixed-base robot has none) or ``velocity`` (both domains: the pelvis's velocity and turn,
    :mod:`.root`), ``body``: ``upper`` (head and arms on a fixed base) or ``whole`` (legs and feet too,
    a floating-base robot; needs ``root: velocity``), ``fps`` the model's frame rate."""

    window: int = 64
    kernel: int = 15
    pools: tuple[str, ...] = ("pair", "pair", "collapse")
    static_scale: float = 1.0
    root: str = field(default="none", metadata={"choices": ("none", "window", "velocity")})
    body: str = field(default="upper", metadata={"choices": ("upper", "whole")})
    fps: float = 30.0

    def check(self, c: Checker, context: Any = None) -> None:
        if self.window % (2 ** len(self.pools)) != 0:
            raise c.error(f"{self.window} must be divisible by 2^{len(self.pools)}", c.key_of("window"))
        if (self.body == "whole") != (self.root == "velocity"):
            raise c.error(f"body: {self.body} goes with root: {'velocity' if self.body == 'whole' else 'none or window'}"
                          f" (got root: {self.root})", c.key_of("root"))

    @property
    def whole(self) -> bool:
        """The whole body: legs, feet and a travelling, turning root in both domains."""
        return self.body == "whole"

    def to_dict(self) -> dict:
        d = asdict(self)
        d["pools"] = list(self.pools)
        return d


def window_root(x: torch.Tensor, n_slots: int, root_mode: str) -> torch.Tensor:
    """``root: window``: make the global slot's horizontal position relative to the window's first frame."""
    if root_mode != "window":
        return x
    g = slice(4 * (n_slots - 1), 4 * (n_slots - 1) + 3)
    x = x.clone()
    x[:, g] = x[:, g] - x[:, g][:, :, :1] * torch.tensor([1.0, 0.0, 1.0], device=x.device)[:, None]
    return x


class GANSetup:
    def __init__(self, robot, upper, cfg: ModelConfig, device="cpu", with_discriminators: bool = True):
        self.robot = robot
        self.upper = upper
        self.cfg = cfg
        self.device = torch.device(device)
        inter = robot.intermediate
        if cfg.whole and not getattr(robot, "floating_base", False):
            raise CheckpointError(f"a whole-body gan needs a floating-base robot; {robot.name!r} has a fixed base")
        self.dom_h = make_domain("human", upper.skeleton, cfg.pools, root_mode=cfg.root, real_joints=upper.real_joints,
                                 feet=cfg.whole)
        self.dom_r = make_domain("robot", inter.skeleton, cfg.pools, axes=inter.axis,
                                 root_mode=cfg.root if cfg.whole else "none", feet=cfg.whole)
        check_common_primal(self.dom_h.hierarchy, self.dom_r.hierarchy)
        #: the robot's edges leaving the root (they carry the floating base's tilt in the whole body)
        self.root_edges = [k for k, (a, _) in enumerate(self.dom_r.edges) if a == 0]
        n_layers = len(cfg.pools)
        self.G = Generators(self.dom_h.hierarchy, self.dom_r.hierarchy, n_layers, cfg.kernel, cfg.static_scale).to(self.device)
        self.D = (Discriminators(self.dom_h.hierarchy, self.dom_r.hierarchy, n_layers, cfg.kernel, cfg.window).to(self.device)
                  if with_discriminators else None)
        self.kin = {"h": Kinematics(self.dom_h).to(self.device), "r": Kinematics(self.dom_r).to(self.device)}
        self.ee = {"h": EndEffectorTable(self.dom_h, self.device), "r": EndEffectorTable(self.dom_r, self.device)}
        self.jmap = JointMap(robot, self.dom_r)
        f = lambda a: torch.tensor(a, dtype=torch.float32, device=self.device)[None]
        self.offsets = {"h": f(self.dom_h.static_input()), "r": f(self.dom_r.static_input())}
        self.stats: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}

    # -- statistics ------------------------------------------------------------------
    def set_stats(self, key: str, mean, std) -> None:
        t = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32, device=self.device)
        self.stats[key] = (t(mean), t(std))

    def normalise(self, key: str, x):
        m, s = self.stats[key]
        return (x - m[:, None]) / s[:, None]

    def denormalise(self, key: str, x):
        m, s = self.stats[key]
        return x * s[:, None] + m[:, None]

    def statics(self, key: str, batch: int):
        return self.G.statics("human" if key == "h" else "robot", self.offsets[key].expand(batch, -1))

    # -- inputs ------------------------------------------------------------------------
    def human_windows(self, windows) -> torch.Tensor:
        """``(N, T, C)`` raw human feature windows -> normalised network input ``(N, C, T)``
        (per-window sign rule, ``root: window`` rebasing)."""
        S = self.dom_h.n_slots
        x = np.stack([window_signs(w, S) for w in windows]).transpose(0, 2, 1).astype(np.float32)
        x = torch.from_numpy(np.ascontiguousarray(x)).to(self.device)
        return self.normalise("h", window_root(x, S, self.cfg.root))

    def clip_windows(self, clips) -> tuple[torch.Tensor, torch.Tensor]:
        """Non-overlapping windows of raw human clips ``(T, C)`` (the last of each padded with its
        last frame) as network input, and a ``(N, window)`` mask of the real frames."""
        W = self.cfg.window
        wins, valid = [], []
        for f in clips:
            for a in range(0, len(f), W):
                w = f[a:a + W]
                valid.append(len(w))
                wins.append(w if len(w) == W else np.concatenate([w, np.repeat(w[-1:], W - len(w), 0)]))
        mask = torch.zeros(len(wins), W, device=self.device)
        for i, n in enumerate(valid):
            mask[i, :n] = 1.0
        return self.human_windows(wins), mask

    def root_channels(self, key: str, x_norm):
        """``(B, T, 4)`` the global slot's raw channels of normalised features (:mod:`.root` for the whole body)."""
        y = self.denormalise(key, x_norm)
        B, _, T = y.shape
        return y.reshape(B, -1, 4, T)[:, -1].permute(0, 2, 1)

    def leg_length(self, key: str) -> float:
        """The whole body's leg length (m, hip to ankle at rest) of a domain: the left foot's limb."""
        dom = self.dom_h if key == "h" else self.dom_r
        return next(e.length for e in dom.end_effectors if e.role == "left_foot")

    # -- kinematics --------------------------------------------------------------------
    def positions(self, key: str, x_norm, project: bool = False):
        return self.kin[key](self.denormalise(key, x_norm), project=project)

    def slot_positions(self, key: str, pos):
        return slot_positions(self.dom_h if key == "h" else self.dom_r, pos)

    # -- inference ---------------------------------------------------------------------
    def human_to_robot(self, x_h):
        """Normalised human windows -> normalised robot windows (raw decoder output)."""
        B = x_h.shape[0]
        z = self.G.human.encoder(x_h, self.statics("h", B))
        return self.G.robot.decoder(z, self.statics("r", B))

    def robot_to_human(self, x_r):
        B = x_r.shape[0]
        z = self.G.robot.encoder(x_r, self.statics("r", B))
        return self.G.human.decoder(z, self.statics("h", B))

    def feasible_robot(self, x_r):
        """What the robot would execute: twist angles, into the range, clamped; back to normalised features.

        Returns ``(x_r_feasible, angles (B, T, n), fraction of joint-frames beyond the limits before clamping)``.
        """
        kin = self.kin["r"]
        q, _ = kin.quats(self.denormalise("r", x_r))
        raw = self.jmap.torch_angles_unclamped(q)
        lo = torch.as_tensor(self.jmap.lo, dtype=raw.dtype, device=raw.device)
        hi = torch.as_tensor(self.jmap.hi, dtype=raw.dtype, device=raw.device)
        beyond = ((raw < lo - 1e-6) | (raw > hi + 1e-6)).float().mean()
        ang = torch.minimum(torch.maximum(raw, lo), hi)
        root = self.robot_root(x_r) if self.cfg.whole else None
        return self.robot_features(ang, root)[0], ang, beyond

    def robot_root(self, x_r):
        """The floating base of normalised robot features: its tilt (the first root edge's unit
        quaternion, ``(B, T, 4)``) and root channels ``(B, T, 4)`` (:mod:`.root`)."""
        q, _ = self.kin["r"].quats(self.denormalise("r", x_r))
        return q[:, :, self.root_edges[0]], self.root_channels("r", x_r)

    def robot_features(self, angles, root=None):
        """Joint values ``(B, T, n)`` -> normalised robot features ``(B, C, T)`` and edge quaternions
        ``(B, T, E, 4)``; ``root``: the floating base's ``(tilt (B, T, 4), channels (B, T, 4))`` (the whole
        body; :meth:`robot_root`), else the root edges stay the identity and the channels zero."""
        eq = self.jmap.torch_edge_quats(angles, self.kin["r"].E)
        B, T = eq.shape[:2]
        g = eq.new_zeros(B, T, 1, 4)
        if root is not None:
            tilt, ch = root
            eq = eq.clone()
            eq[:, :, self.root_edges] = tilt[:, :, None]
            g = ch[:, :, None]
        feat = torch.cat([eq, g], dim=2).reshape(B, T, -1).permute(0, 2, 1)
        return self.normalise("r", feat), eq

    # -- identity ----------------------------------------------------------------------
    def identity_meta(self) -> dict:
        inter = self.robot.intermediate
        hs = self.upper.skeleton
        return {
            "robot": self.robot.name,
            "robot_joint_names": list(self.robot.joint_names),
            "robot_skeleton": {
                "names": list(inter.skeleton.names),
                "hash": skeleton_hash(inter.skeleton, inter.axis, inter.robot_joint),
            },
            "human_skeleton": {
                "names": list(hs.names),
                "hash": skeleton_hash(hs),
                "profile": hs.profile,
                "units": hs.units,
                "roles": dict(hs.roles),
                "end_effectors": dict(hs.end_effectors),
                "upper_body": self.upper.metadata(),
            },
            "model": self.cfg.to_dict(),
        }


def check_identity(meta: Mapping, robot, path: str = "") -> None:
    """Refuse a checkpoint made for another robot or robot skeleton (:class:`CheckpointError`)."""
    inter = robot.intermediate
    if meta.get("robot") != robot.name:
        raise CheckpointError(f"{path}: checkpoint is for robot {meta.get('robot')!r}, not {robot.name!r}")
    want = skeleton_hash(inter.skeleton, inter.axis, inter.robot_joint)
    got = meta.get("robot_skeleton", {}).get("hash")
    if got != want:
        raise CheckpointError(
            f"{path}: checkpoint was trained on another intermediate skeleton of {robot.name!r} "
            f"(hash {got}, this bundle {want}); retrain or use the matching bundle"
        )
    if list(meta.get("robot_joint_names", [])) != list(robot.joint_names):
        raise CheckpointError(f"{path}: checkpoint's robot joints differ from bundle {robot.name!r}")
