"""Retargeter ``gan``: a trained CycleGAN checkpoint, offline and streaming.

Pipeline entry (all keys optional)::

    - type: gan
      checkpoint: runs/gan/torobo_bandai2/model.safetensors   # default: the bundle's shipped model for the
                             # input's profile (models/gan*.safetensors), else models/gan.safetensors
      device: cpu            # or auto / cuda
      stride: 32             # offline: window stride (frames at the model's fps)
      threads: 1             # torch intra-op threads (process-wide; null leaves torch's setting).
                             # 1 by default: batch-1 inference gains nothing from more, and on a busy
                             # 2-core machine 2 threads spin-wait (measured 192 ms vs 3.5 ms per window)
      stream: fast           # streaming step: fast (default) or reference (the plain full-window path)
      velocity_scale: 0.95   # joint speeds at most this fraction of the bundle's velocity limits
                             # (offline: zero-phase limiter; streaming: per model sample); 0 disables
      refine: true           # refinement at inference (retargetkit_gan.refine): a few gradient steps
                             # on the network's angles (cycle, limb-relative end effectors, MuJoCo
                             # self-collision distances, smoothness); false: the pure network; or a mapping
                             # of RefineConfig keys (steps, lr, cycle, limb, collision, ...)
      stream_refine: true    # the streaming step refines the newest frame too (limb, collision)

Offline (:meth:`GANRetargeter.retarget`): the clip is resampled to the
model's frame rate, cut into 64-frame windows every ``stride`` frames (a clip
shorter than a window is padded with its last frame), each window translated
human -> robot, and overlapping outputs blended with a triangular weight;
joint angles are then read frame by frame (twist about each declared axis,
unwrapped against the previous frame, clamped to the limits) and resampled
back to the clip's frames (with ``refine``, the angles are first refined at the
model's rate: :mod:`retargetkit_gan.refine`); finally every joint's speed is limited to
``velocity_scale`` x its velocity limit (mean of a forward and a backward
rate-limited pass, so no lag), as the IK retargeters' velocity limits do.

Streaming (:meth:`GANRetargeter.step`): a ring buffer of the last 64 frames
at the model's frame rate (filled with the first frame at start-up) is
translated at every new sample and only the latest output frame is used. The
kernels are non-causal, so the last frame is a boundary frame: expect some
jitter. ``stream: fast`` (default) computes exactly that with
:mod:`retargetkit_gan.fast` (features of the new frame only, constant parts
of the network precomputed, only the decoder frames the last output frame
depends on: about 0.6 ms per step on one thread of the 2-core dev machine with
warm caches, against about 5 ms); ``stream: reference``
runs the plain path (whole-window features, ``GANSetup.human_to_robot`` on
the window, ``JointMap.angles``). Both agree within 1e-4 rad (tested).

Per step: :meth:`_human_motion` (the hook for anything that maps the
incoming motion onto the model's human skeleton: :mod:`.inputs`) ->
:meth:`_frame_features` -> ring buffer -> :meth:`_latest_angles`.

The checkpoint must be for this robot and its intermediate skeleton
(:class:`~retargetkit.errors.CheckpointError` otherwise), and the human
skeleton must be of the model's layout, or of another profile with the roles
of the model's skeleton: then each motion is adapted onto it by roles
(:mod:`retargetkit_gan.inputs`, :mod:`retargetkit.humans.adapter`; e.g. mocopi input
to a Bandai model).

A whole-body model (``model.body: whole``, a floating-base robot) also gives the floating base
and holds the planted feet (:mod:`retargetkit_gan.whole_body`), offline and live; live, it runs the
plain path on the window (its root channels are not in the fast one), with causal contacts and
heading (:class:`retargetkit.retargeting.whole_body.WholeBodyStream`) and no upper-body refinement.
"""

from __future__ import annotations

import logging

from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from retargetkit.kinematics import rotations as rot
from retargetkit.errors import CheckpointError
from retargetkit.kinematics.motion import Motion
from retargetkit.retargeter import Retargeter
from retargetkit.robots.bundle import RobotBundle
from retargetkit.kinematics.skeleton import Skeleton
from retargetkit.trajectory import JointTrajectory

