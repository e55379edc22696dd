"""Write ``retargetkit/data/demo.bvh``: a short keyframed demo clip on the Sony mocopi skeleton.

The clip is synthetic: a 1.7 m adult standing still (feet planted, root fixed)
and performing upper-body moves that exercise a humanoid retargeter. It is
written the way the mocopi app writes its BVH files: the 27 mocopi joints,
``CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation`` on
every joint, 50 fps, centimetres, Y up, performer facing +Z, rest pose = T-pose
(left arm along +X) with identity rest rotations.

Moves (seconds; every key pose is reached with a cosine ease, then held):

    0.0 - 0.6   arms down, relaxed
    0.6 - 1.8   both arms raise sideways to a T (held from 1.4)
    1.8 - 3.0   both arms up overhead (held from 2.6)
    3.0 - 4.0   right arm to a wave pose, left arm down
    4.0 - 6.0   right-hand wave: forearm swings 3 times
    6.0 - 7.2   left hand reaches forward and across (held from 6.8)
    7.2 - 8.3   both hands reach forward (held from 7.9)
    8.3 - 11.0  arms down, a bow (40 deg over torso_1..7, held 9.8 - 10.2), back up
   11.0 - 13.7  head turns left, right, back; two nods
   13.7 - 15.6  elbows bent, torso twist left, right, back
   15.6 - 16.0  arms down, relaxed

Run ``python examples/make_demo.py [output.bvh]``; deterministic, under a second.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from retargetkit.kinematics import rotations as rot  # noqa: E402
from retargetkit.formats.bvh import format_bvh  # noqa: E402
from retargetkit.kinematics.motion import Motion  # noqa: E402
from retargetkit.kinematics.skeleton import Skeleton  # noqa: E402

FPS = 50
DURATION = 16.0
OUT = ROOT / "retargetkit" / "data" / "demo.bvh"
CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")

# -- skeleton: mocopi joints and parents, our own 1.7 m proportions (cm) ------------------
# (name, parent, rest offset in the parent's frame). Y up, facing +Z, left = +X.
JOINTS = [
    ("root", None, (0.0, 92.0, 0.0)),
    ("torso_1", "root", (0.0, 5.0, -1.0)),
    ("torso_2", "torso_1", (0.0, 5.5, 1.0)),
    ("torso_3", "torso_2", (0.0, 6.0, 0.2)),
    ("torso_4", "torso_3", (0.0, 6.5, -0.5)),
    ("torso_5", "torso_4", (0.0, 7.5, -1.2)),
    ("torso_6", "torso_5", (0.0, 9.0, -0.8)),
    ("torso_7", "torso_6", (0.0, 10.0, 1.5)),
    ("neck_1", "torso_7", (0.0, 5.0, 0.6)),
    ("neck_2", "neck_1", (0.0, 4.5, 0.4)),
    ("head", "neck_2", (0.0, 5.0, 0.6)),
    ("l_shoulder", "torso_7", (1.5, -4.0, 5.0)),
    ("l_up_arm", "l_shoulder", (13.5, 2.0, -3.5)),
    ("l_low_arm", "l_up_arm", (28.5, 0.0, 0.0)),
    ("l_hand", "l_low_arm", (25.5, 0.0, 0.0)),
    ("r_shoulder", "torso_7", (-1.5, -4.0, 5.0)),
    ("r_up_arm", "r_shoulder", (-13.5, 2.0, -3.5)),
    ("r_low_arm", "r_up_arm", (-28.5, 0.0, 0.0)),
    ("r_hand", "r_low_arm", (-25.5, 0.0, 0.0)),
    ("l_up_leg", "root", (8.5, -5.0, 0.5)),
    ("l_low_leg", "l_up_leg", (0.0, -40.5, 0.5)),
    ("l_foot", "l_low_leg", (0.0, -39.0, -2.0)),
    ("l_toes", "l_foot", (0.0, -7.0, 12.5)),
    ("r_up_leg", "root", (-8.5, -5.0, 0.5)),
    ("r_low_leg", "r_up_leg", (0.0, -40.5, 0.5)),
    ("r_foot", "r_low_leg", (0.0, -39.0, -2.0)),
    ("r_toes", "r_foot", (0.0, -7.0, 12.5)),
]
END_SITES = {
    "head": (0.0, 13.0, 0.0),  # top of the head, about 169 cm
    "l_hand": (18.0, 0.0, 0.0),  # fingertips
    "r_hand": (-18.0, 0.0, 0.0),
    "l_toes": (0.0, 0.0, 5.0),
    "r_toes": (0.0, 0.0, 5.0),
}
NAMES = [j[0] for j in JOINTS]
IDX = {n: i for i, n in enumerate(NAMES)}
SPINE = [f"torso_{k}" for k in range(1, 8)]
SPINE_W = np.array([0.10, 0.12, 0.14, 0.16, 0.16, 0.16, 0.16])  # share of a bend per torso joint
NECK = ["neck_1", "neck_2", "head"]
NECK_W = np.array([0.3, 0.3, 0.4])


def make_skeleton() -> Skeleton:
    parents = [-1 if p is None else IDX[p] for _, p, _ in JOINTS]
    offsets = np.array([o for _, _, o in JOINTS])
    return Skeleton(tuple(NAMES), tuple(parents), offsets, units="cm", end_sites=END_SITES)


# -- building blocks of poses ---------------------------------------------------------------
def rx(deg: float) -> np.ndarray:
    return rot.from_euler([deg, 0, 0], "XYZ")


def ry(deg: float) -> np.ndarray:
    return rot.from_euler([0, deg, 0], "XYZ")


def rz(deg: float) -> np.ndarray:
    return rot.from_euler([0, 0, deg], "XYZ")


def chain(*qs: np.ndarray) -> np.ndarray:
    out = rot.identity()
    for q in qs:
        out = rot.multiply(out, q)
    return out


def mirror(q: np.ndarray) -> np.ndarray:
    """The rotation reflected through the body's mid-plane (x -> -x): left side -> right side."""
    return np.asarray(q) * np.array([1.0, 1.0, -1.0, -1.0])


