"""The positions source: joint-position files (.npy, .npz, .pt) of the built-in layouts or named joints,
read back against numpy / torch, run through the CLI, and its one-line refusals (the gan's included)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from conftest import DEMO_BVH, run_cli

OMOMO = Path("/tmp/rk/holosoma-venv/lib/python3.11/site-packages/holosoma_retargeting/demo_data/OMOMO_new")
H36M_ROLES = ("pelvis", "right_upper_leg", "right_lower_leg", "right_foot", "left_upper_leg", "left_lower_leg",
              "left_foot", "spine", "chest", "neck", "head", "left_upper_arm", "left_forearm", "left_hand",
              "right_upper_arm", "right_forearm", "right_hand")


def demo_h36m(frames: int = 40) -> np.ndarray:
    """The shipped demo clip's world joints (mocopi, cm, Y up) picked by role into Human3.6M's order."""
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.humans.profiles import profile_motion

    m = profile_motion(read_bvh(DEMO_BVH)).slice(0, frames)
    pos = m.positions()
    return np.stack([pos[:, m.skeleton.role_index(r)] for r in H36M_ROLES], axis=1)


def build(config: dict, tmp_path: Path):
    from retargetkit import registry
    from retargetkit.context import BuildContext

    return registry.build("source", "positions", {"type": "positions", **config}, BuildContext(key="source"))


def pipeline(tmp_path: Path, source: dict, robot: str = "torobo", retargeters=("mink",)) -> Path:
    import yaml

    p = tmp_path / "pipe.yaml"
    p.write_text(yaml.safe_dump({"source": {"type": "positions", **source}, "robot": robot,
                                 "retargeters": [{"type": r} for r in retargeters],
                                 "sinks": [{"type": "files", "dir": str(tmp_path / "out")}]}))
    return p


def test_layouts_have_the_roles_the_retargeters_read():
    from retargetkit.retargeting.targets import REQUIRED_ROLES
    from retargetkit.retargeting.whole_body import LEG_ROLES
    from retargetkit_positions.layouts import LAYOUTS

    assert set(LAYOUTS) == {"smpl24", "smplh", "smplx", "omomo", "h36m17", "coco17"}
    sizes = {"smpl24": 24, "smplh": 52, "smplx": 55, "omomo": 52, "h36m17": 17, "coco17": 17}
    for name, lay in LAYOUTS.items():
        assert len(lay.joints) == sizes[name]
        assert set(REQUIRED_ROLES) | set(LEG_ROLES) <= set(lay.roles), name
        par = lay.parent_indices
        assert par[0] == -1 and all(0 <= p < j for j, p in enumerate(par) if j), name


@pytest.mark.parametrize("ext", [".npy", ".npz", ".pt"])
def test_positions_round_trip(tmp_path, ext):
    """Every joint of the motion sits where the file puts it (FK of the built motion, against the array)."""
    import torch

    pos = demo_h36m()
    f = tmp_path / f"clip{ext}"
    if ext == ".npy":
        np.save(f, pos)
    elif ext == ".npz":
        np.savez(f, joints=pos, fps=np.array(50.0), other=np.zeros(3))
    else:
        torch.save({"joints": torch.tensor(pos)}, f)
    cfg = {"path": str(f), "layout": "h36m17", "units": "cm", "up": "Y"} | ({"key": "joints"} if ext != ".npy" else {})
    m = build(cfg, tmp_path).read()
    assert m.skeleton.names[0] == "Hip" and m.skeleton.profile == "h36m17" and m.skeleton.units == "cm"
    assert np.abs(m.positions() - pos).max() < 1e-9
    assert m.fps == (50.0 if ext == ".npz" else 30.0)
    assert m.skeleton.up == "Y" and m.skeleton.forward == "Z"  # the mocopi performer faces +Z


def test_coco_derives_pelvis_thorax_head(tmp_path):
    rng = np.random.default_rng(0)
    pos = rng.normal(size=(5, 17, 3))
    np.save(tmp_path / "c.npy", pos)
    m = build({"path": str(tmp_path / "c.npy"), "layout": "coco17"}, tmp_path).read()
    sk, out = m.skeleton, m.positions()
    assert np.allclose(out[:, sk.index("pelvis")], pos[:, [11, 12]].mean(axis=1))
    assert np.allclose(out[:, sk.index("thorax")], pos[:, [5, 6]].mean(axis=1))
    assert np.allclose(out[:, sk.index("nose")], pos[:, 0])


def test_named_joints_with_parents_and_matched_roles(tmp_path):
    """joints: with parents (names or indices), roles matched by the rig matcher from the names."""
    from retargetkit.retargeting.targets import REQUIRED_ROLES

    names = ["Hips", "RightUpLeg", "RightLeg", "RightFoot", "LeftUpLeg", "LeftLeg", "LeftFoot", "Spine", "Chest",
             "Neck", "Head", "LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm", "RightHand"]
    parents = [-1, "Hips", 1, 2, 0, 4, 5, 0, 7, 8, 9, 8, 11, 12, 8, 14, 15]
    np.save(tmp_path / "n.npy", demo_h36m(5))
    m = build({"path": str(tmp_path / "n.npy"), "joints": names, "parents": parents, "units": "cm", "up": "Y"},
              tmp_path).read()
    assert all(m.skeleton.has_role(r) for r in REQUIRED_ROLES)
    assert m.skeleton.roles["left_hand"] == "LeftHand" and m.skeleton.roles["pelvis"] == "Hips"


def test_a_run_onto_torobo_and_the_gan_refusal(tmp_path):
    from retargetkit.formats.runfolder import read_joints_csv

    np.save(tmp_path / "h.npy", demo_h36m(30))
    src = {"path": str(tmp_path / "h.npy"), "layout": "h36m17", "units": "cm", "up": "Y"}
    proc = run_cli("run", str(pipeline(tmp_path, src)), timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    joints = read_joints_csv(tmp_path / "out" / "mink" / "joints.csv")
    assert len(joints.times) == 30 and np.isfinite(joints.q).all()
    m = json.loads((tmp_path / "out" / "mink" / "metrics.json").read_text())
    assert m["ee_error_cm"]["left_hand"]["mean"] < 10.0
    proc = run_cli("run", str(pipeline(tmp_path, src, retargeters=("mink", "gan"))))
    assert proc.returncode != 0
    lines = [l for l in proc.stderr.strip().splitlines() if "hand orientation task off" not in l]  # mink's warning
    assert len(lines) == 1 and "Traceback" not in proc.stderr and "retargeters[1]" in lines[0], proc.stderr
    assert "the gan retargeter needs joint rotations; the positions source gives positions only" in lines[0]


def _bad(tmp_path: Path, name: str, write) -> Path:
    f = tmp_path / name
    write(f)
    return f


@pytest.mark.parametrize("name, write, extra, expected", [
    ("wrong.npy", lambda f: np.save(f, np.zeros((4, 20, 3))), {}, "shape (4, 20, 3); expected (T, 17, 3) joint"),
    ("flat.npy", lambda f: np.save(f, np.zeros((4, 50))), {}, "shape (4, 50); expected (T, 17, 3)"),
    ("nan.npy", lambda f: np.save(f, np.where(np.arange(4)[:, None, None] < 2, np.nan, np.zeros((4, 17, 3)))), {},
     "frames 0, 1 (of 4) hold no finite position (NaN only)"),
    ("clip.csv", lambda f: f.write_text("1,2,3\n"), {}, "unsupported extension '.csv'; expected .npy, .npz, .pt"),
    ("many.npz", lambda f: np.savez(f, a=np.zeros((2, 17, 3)), b=np.zeros(2)), {}, "holds arrays a, b; name the"),
    ("key.npz", lambda f: np.savez(f, a=np.zeros((2, 17, 3))), {"key": "joints"}, "no array 'joints' (arrays: a)"),
    ("list.pt", lambda f: __import__("torch").save([1, 2, 3], f), {}, "holds a list; expected a tensor"),
])
def test_bad_files_are_one_line(tmp_path, name, write, extra, expected):
    f = _bad(tmp_path, name, write)
    proc = run_cli("run", str(pipeline(tmp_path, {"path": str(f), "layout": "h36m17", **extra})))
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "source.path" in lines[0] and str(f) in lines[0] and expected in lines[0], lines[0]


@pytest.mark.parametrize("cfg, key, expected", [
    ({"joints": ["a", "b"], "parents": [-1]}, "source.parents", "expected one parent per joint (2), got 1"),
    ({"joints": ["a", "b"], "parents": [-1, "c"]}, "source.parents[1]", "unknown parent 'c'"),
    ({"joints": ["a", "b"], "parents": [-1, 0], "roles": {"head": "z"}}, "source.roles.head", "unknown joint 'z'"),
    ({"layout": "h36m17", "joints": ["a"]}, "source.layout", "give either layout"),
    ({}, "source.joints", "give either layout"),
])
def test_bad_config_is_one_line(tmp_path, cfg, key, expected):
    np.save(tmp_path / "x.npy", np.zeros((2, 2, 3)))
    proc = run_cli("run", str(pipeline(tmp_path, {"path": str(tmp_path / "x.npy"), **cfg})))
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and expected in lines[0], proc.stderr


def test_named_joints_of_the_wrong_count(tmp_path):
    np.save(tmp_path / "x.npy", np.zeros((2, 3, 3)))
    proc = run_cli("run", str(pipeline(tmp_path, {"path": str(tmp_path / "x.npy"), "joints": ["a", "b"],
                                                  "parents": [-1, 0]})))
    assert proc.returncode != 0 and "shape (2, 3, 3); expected (T, 2, 3)" in proc.stderr, proc.stderr


def test_plugins_list_the_source_and_profiles():
    proc = run_cli("plugins", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    src = {e["name"]: e for e in out["registered"]["source"]}["positions"]
    assert src["plugin"] == "joint_positions" and "layout" in src["config_keys"]
    assert {"smpl24", "omomo", "h36m17", "coco17"} <= {e["name"] for e in out["registered"]["human_profile"]}
    assert not [f for f in out["failed"] if f["plugin"] in ("joint_positions", "smplx")]


def _omomo_file() -> Path:
    f = OMOMO / "sub3_largebox_003.pt"
    if not f.is_file():
        pytest.skip(f"holosoma's OMOMO demo data not found ({f} is absent; it ships in the holosoma_retargeting wheel)")
    return f


def test_omomo_demo_reads_as_holosoma_reads_it():
    """The (T, 591) rows: columns 162:318 are the 52 joints (holosoma's own loader slices them so)."""
    import torch

    from retargetkit_positions.layouts import LAYOUTS
    from retargetkit_positions.source import read_positions

    f = _omomo_file()
    raw = torch.load(f, map_location="cpu", weights_only=True).detach().numpy().astype(np.float64)
    m = read_positions(f, LAYOUTS["omomo"])
    assert np.abs(m.positions() - raw[:, 162:318].reshape(len(raw), 52, 3)).max() < 1e-6
    assert m.skeleton.up == "Z" and m.fps == 30.0


def test_omomo_demo_onto_the_whole_g1(tmp_path):
    f = _omomo_file()
    proc = run_cli("run", str(pipeline(tmp_path, {"path": str(f), "layout": "omomo", "stop": 1.0}, robot="g1")),
                   timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    w = json.loads((tmp_path / "out" / "mink" / "metrics.json").read_text())["whole_body"]
    assert w["penetration_share"] < 0.05 and w["foot_sliding_share"] < 0.1, w


def test_the_ik_turns_hand_orientation_off_for_positions_and_refuses_it_when_asked(tmp_path):
    """Positions carry no bone rotations: by default the IK's hand-orientation task is off for this
    source (no T-pose warning); asked for explicitly, it is one line naming the key."""
    from retargetkit import registry
    from retargetkit.context import BuildContext
    from retargetkit.errors import ConfigError
    from retargetkit.robots.bundle import get_robot

    robot = get_robot("torobo")
    path = tmp_path / "h.npy"
    np.save(path, demo_h36m(10))
    ctx = BuildContext(robot=robot, key="source")
    source = registry.build("source", "positions", {"type": "positions", "path": str(path), "layout": "h36m17",
                                                    "units": "cm", "up": "Y"}, ctx)
    ctx.human, ctx.key = source.skeleton, "retargeters[0]"
    rt = registry.build("retargeter", "mink", {"type": "mink"}, ctx)
    assert rt.hand_frames == () and rt.config.weights["hand_orientation"] == 0.0
    with pytest.raises(ConfigError, match=r"retargeters\[0\]\.weights\.hand_orientation: hand orientation needs bone"):
        registry.build("retargeter", "mink", {"type": "mink", "weights": {"hand_orientation": 1.0}}, ctx)