from . import checkpoint as ckpt
from .config import STREAM_MODES
from .refine import RefineConfig, Refiner
from .angles import limit_velocity
from .fast import FrameAngles, FrameFeatures, StreamNet
from .human import build_upper_body
from .inputs import HumanInput
from .model import GANSetup, ModelConfig, check_identity

log = logging.getLogger("retargetkit.gan")
SHIPPED_MODEL = ("models", "gan.safetensors")


def shipped_models(robot: RobotBundle) -> dict[str, Path]:
    """Human profile -> file of every GAN model the bundle ships (``models/gan*.safetensors``; the profile
    is read from the JSON metadata beside each, ``human_skeleton.profile``). ``gan.safetensors`` first."""
    import json

    folder = robot.root / SHIPPED_MODEL[0]
    files = sorted(folder.glob("gan*.safetensors"), key=lambda f: (f.name != SHIPPED_MODEL[1], f.name))
    out: dict[str, Path] = {}
    for f in files:
        try:
            meta = json.loads(f.with_suffix(".json").read_text(encoding="utf-8"))
            profile = meta["human_skeleton"]["profile"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            # no readable metadata: not offered by profile (it can still be named as checkpoint:)
            log.warning("gan: %s has no readable metadata beside it (%s); not offered for any profile", f, e)
            continue
        if isinstance(profile, str):
            out.setdefault(profile, f)
    return out


def default_checkpoint(robot: RobotBundle, human: Skeleton | None = None) -> Path | None:
    """The bundle's shipped model for ``human``: ``plugins.gan.checkpoint`` in robot.yaml if set; else the shipped
    model trained on ``human``'s profile (e.g. the mocopi model for mocopi input); else ``models/gan.safetensors``
    (other profiles are then adapted onto its skeleton by roles)."""
    g = robot.plugin_section("gan")
    if g.get("checkpoint"):
        return robot.root / str(g["checkpoint"])
    if human is not None and human.profile:
        match = shipped_models(robot).get(human.profile)
        if match is not None:
            return match
    p = robot.root.joinpath(*SHIPPED_MODEL)
    return p if p.is_file() else None


class GANRetargeter(Retargeter):
    required_roles = ("pelvis", "head", "left_hand", "right_hand")

    def __init__(self, robot: RobotBundle, human: Skeleton, checkpoint: str | Path, device: str = "cpu",
                 stride: int = 32, stream: str = "fast", velocity_scale: float = 0.95,
                 refine: RefineConfig | None = None, stream_refine: bool = True):
        super().__init__(robot, human)
        if stream not in STREAM_MODES:  # GANConfig checks a pipeline's; this is for code that builds one directly
            raise ValueError(f"stream must be one of {', '.join(STREAM_MODES)}, got {stream!r}")
        self.stream = stream
        self.vmax = float(velocity_scale) * np.asarray(robot.velocity_limits, dtype=np.float64)
        self.checkpoint = Path(checkpoint)
        dev = torch.device("cuda" if device == "auto" and torch.cuda.is_available() else ("cpu" if device == "auto" else device))
        tensors, meta = ckpt.load(self.checkpoint, "cpu")
        check_identity(meta, robot, str(self.checkpoint))
        # another profile than the model's (e.g. mocopi for a Bandai model) is adapted by roles
        self._input = HumanInput(human, meta, str(self.checkpoint))
        hmeta = meta.get("human_skeleton", {})
        ub = hmeta.get("upper_body", {})
        try:
            rest = np.asarray(ub["rest_rotations"], dtype=np.float64)
            self.upper = build_upper_body(self._input.skeleton, rest_rotations=rest, legs=bool(ub.get("legs", False)))
        except (KeyError, ValueError) as e:
            raise CheckpointError(f"{self.checkpoint}: the human skeleton does not fit this checkpoint ({e})") from None
        want = list(hmeta.get("names", []))
        if list(self.upper.skeleton.names) != want:
            raise CheckpointError(
                f"{self.checkpoint}: checkpoint was trained on human joints {', '.join(want)}; "
                f"this skeleton gives {', '.join(self.upper.skeleton.names)}"
            )
        self.cfg = ModelConfig.from_data(meta.get("model", {}), self.checkpoint, key="model")
        self.setup = GANSetup(robot, self.upper, self.cfg, dev, with_discriminators=False)
        ckpt.load_module_state("G", self.setup.G, tensors, str(self.checkpoint))
        try:
            for k, name in (("h", "human"), ("r", "robot")):
                self.setup.set_stats(k, tensors[f"stats.{name}.mean"].numpy(), tensors[f"stats.{name}.std"].numpy())
        except KeyError as e:
            raise CheckpointError(f"{self.checkpoint}: normalisation statistics missing ({e})") from None
        self.setup.G.eval()
        self.whole = None  # the whole body's targets (contacts, heading, start) and foot refinement
        if self.cfg.whole:
            from retargetkit.retargeting.targets import TargetBuilder
            from retargetkit.retargeting.whole_body import WholeBodyTargetBuilder

            from .whole_body import FootPlanter

            from retargetkit.retargeting.whole_body import WholeBodyStream

            self.whole = WholeBodyTargetBuilder(robot, human, TargetBuilder(robot, human, heading="per_frame"))
            self._wb_stream = WholeBodyStream(self.whole)  # the live step's causal targets
            self.planter = FootPlanter(robot)
            #: per frame, the share of the gap between the base's integrated path and the scaled human's
            #: that is closed (:func:`.whole_body.next_path`)
            self.path_pull = 0.05
        self.meta = meta
        self.window = self.cfg.window
        self.fps = float(self.cfg.fps)
        self.stride = max(1, min(int(stride), self.window))
        self.jmap = self.setup.jmap
        self.n_slots = self.setup.dom_h.n_slots
        # streaming fast path (constants derived once from the loaded weights)
        # (the whole body streams on the plain path: its root channels are not in the fast one)
        self._net = StreamNet(self.setup, self.window) if stream == "fast" and self.whole is None else None
        self._frame_angles = FrameAngles(self.jmap, self.setup.kin["r"].E)
        self._frame_feat: FrameFeatures | None = None
        self.refiner = (Refiner(self.setup, robot, refine, self.vmax if self.vmax.any() else None, self._input.skeleton)
                        if refine is not None else None)
        # (a whole body's live step: the upper body refined with the legs held, then the feet's refinement)
        self.stream_refine = bool(stream_refine and refine is not None and refine.stream_steps > 0)
        self._frame_refiner = self.refiner.frame_refiner() if self.stream_refine else None
        self.reset()

    # -- core --------------------------------------------------------------------------
    def _human_motion(self, motion: Motion) -> Motion:
        """The incoming motion on the skeleton ``self.upper`` was built from (adapted when its profile differs)."""
        return self._input(motion)

    def _features(self, motion: Motion) -> np.ndarray:
        """``(T, C)`` human features at the motion's own frame rate (sign-continuous)."""
        return self._source_features(self._human_motion(motion))

    def _source_features(self, src: Motion, root: np.ndarray | None = None) -> np.ndarray:
        """``(T, C)`` human features of a motion already on the model's source skeleton; ``root``: the whole
        body's root channels ``(T, 4)`` when the caller has them (None: from ``src``)."""
        hm = self.upper.convert(src)
        q = rot.make_continuous(hm.rotations)
        if self.cfg.whole:
            from .data import human_root_channels

            return self.setup.dom_h.features(q, human_root_channels(src, self.upper) if root is None else root)
        root = hm.root_translation - hm.root_translation[:1] * np.array([1.0, 0.0, 1.0])
        return self.setup.dom_h.features(q, root)

    @torch.no_grad()
    def _translate(self, windows: np.ndarray, with_root: bool = False):
        """``(N, T, C_h)`` raw human windows -> ``(N, T, E_r, 4)`` robot edge quaternions (``with_root``: and
        the robot's root channels ``(N, T, 4)``)."""
        s = self.setup
        x_r = s.human_to_robot(s.human_windows(windows))
        q, _ = s.kin["r"].quats(s.denormalise("r", x_r))
        q = q.cpu().numpy().astype(np.float64)
        if not with_root:
            return q
        return q, s.root_channels("r", x_r).cpu().numpy().astype(np.float64)

    def _frame_features(self, motion: Motion) -> np.ndarray:
        """``(C,)`` human features of the last frame of ``motion`` (streaming)."""
        if self.stream == "reference":
            return self._features(motion.slice(motion.n_frames - 1))[0]
        m = self._human_motion(motion)
        if self._frame_feat is None or not self._frame_feat.fits(m.skeleton):
            self._frame_feat = FrameFeatures(self.upper, self.setup.dom_h, m.skeleton)
        return self._frame_feat(m)

    def _latest_angles(self) -> np.ndarray:
        """``(n,)`` joint values of the ring buffer's window's last frame (streaming)."""
        window = self._ring[self._head:self._head + self.window]  # oldest first
        if self._net is None:
            return self._angles(self._translate(window[None])[0][-1:])[0]
        q, beyond = self._frame_angles(self._net(window), self._prev)
        return self._checked(q[None], beyond)[0]

    def _angles(self, quats: np.ndarray) -> np.ndarray:
        return self._checked(*self.jmap.angles(quats, self._prev))

    def _checked(self, q: np.ndarray, beyond: int) -> np.ndarray:
        """Count beyond-limit values; hold the previous value (or home) where a value is not finite."""
        self._beyond += beyond
        bad = ~np.isfinite(q)
        if bad.any():
            ref = self._prev if self._prev is not None else self.robot.home
            q = np.where(bad, ref, q)
        self._prev = q[-1].copy()
        return q

    def cycle_error_mm(self, motion: Motion, trajectory: JointTrajectory | None = None) -> float:
        """Cycle reconstruction error h -> r (executable) -> h of ``motion`` in mm (``retargetkit eval``):
        through ``trajectory`` (this retargeter's output, as executed) when given, else the network's own."""
        from .evaluate import cycle_error_mm

        return cycle_error_mm(self, motion, trajectory)

    # -- Retargeter API ----------------------------------------------------------------
    def reset(self, q0: np.ndarray | None = None) -> None:
        self._prev = None if q0 is None else np.clip(np.asarray(q0, dtype=np.float64), self.jmap.lo, self.jmap.hi)
        # ring buffer: each frame written twice, at i and i + window, so that the last
        # ``window`` frames are always the contiguous rows ``head .. head + window``
        self._ring: np.ndarray | None = None
        self._head = 0
        self._last_feat: np.ndarray | None = None
        self._t_in = 0.0
        self._next_sample = 0.0
        self._out: np.ndarray | None = None
        self._target: np.ndarray | None = None
        self._beyond = 0
        if self.whole is not None:  # the whole body's live state
            self._wb_stream.reset()
            if self.planter is not None:
                self.planter.reset()
            self._track: tuple[np.ndarray, float] | None = None  # the human pelvis's last place and heading
            self._net_base: tuple[np.ndarray, np.ndarray] | None = None  # the network's last tilt and channels
            self._path: np.ndarray | None = None  # the base's integrated path, before the feet's correction
            self._root: tuple[np.ndarray, np.ndarray] | None = None

    def _push(self, f: np.ndarray) -> None:
        W = self.window
        i = self._head  # the oldest frame's slot: overwritten by the newest
        self._ring[i] = f
        self._ring[i + W] = f
        self._head = (i + 1) % W

    def targets(self, motion: Motion):
        """A whole-body model's targets (the human's contacts, heading and scaled path, as mink's whole body
        reads them: what the whole-body metrics score against); None for the upper body."""
        return self.whole.build(motion).upper if self.whole is not None else None

    def step(self, motion: Motion) -> np.ndarray:
        """Joint values for the last frame of ``motion`` (streaming)."""
        f = self._whole_frame_features(motion) if self.whole is not None else self._frame_features(motion)
        if self._last_feat is not None:
            # keep each slot's quaternion on the same hemisphere as the buffer's last frame
            v, u = f.reshape(self.n_slots, 4), self._last_feat.reshape(self.n_slots, 4)
            flip = np.sum(v * u, -1) < 0
            flip[-1] = False
            v[flip] *= -1
            f = v.reshape(-1)
        n_new = 0  # model samples pushed by this call
        if self._ring is None:
            self._ring = np.repeat(f[None], 2 * self.window, 0)
            self._head = 0
            self._next_sample = 1.0 / self.fps
            n_new = 1
        else:
            self._t_in += 1.0 / motion.fps
            while self._t_in + 1e-9 >= self._next_sample:
                self._push(f)
                self._next_sample += 1.0 / self.fps
                n_new += 1
        self._last_feat = f
        if n_new or self._target is None:
            q = self._latest_whole() if self.whole is not None else self._latest_angles()
            if self.stream_refine:
                q = self._frame_refiner(q, self._frame_refiner.human_targets(f), self._out)
                self._prev = q.copy()
            self._target = q
        # every call moves the output towards the latest target, at most vmax x the input's frame time
        # (so input faster than the model's rate stays within the limits frame by frame)
        if self._out is None or not self.vmax.any():
            self._out = self._target.copy()
        else:
            lim = self.vmax / max(float(motion.fps), 1e-9)
            self._out = self._out + np.clip(self._target - self._out, -lim, lim)
        if self.whole is not None:
            self._out = self._advance_base(motion, self._out)
        return self._out.copy()

    # -- the whole body, live ----------------------------------------------------------
    def _whole_frame_features(self, motion: Motion) -> np.ndarray:
        """``(C,)`` the whole body's human features of ``motion``'s newest frame, the root channels from the
        pelvis's place and heading on the frame before (backward differences, as in training)."""
        from . import root as root_channels

        src = self._human_motion(motion.slice(motion.n_frames - 1, motion.n_frames))
        path, yaw = self.upper.root_track(src)
        p, y = path[0] * src.skeleton.scale_to_m, float(yaw[0])
        ch = np.zeros((1, 4))  # the first frame has none before it
        if self._track is not None:
            p0, y0 = self._track
            y = y0 + float(np.angle(np.exp(1j * (y - y0))))  # unwrapped against the frame before
            ch[0] = root_channels.channels(np.stack([p0, p]), np.array([y0, y]), self.upper.up, self.upper.forward,
                                           float(motion.fps))[1]
        self._track = (p, y)
        return self._source_features(src, ch)[0]

    def _latest_whole(self) -> np.ndarray:
        """``(n,)`` joint values of the window's last frame, keeping its base (tilt, root channels)."""
        window = self._ring[self._head:self._head + self.window]
        quats, ch = self._translate(window[None], with_root=True)
        self._net_base = (quats[0, -1, self.setup.root_edges[0]], ch[0, -1])
        return self._angles(quats[0, -1:])[0]

    def _advance_base(self, motion: Motion, q: np.ndarray) -> np.ndarray:
        """The base one input frame on (the network's velocity in the human's heading, drawn to the scaled human's
        path), then the feet's refinement of this frame; ``q`` with its legs refined."""
        from .whole_body import base_rotation, next_path

        wb = self._wb_stream(motion)
        tilt, ch = self._net_base
        yaw = float(wb.root_yaw[0])
        anchor = wb.root_position[0]
        path = anchor.copy() if self._path is None else next_path(self._path, ch, yaw, float(motion.fps), anchor,
                                                                  self.path_pull)
        self._path = path
        quat = base_rotation(self.robot, tilt, np.array(yaw))
        if self.planter is None:  # the network's base as it is (for comparison)
            self._root = (path.copy(), quat)
            return q
        contact = {s: bool(f.contact[0]) for s, f in wb.feet.items()}
        q, pos, quat = self.planter.step(q, path, quat, contact, self.vmax if self.vmax.any() else None,
                                         float(motion.fps))
        self._root = (pos, quat)
        return q

    def root_pose(self) -> tuple[np.ndarray, np.ndarray] | None:
        """A whole-body model's base after the last :meth:`step` (before the first: the bundle's standing pose);
        None for the upper body."""
        if self.whole is None:
            return None
        if self._root is None:
            kin = self.robot.kinematics
            q0 = kin.model.qpos0
            return q0[kin.root_adr:kin.root_adr + 3].copy(), q0[kin.root_adr + 3:kin.root_adr + 7].copy()
        return self._root[0].copy(), self._root[1].copy()

    def retarget(self, motion: Motion, progress: Callable[[int], None] | None = None) -> JointTrajectory:
        """Whole clip, offline (sliding windows, blended); ``progress`` hears of all frames at the end."""
        import time

        t0 = time.perf_counter()
        self.reset()
        src = motion if abs(motion.fps - self.fps) < 1e-6 else motion.resample(self.fps)
        feat = self._features(src)
        T, W = len(feat), self.window
        padded = feat if T >= W else np.concatenate([feat, np.repeat(feat[-1:], W - T, 0)])
        Tp = len(padded)
        starts = list(range(0, Tp - W + 1, self.stride))
        if starts[-1] != Tp - W:
            starts.append(Tp - W)
        out = np.zeros((Tp, self.setup.kin["r"].E, 4))
        root_out = np.zeros((Tp, 4))
        wsum = np.zeros(Tp)
        tri = 1.0 - np.abs(np.arange(W) - (W - 1) / 2) / (W / 2) + 1e-3
        whole = self.whole is not None
        for b in range(0, len(starts), 64):
            chunk = starts[b:b + 64]
            res = self._translate(np.stack([padded[s:s + W] for s in chunk]), with_root=whole)
            q, ch = res if whole else (res, None)
            for i, (s, qq) in enumerate(zip(chunk, q)):
                qq = np.where(qq[..., :1] < 0, -qq, qq)
                out[s:s + W] += tri[:, None, None] * qq
                wsum[s:s + W] += tri
                if whole:
                    root_out[s:s + W] += tri[:, None] * ch[i]
        quats = rot.normalize(out / wsum[:, None, None])[:T]
        q = self._angles(quats)
        info: dict[str, Any] = {"gan_checkpoint": str(self.checkpoint)}
        if self.refiner is not None:
            x_h, mask = self.setup.clip_windows([feat])
            q, info["gan_refine_losses"] = self.refiner.refine_clip(q, x_h, mask)
        back = lambda a: np.stack([np.interp(motion.times, src.times, a[:, i]) for i in range(a.shape[1])], 1)
        if src is not motion:
            q = back(q)  # back to the clip's own frames (linear in joint space)
        if self.vmax.any():
            q = limit_velocity(q, motion.times, self.vmax)
        root = None
        if whole:  # the base and the planted feet, on the clip's own frames, after the velocity limits
            tilt = rot.make_continuous(quats[:, self.setup.root_edges[0]])
            ch = (root_out / wsum[:, None])[:T]
            if src is not motion:
                tilt, ch = rot.normalize(back(tilt)), back(ch)
            q, root = self._base(motion, tilt, ch, q, info)
        dt = (time.perf_counter() - t0) / max(motion.n_frames, 1)
        if progress is not None:
            progress(motion.n_frames)
        return JointTrajectory(self.robot.joint_names, motion.times, q, compute_s=np.full(motion.n_frames, dt),
                               info={**info, "beyond_limits_before_clamp": int(self._beyond)},
                               root_pos=None if root is None else root[0], root_quat=None if root is None else root[1])

    def _base(self, motion: Motion, tilt: np.ndarray, ch: np.ndarray, q: np.ndarray,
              info: dict) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """The whole body on ``motion``'s frames: the joints ``q`` with the legs refined and the base pose,
        from the network's base ``tilt`` and root channels ``ch`` and the planted feet
        (:mod:`.whole_body`)."""
        from .whole_body import base_pose

        wb = self.whole.build(motion)
        pos, quat = base_pose(self.robot, tilt, ch, wb.root_yaw, wb.root_position[0], float(motion.fps),
                              anchor=wb.root_position, pull=self.path_pull)
        if self.planter is not None:  # None: the network's base as it is (for comparison)
            contact = {s: f.contact for s, f in wb.feet.items()}
            q, pos, quat, info["gan_feet"] = self.planter.run(q, pos, quat, contact,
                                                              self.vmax if self.vmax.any() else None, float(motion.fps))
        return q, (pos, quat)