def arm(side: str, elev: float, swing: float = 0.0, elbow: float = 0.0, elbow_up: float = 0.0,
        clavicle: float = 0.0, wrist: float = 0.0, flex: float = 0.0) -> dict[str, np.ndarray]:
    """One arm, in left-arm terms (mirrored for ``side == "r"``), angles in degrees.

    ``elev``: upper arm raised above the horizontal in the frontal plane (-90 = hanging);
    ``swing``: then swung about the vertical, negative = forward (-90 = pointing ahead);
    ``flex``: then the whole arm rotated forward about the chest's left-right axis;
    ``elbow``: forearm bent towards the upper arm's front (local +Z); ``elbow_up``: bent
    towards the upper arm's local +Y; ``clavicle``: shoulder girdle raised; ``wrist``: hand
    bent towards local +Y.
    """
    parts = {
        "shoulder": rz(clavicle),
        "up_arm": chain(rx(-flex), ry(swing), rz(elev)),
        "low_arm": chain(rz(elbow_up), ry(-elbow)),
        "hand": rz(wrist),
    }
    if side == "r":
        parts = {k: mirror(v) for k, v in parts.items()}
    return {f"{side}_{k}": v for k, v in parts.items()}


def arms(**kw) -> dict[str, np.ndarray]:
    """Both arms in the same, mirrored, pose."""
    return {**arm("l", **kw), **arm("r", **kw)}


def spine(flex: float = 0.0, yaw: float = 0.0) -> dict[str, np.ndarray]:
    """Torso bent forward by ``flex`` and turned to the left by ``yaw`` (degrees, spread)."""
    return {n: chain(ry(yaw * w), rx(flex * w)) for n, w in zip(SPINE, SPINE_W)}


def head(yaw: float = 0.0, pitch: float = 0.0) -> dict[str, np.ndarray]:
    """Head turned to the left by ``yaw``, tipped down (nod) by ``pitch`` (degrees, spread)."""
    return {n: chain(ry(yaw * w), rx(pitch * w)) for n, w in zip(NECK, NECK_W)}


def pose(*parts: dict[str, np.ndarray]) -> np.ndarray:
    """(J, 4) local rotations; joints not named keep their (identity) rest rotation."""
    q = rot.identity((len(NAMES),))
    for part in parts:
        for name, value in part.items():
            q[IDX[name]] = value
    return q


RELAXED_ARMS = dict(elev=-80.0, swing=-5.0, elbow=12.0)
RELAXED = pose(arms(**RELAXED_ARMS))
T_POSE = pose(arms(elev=0.0, elbow=3.0))
OVERHEAD = pose(arms(elev=85.0, clavicle=12.0, elbow=5.0))
WAVE = pose(arm("l", **RELAXED_ARMS), arm("r", elev=15.0, swing=-15.0, elbow_up=75.0, clavicle=5.0),
            head(yaw=-10.0))
REACH_ACROSS = pose(arm("l", elev=-5.0, swing=-125.0, elbow=8.0), arm("r", **RELAXED_ARMS),
                    spine(yaw=-15.0), head(yaw=-15.0, pitch=5.0))
