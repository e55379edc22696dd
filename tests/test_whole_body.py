"""The whole body on the floating-base G1 (mink): the robot walks, planted soles hold, nothing goes
below the floor, the first frame stands, the live step is causal and stays on the floor."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO, load_robot, shared_path, stream_trajectory

from retargetkit.evaluation.metrics import evaluate
from retargetkit.formats.bvh import read_bvh
from retargetkit.humans.profiles import profile_motion

pytest.importorskip("mink")
from retargetkit_mink.retargeter import MinkRetargeter  # noqa: E402


@pytest.fixture(scope="module")
def g1():
    return load_robot("g1")


def _clip(name: str):
    return profile_motion(read_bvh(shared_path("data", "human", "bandai2", name)))


def _retarget(robot, motion):
    rt = MinkRetargeter(robot, motion.skeleton)
    traj = rt.retarget(motion)
    return rt, traj, evaluate(robot, traj, rt.targets(motion))


def test_leg_joint_indices_name_the_legs_hip_to_ankle(g1):
    idx = g1.leg_joint_indices()
    assert [g1.joint_names[i] for i in idx] == [j for side in g1.legs for j in g1.legs[side]]
    assert len(set(idx)) == len(idx) == 12
    assert load_robot("torobo").leg_joint_indices() == []  # a fixed base has none


@pytest.mark.parametrize("clip", ["dataset-2_walk_active_001.bvh", "dataset-2_run_active_001.bvh",
                                  "dataset-2_walk-turn-left_active_001.bvh"])
def test_the_g1_walks_with_planted_feet_and_nothing_below_the_floor(g1, clip):
    motion = _clip(clip)
    rt, traj, m = _retarget(g1, motion)
    wb = m["whole_body"]
    assert traj.has_root and traj.root_pos.shape == (motion.n_frames, 3)
    # the root travels the scaled distance
    assert wb["root_target_travel_m"] > 2.0
    assert wb["root_travel_m"] == pytest.approx(wb["root_target_travel_m"], rel=0.05)
    assert wb["root_error_m"]["mean"] < 0.10
    # the feet: planted soles do not slide, none floats, no geom more than 1 cm below the floor
    assert wb["foot_sliding_share"] <= 0.05
    assert wb["floating_share"] <= 0.10
    assert wb["penetration_share"] == 0.0
    assert m["joint_limit_violations"] == 0
    assert m["ee_error_cm"]["head"]["mean"] < 10.0


def test_the_legs_alternate_on_a_walk(g1):
    motion = _clip("dataset-2_walk_active_001.bvh")
    _, traj, _ = _retarget(g1, motion)
    kin = g1.kinematics
    soles = kin.trajectory(g1.trajectory_q(traj), ["left_foot", "right_foot"], traj.root_pos, traj.root_quat)
    lead = np.sign(soles[:, 0, 0] - soles[:, 1, 0])  # which foot is ahead along the walk (+x)
    switches = int((np.diff(lead[lead != 0]) != 0).sum())
    assert switches >= 6  # a 7 s walk: more than six steps, each foot in turn


def test_a_planted_sole_does_not_move(g1):
    motion = _clip("dataset-2_walk_active_001.bvh")
    rt, traj, _ = _retarget(g1, motion)
    from retargetkit.evaluation.whole_body import sole_points

    contact = rt.whole.build(motion).feet
    soles = sole_points(g1, traj)
    for side in ("left", "right"):
        toe = soles[side][:, :2].mean(axis=1)
        c = contact[side].contact
        starts = np.flatnonzero(c & ~np.r_[False, c[:-1]])
        ends = np.flatnonzero(c & ~np.r_[c[1:], False])
        for a, b in zip(starts, ends):
            if b - a < 3:
                continue
            # while planted the toe edge keeps its place to the millimetre, and stays on the floor
            drift = np.linalg.norm(toe[a + 1:b + 1, :2] - toe[a + 1, :2], axis=1).max()
            assert drift < 0.003, (side, a, b, drift)
            assert np.abs(toe[a + 2:b + 1, 2]).max() < 0.02, (side, a, b)


def test_a_planted_sole_rolls_about_its_toe_edge_slowly(g1):
    """On a walk (unlimited, its soles turn by up to 0.48 rad in a frame): while planted, a sole
    turns by at most the configured rate (6 rad/s) per frame, so a point above its toe edge does
    not swing. (A foot lagging 35 cm behind its target waives it: not on this walk.)"""
    motion = _clip("dataset-2_walk_active_001.bvh")
    rt, traj, _ = _retarget(g1, motion)
    from retargetkit.evaluation.whole_body import sole_points

    feet = rt.whole.build(motion).feet
    soles = sole_points(g1, traj)
    allowed = rt.config.whole_body.planted_turn_rate / motion.fps
    assert allowed == pytest.approx(6.0 / motion.fps)
    turns = []
    for side in ("left", "right"):
        c = soles[side]
        toe, heel = c[:, :2].mean(axis=1), c[:, 2:].mean(axis=1)
        d = toe - heel
        pitch = np.arctan2(d[:, 2], np.linalg.norm(d[:, :2], axis=1))
        planted = feet[side].planted
        held = planted[1:] & planted[:-1]  # frame pairs within one stance (not the landing frame)
        turns.append(np.abs(np.diff(pitch))[held])
    turns = np.concatenate(turns)
    assert len(turns) > 20
    # the box is per world axis (a diagonal turn may reach sqrt(2) x) and linearised per step
    assert turns.max() <= 1.5 * allowed, turns.max()


def test_a_swinging_foot_does_not_race_its_human_before_landing(g1):
    """In the slow phases of a swing (the human toe target slower than swing_cap_speed), the robot's
    toe edge moves no farther per frame than that target did; without the cap it catches up there
    (at the fixed base's torso cost of 2.0, where it does on this clip: at the floating base's 0.5
    the uncapped sole happens not to)."""
    motion = _clip("dataset-2_walk-turn-left_active_001.bvh")
    from retargetkit.evaluation.whole_body import sole_points
    from retargetkit.retargeting.ik.config import parse_ik_config

    def excess(cap: float) -> float:
        rt = MinkRetargeter(g1, motion.skeleton, parse_ik_config({"weights": {"torso": 2.0},
                                                                  "whole_body": {"swing_cap_speed": cap}}))
        traj = rt.retarget(motion)
        feet = rt.whole.build(motion).feet
        soles = sole_points(g1, traj)
        worst = 0.0
        for side in ("left", "right"):
            f = feet[side]
            front = g1.feet[side].length / 2.0
            target = f.position[:, :2] + front * np.column_stack([np.cos(f.yaw), np.sin(f.yaw)])
            step = np.linalg.norm(np.diff(target, axis=0), axis=1)
            toe = soles[side][:, :2].mean(axis=1)[:, :2]
            moved = np.linalg.norm(np.diff(toe, axis=0), axis=1)
            swing = ~f.planted[1:] & ~f.planted[:-1]
            slow = swing & (step < 0.45 / motion.fps)
            worst = max(worst, float((moved - step)[slow].max(initial=0.0)))
        return worst

    assert excess(0.45) < 0.002  # millimetres: the first-order rows' residual
    assert excess(0.0) > 0.005   # the uncapped sole races its target somewhere on this clip


def test_the_first_frame_stands(g1):
    motion = _clip("dataset-2_walk_active_001.bvh")
    _, traj, _ = _retarget(g1, motion)
    kin = g1.kinematics
    kin.set_q(g1.home)
    standing = kin.frame_position("pelvis")[2]
    # solved from the standing pose: the pelvis near standing height, not collapsed to the floor
    assert traj.root_pos[0, 2] > 0.85 * standing
    soles = kin.trajectory(traj.q[:1], ["left_foot", "right_foot"], traj.root_pos[:1], traj.root_quat[:1])[0]
    assert np.abs(soles[:, 2]).max() < 0.02


def test_standing_gestures_keep_the_feet_still(g1):
    motion = profile_motion(read_bvh(REPO / "retargetkit" / "data" / "demo.bvh"))  # shipped: no ../shared needed
    _, traj, m = _retarget(g1, motion)
    wb = m["whole_body"]
    assert wb["penetration_share"] == 0.0
    assert wb["root_travel_m"] < 0.3
    assert wb["foot_sliding_share"] <= 0.05
    assert m["joint_limit_violations"] == 0


def test_the_live_step_is_causal_and_stays_on_the_floor(g1):
    motion = _clip("dataset-2_walk_active_001.bvh").slice(0, 120)
    rt = MinkRetargeter(g1, motion.skeleton)
    traj = stream_trajectory(rt, motion)
    wb = evaluate(g1, traj, rt.targets(motion))["whole_body"]
    assert wb["root_travel_m"] == pytest.approx(wb["root_target_travel_m"], rel=0.15)
    assert wb["penetration_share"] == 0.0
    assert wb["foot_sliding_share"] <= 0.15


def test_eval_reports_the_feet_of_a_floating_base(tmp_path):
    from conftest import run_cli

    from retargetkit.formats.bvh import write_bvh

    write_bvh(read_bvh(shared_path("data", "human", "bandai2", "dataset-2_walk_active_001.bvh")).slice(0, 90),
              tmp_path / "dataset-2_walk_active_001.bvh")
    spec = tmp_path / "eval.yaml"
    spec.write_text(f"name: wb\nrobot: g1\nhuman: {{dir: {tmp_path}, profile: bandai}}\nretargeters: [{{type: mink}}]\n")
    r = run_cli("eval", str(spec), "--json", timeout=300)
    assert r.returncode == 0, r.stderr
    import json

    s = json.loads(r.stdout)["retargeters"]["mink"]["summary"]
    assert set(s["foot_error_cm"]) == {"left_foot", "right_foot"} and max(s["foot_error_cm"].values()) < 15.0
    assert s["whole_body"]["penetration_share"] == 0.0 and s["whole_body"]["foot_sliding_share"] <= 0.05
    assert s["hand_orientation_error_deg"]["left_hand"] < 30.0  # against the world targets, as the root turns
