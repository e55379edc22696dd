"""Foot contacts from a human motion (per clip ground, hysteresis) and the floor metrics."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_path

from retargetkit.evaluation.ground import floating, foot_sliding, ground_penetration
from retargetkit.kinematics import rotations as rot
from retargetkit.kinematics.motion import Motion
from retargetkit.kinematics.skeleton import Skeleton
from retargetkit.retargeting.contacts import ContactThresholds, ContactTracker, detect_contacts

FPS = 30.0
CYCLE = 40          # frames per step cycle of one foot: 26 planted, 14 swinging
SWING = 14
STEP = 0.6          # m travelled per swing
GROUND = 0.5        # the clip's floor, not at 0


def _foot_path(n: int, phase: int, rng) -> tuple[np.ndarray, np.ndarray]:
    """A foot's world path (n, 3) in metres, Y up, walking along +Z, and its planted frames."""
    pos = np.zeros((n, 3))
    planted = np.ones(n, dtype=bool)
    z = 0.0
    for t in range(n):
        k = (t + phase) % CYCLE
        if k >= CYCLE - SWING:  # swing: forward and up
            s = (k - (CYCLE - SWING) + 1) / SWING
            planted[t] = False
            pos[t] = [0.0, GROUND + 0.12 * np.sin(np.pi * s), z + STEP * s]
            if k == CYCLE - 1:
                z += STEP
        else:
            pos[t] = [0.0, GROUND, z]
    pos[:, 1] += rng.normal(0.0, 0.002, n)  # 2 mm of marker noise on the height
    return pos, planted


def _walk(n: int = 240) -> tuple[Motion, dict[str, np.ndarray]]:
    """A two-foot walk: each foot a child of a fixed root, placed by per-frame translations."""
    rng = np.random.default_rng(0)
    sk = Skeleton(("root", "foot_l", "foot_r"), (-1, 0, 0), np.zeros((3, 3)), units="m",
                  roles={"pelvis": "root", "left_foot": "foot_l", "right_foot": "foot_r"}, up="Y")
    left, pl = _foot_path(n, 0, rng)
    right, pr = _foot_path(n, CYCLE // 2, rng)
    jt = np.stack([np.zeros((n, 3)), left, right], axis=1)
    return Motion(sk, rot.identity((n, 3)), np.zeros((n, 3)), FPS, joint_translations=jt), {"left": pl, "right": pr}


def test_contacts_follow_the_planted_phases_of_a_synthetic_walk():
    motion, planted = _walk()
    c = detect_contacts(motion)
    assert c.ground == pytest.approx(GROUND, abs=0.005)  # the clip's own floor
    for side in ("left", "right"):
        got, want = c.contact[side], planted[side]
        # hysteresis may shift a switch by a frame or two at landing and lift-off, no more
        edges = np.zeros_like(want)
        for t in np.flatnonzero(np.diff(want.astype(int))):
            edges[max(0, t - 2): t + 3] = True
        assert np.array_equal(got[~edges], want[~edges]), side
        # one landing and one lift-off per cycle: no chatter from the noise
        assert np.abs(np.diff(got.astype(int))).sum() == np.abs(np.diff(want.astype(int))).sum()
    both = c.contact["left"] & c.contact["right"]
    assert 0.2 < both.mean() < 0.5  # double support: the feet overlap as the cycle says


def test_a_planted_foot_under_noise_does_not_chatter_and_a_lifted_one_lets_go():
    tr = ContactTracker(ContactThresholds(land_height=0.03, lift_height=0.05, land_speed=0.2, lift_speed=0.4))
    heights = [0.02, 0.04, 0.045, 0.03, 0.06, 0.04, 0.02]  # lands, stays through 0.04-0.045, lifts at 0.06
    states = [tr.update(h, 0.0) for h in heights]
    assert states == [True, True, True, True, False, False, True]
    assert tr.update(0.0, 0.5) is False  # fast: not a contact however low
    with pytest.raises(ValueError):
        ContactThresholds(land_height=0.1, lift_height=0.05)


def test_sliding_penetration_and_floating_on_known_motions():
    n = 31
    planted = np.zeros((n, 3))
    contact = np.ones(n, dtype=bool)
    assert foot_sliding(planted, contact, FPS, up="Z")["sliding_share"] == 0.0
    creeping = np.zeros((n, 3))
    creeping[:, 0] = np.arange(n) * 0.02 / FPS  # 2 cm/s along x: slides at the 1 cm/s threshold
    s = foot_sliding(creeping, contact, FPS, up="Z")
    assert s["sliding_share"] == 1.0 and s["sliding_speed_mean"] == pytest.approx(0.02)
    assert foot_sliding(creeping, np.zeros(n, dtype=bool), FPS)["contact_frames"] == 0
    p = ground_penetration(np.array([0.0, -0.005, -0.02, 0.3]))
    assert p == {"penetration_share": 0.25, "penetration_max_m": pytest.approx(0.02)}
    f = floating(np.array([0.0, 0.01, 0.03, 0.2]), np.array([True, True, True, False]))
    assert f["floating_share"] == pytest.approx(1 / 3)


@pytest.mark.parametrize("clip", ["dataset-2_walk_normal_001.bvh", "dataset-2_walk-turn-left_normal_001.bvh"])
def test_a_real_walk_alternates_its_feet(clip):
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.humans.profiles import with_profile

    m = read_bvh(shared_path("data", "human", "bandai2", clip))
    m = m.with_skeleton(with_profile(m.skeleton, "bandai"))
    c = detect_contacts(m)
    left, right = c.contact["left"], c.contact["right"]
    seconds = m.n_frames / m.fps
    for side, flags in c.contact.items():
        assert 0.35 < flags.mean() < 0.75, side
        # the clip stands still at both ends; in between, a landing or a lift-off every second at least
        assert np.abs(np.diff(flags.astype(int))).sum() >= int(seconds), side
        assert np.median(c.speed[side][flags]) < 0.05, side  # planted feet are nearly still
    assert (~left & ~right).mean() < 0.05  # a walk has no flight phase
    assert (left & right).mean() < 0.3


def test_a_standing_gesture_keeps_both_feet_down():
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.humans.profiles import with_profile

    m = read_bvh(shared_path("data", "human", "bandai2", "dataset-2_wave-both-hands_active_001.bvh"))
    m = m.with_skeleton(with_profile(m.skeleton, "bandai"))
    c = detect_contacts(m)
    assert c.contact["left"].mean() > 0.95 and c.contact["right"].mean() > 0.95


def test_info_reports_the_feet(tmp_path):
    import json
    import subprocess
    import sys

    clip = shared_path("data", "human", "bandai2", "dataset-2_walk_normal_001.bvh")
    r = subprocess.run([sys.executable, "-m", "retargetkit.cli", "info", str(clip), "--json"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    feet = json.loads(r.stdout)["foot_contacts"]
    assert 0.0 < feet["ground_m"] < 0.1 and all(0.35 < feet[s]["share"] < 0.75 and feet[s]["contacts"] >= 5
                                                 for s in ("left", "right"))
    text = subprocess.run([sys.executable, "-m", "retargetkit.cli", "info", str(clip)], capture_output=True, text=True,
                          timeout=120).stdout
    assert "feet:     left down" in text