REACH_BOTH = pose(arms(elev=0.0, swing=-94.0, elbow=5.0), spine(flex=8.0))
# arms hang about vertically (hands in front of the thighs) while the chest bends 40 deg
BOW = pose(arms(**RELAXED_ARMS, flex=45.0), spine(flex=40.0), head(pitch=10.0))
HEAD_LEFT = pose(arms(**RELAXED_ARMS), head(yaw=60.0))
HEAD_RIGHT = pose(arms(**RELAXED_ARMS), head(yaw=-60.0))
NOD_DOWN = pose(arms(**RELAXED_ARMS), head(pitch=25.0))
NOD_UP = pose(arms(**RELAXED_ARMS), head(pitch=-12.0))
BENT_ARMS = dict(elev=-70.0, elbow=90.0)
ARMS_BENT = pose(arms(**BENT_ARMS))
TWIST_LEFT = pose(arms(**BENT_ARMS), spine(yaw=35.0), head(yaw=-10.0))
TWIST_RIGHT = pose(arms(**BENT_ARMS), spine(yaw=-35.0), head(yaw=10.0))

# (time in s, pose): the pose is reached at that time; equal neighbours make a hold.
KEYS = [
    (0.0, RELAXED), (0.6, RELAXED),
    (1.4, T_POSE), (1.8, T_POSE),
    (2.6, OVERHEAD), (3.0, OVERHEAD),
    (4.0, WAVE), (6.0, WAVE),  # the wave itself is added on top, see wave_overlay
    (6.8, REACH_ACROSS), (7.2, REACH_ACROSS),
    (7.9, REACH_BOTH), (8.3, REACH_BOTH),
    (9.0, RELAXED),
    (9.8, BOW), (10.2, BOW),
    (11.0, RELAXED),
    (11.5, HEAD_LEFT), (11.7, HEAD_LEFT),
    (12.3, HEAD_RIGHT), (12.5, HEAD_RIGHT),
    (12.8, RELAXED),
    (13.0, NOD_DOWN), (13.2, NOD_UP), (13.4, NOD_DOWN), (13.7, RELAXED),
    (14.1, ARMS_BENT),
    (14.6, TWIST_LEFT), (14.8, TWIST_LEFT),
    (15.3, TWIST_RIGHT), (15.4, TWIST_RIGHT),
    (15.6, ARMS_BENT),
    (16.0, RELAXED),
]
WAVE_SPAN = (4.0, 6.0)
WAVE_CYCLES = 3
WAVE_AMPLITUDE = 25.0  # degrees of forearm swing either side of upright


def ease(u: np.ndarray) -> np.ndarray:
    """Cosine ease-in/ease-out on [0, 1]."""
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(u, 0.0, 1.0))


def interpolate(times: np.ndarray) -> np.ndarray:
    """(T, J, 4) rotations: eased slerp between consecutive key poses."""
    key_t = np.array([k[0] for k in KEYS])
    key_q = np.stack([k[1] for k in KEYS])
    seg = np.clip(np.searchsorted(key_t, times, side="right") - 1, 0, len(KEYS) - 2)
    t0, t1 = key_t[seg], key_t[seg + 1]
    u = ease((times - t0) / (t1 - t0))
    J = len(NAMES)
    return rot.slerp(key_q[seg], key_q[seg + 1], np.broadcast_to(u[:, None], (len(times), J)))


def wave_overlay(times: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Swing the right forearm (and, a little, the hand) side to side during WAVE_SPAN."""
    a, b = WAVE_SPAN
    s = (times - a) / (b - a)
    inside = (s >= 0) & (s <= 1)
    ramp = 0.15  # fraction of the span used to fade the swing in and out
    env = ease(s / ramp) * ease((1 - s) / ramp)
    swing = np.where(inside, WAVE_AMPLITUDE * env * np.sin(2 * np.pi * WAVE_CYCLES * s), 0.0)
    q = q.copy()
    for name, gain in (("r_low_arm", 1.0), ("r_hand", 0.4)):
        j = IDX[name]
        extra = mirror(rot.from_euler(np.stack([0 * swing, 0 * swing, gain * swing], -1), "XYZ"))
        # the extra bend is about the joint's own local Z, after its key rotation
        q[:, j] = rot.multiply(q[:, j], extra)
    return q


def make_motion() -> Motion:
    skeleton = make_skeleton()
    n = int(round(DURATION * FPS)) + 1
    times = np.arange(n) / FPS
    q = wave_overlay(times, interpolate(times))
    q = rot.make_continuous(rot.normalize(q))
    root = np.broadcast_to(skeleton.offsets[0], (n, 3)).copy()
    jt = np.broadcast_to(skeleton.offsets, (n, len(NAMES), 3)).copy()
    return Motion(skeleton, q, root, float(FPS), joint_translations=jt,
                  channels=tuple(CHANNELS for _ in NAMES))


def main(argv: list[str]) -> int:
    out = Path(argv[1]) if len(argv) > 1 else OUT
    motion = make_motion()
    text = format_bvh(motion, precision=3).replace("-0.000 ", "0.000 ").replace("-0.000\n", "0.000\n")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"wrote {out}: {motion.n_frames} frames at {FPS} fps ({motion.duration:.2f} s), "
          f"{len(text) / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
