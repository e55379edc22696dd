"""The smplx source (AMASS npz through a body model) on a synthetic body model the test writes in the real
file layout; checked against the smplx package's own joints, and run onto the whole G1."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from conftest import run_cli

smplx = pytest.importorskip("smplx")

from retargetkit.humans.layouts import SMPLH_52, SMPLX_55  # noqa: E402

#: a plausible rest skeleton (metres, Y up, facing +Z, left = +X) of the 22 SMPL body joints
BODY_REST = {
    "pelvis": (0, 0, 0), "left_hip": (0.09, -0.08, 0), "right_hip": (-0.09, -0.08, 0), "spine1": (0, 0.1, -0.01),
    "left_knee": (0.1, -0.46, 0.01), "right_knee": (-0.1, -0.46, 0.01), "spine2": (0, 0.23, 0),
    "left_ankle": (0.1, -0.86, -0.03), "right_ankle": (-0.1, -0.86, -0.03), "spine3": (0, 0.3, 0.01),
    "left_foot": (0.11, -0.91, 0.1), "right_foot": (-0.11, -0.91, 0.1), "neck": (0, 0.5, 0),
    "left_collar": (0.07, 0.43, 0), "right_collar": (-0.07, 0.43, 0), "head": (0, 0.6, 0.03),
    "left_shoulder": (0.17, 0.43, 0), "right_shoulder": (-0.17, 0.43, 0), "left_elbow": (0.43, 0.43, 0),
    "right_elbow": (-0.43, 0.43, 0), "left_wrist": (0.68, 0.43, 0), "right_wrist": (-0.68, 0.43, 0),
    "jaw": (0, 0.56, 0.05), "left_eye_smplhf": (0.03, 0.64, 0.08), "right_eye_smplhf": (-0.03, 0.64, 0.08),
}
FINGER_Z = {"index": 0.03, "middle": 0.01, "ring": -0.01, "pinky": -0.03, "thumb": 0.05}
PER_JOINT = 6  # vertices around each joint; the joint regressor averages them


def rest_joints(layout) -> np.ndarray:
    out = []
    for n in layout.joints:
        if n in BODY_REST:
            out.append(BODY_REST[n])
            continue
        side, finger = n.split("_")
        sign, k = (1 if side == "left" else -1), int(finger[-1])
        out.append((sign * (0.7 + 0.03 * k), 0.43 - (0.02 if finger.startswith("thumb") else 0.0),
                    FINGER_Z[finger[:-1]]))
    return np.asarray(out, dtype=np.float64)


def write_body_model(folder: Path, layout, gender: str = "neutral", n_shape: int = 16, seed: int = 0) -> Path:
    """A small body model (``PER_JOINT`` vertices a joint) with the keys smplx loads from a real .npz."""
    rng = np.random.default_rng(seed)
    J = len(layout.joints)
    joints = rest_joints(layout)
    blob = 0.02 * np.concatenate([np.eye(3), -np.eye(3)])  # symmetric: the mean is the joint
    v = (joints[:, None, :] + blob[None]).reshape(-1, 3)
    V = len(v)
    owner = np.repeat(np.arange(J), PER_JOINT)
    jreg = np.zeros((J, V))
    jreg[owner, np.arange(V)] = 1.0 / PER_JOINT
    weights = np.zeros((V, J))
    weights[np.arange(V), owner] = 1.0
    kintree = np.array([[np.iinfo(np.uint32).max] + [p for p in layout.parent_indices[1:]], list(range(J))],
                       dtype=np.uint32)
    arrays = {
        "v_template": v, "shapedirs": 0.01 * rng.normal(size=(V, 3, n_shape)),
        "posedirs": 0.001 * rng.normal(size=(V, 3, (J - 1) * 9)), "J_regressor": jreg, "weights": weights,
        "kintree_table": kintree, "f": np.arange(3 * (V // 3), dtype=np.uint32).reshape(-1, 3),
        "hands_componentsl": np.eye(45), "hands_componentsr": np.eye(45),
        "hands_meanl": np.zeros(45), "hands_meanr": np.zeros(45),
    }
    if layout is SMPLX_55:
        arrays |= {"lmk_faces_idx": np.arange(10, dtype=np.int64), "lmk_bary_coords": np.full((10, 3), 1 / 3),
                   "dynamic_lmk_faces_idx": np.zeros((79, 17), dtype=np.int64),
                   "dynamic_lmk_bary_coords": np.full((79, 17, 3), 1 / 3)}
    kind = "smplh" if layout is SMPLH_52 else "smplx"
    out = folder / kind / f"{kind.upper()}_{gender.upper()}.npz"
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(out, **arrays)
    return out


def amass_clip(layout, frames: int = 45, fps: float = 30.0, seed: int = 1) -> dict:
    """An AMASS-style clip: the body Z up (root turned +90 deg about X), arms waving, knees bending a little."""
    rng = np.random.default_rng(seed)
    J = len(layout.joints)
    t = np.arange(frames) / fps
    poses = np.zeros((frames, J, 3))
    poses[:, 0] = [np.pi / 2, 0, 0]
    idx = {n: i for i, n in enumerate(layout.joints)}
    poses[:, idx["left_shoulder"], 2] = 0.6 * np.sin(2 * np.pi * 0.7 * t)
    poses[:, idx["right_shoulder"], 2] = -0.4 * np.sin(2 * np.pi * 0.5 * t)
    poses[:, idx["left_elbow"], 1] = -0.5 - 0.3 * np.sin(2 * np.pi * t)
    poses[:, idx["right_wrist"], 0] = 0.4 * np.sin(2 * np.pi * t)
    for side in ("left", "right"):
        bend = 0.15 * (1 - np.cos(2 * np.pi * 0.5 * t))
        poses[:, idx[f"{side}_hip"], 0] = -bend
        poses[:, idx[f"{side}_knee"], 0] = 2 * bend
        poses[:, idx[f"{side}_ankle"], 0] = -bend
    poses[:, 22:] += 0.05 * rng.normal(size=(frames, J - 22, 3))  # fingers (and jaw, eyes)
    trans = np.stack([0.02 * np.sin(t), np.zeros(frames), 0.93 - 0.03 * (1 - np.cos(2 * np.pi * 0.5 * t))], axis=1)
    return {"poses": poses.reshape(frames, -1), "trans": trans, "betas": 0.5 * rng.normal(size=16),
            "gender": np.array("male"), ("mocap_framerate" if layout is SMPLH_52 else "mocap_frame_rate"): np.array(fps),
            "dmpls": np.zeros((frames, 8))}


@pytest.fixture
def smplh_setup(tmp_path):
    models = tmp_path / "models"
    write_body_model(models, SMPLH_52, "male")
    clip = tmp_path / "clip_poses.npz"
    np.savez(clip, **amass_clip(SMPLH_52))
    return models, clip


def test_smplh_motion_matches_smplx_model(smplh_setup):
    """FK of the source's motion (rotations, offsets) gives the joints of smplx's own SMPL-H model."""
    import torch

    from retargetkit_smplx.source import read_smplx

    models, clip = smplh_setup
    motion, file = read_smplx(clip, models, up="Y")
    assert file.name == "SMPLH_MALE.npz" and motion.skeleton.names == SMPLH_52.joints
    d = np.load(clip)
    T = len(d["poses"])
    ids = {k: 0 for k in ("nose", "reye", "leye", "rear", "lear", "LBigToe", "LSmallToe", "LHeel", "RBigToe",
                          "RSmallToe", "RHeel")} | {f"{s}{f}": 0 for s in "lr" for f in ("thumb", "index", "middle",
                                                                                             "ring", "pinky")}
    model = smplx.create(str(models), model_type="smplh", gender="male", ext="npz", use_pca=False,
                         flat_hand_mean=True, num_betas=16, batch_size=T, vertex_ids=ids)
    f = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32)
    p = d["poses"]
    out = model(betas=f(np.tile(d["betas"][:model.num_betas], (T, 1))), global_orient=f(p[:, :3]), body_pose=f(p[:, 3:66]),
                left_hand_pose=f(p[:, 66:111]), right_hand_pose=f(p[:, 111:156]), transl=f(d["trans"]))
    theirs = out.joints[:, :52].detach().numpy().astype(np.float64)
    ours = motion.positions()
    assert np.abs(ours - theirs).max() < 1e-5
    assert np.abs(ours[1:] - ours[:1]).max() > 0.05  # the clip moves
    # the default, Z up: the same joints turned so that Z becomes Y
    motion_z, _ = read_smplx(clip, models)
    turned = np.stack([theirs[..., 0], theirs[..., 2], -theirs[..., 1]], axis=-1)
    assert np.abs(motion_z.positions() - turned).max() < 1e-5
    assert motion_z.skeleton.up == "Y" and motion_z.skeleton.forward == "Z"


def test_smplx_motion_matches_smplx_lbs(tmp_path):
    """SMPL-X (165 pose values, 55 joints) against smplx's lbs (what SMPLX.forward computes its joints with;
    the full SMPLX class indexes face vertices a few-hundred-vertex model does not have)."""
    import torch
    from smplx.lbs import lbs

    from retargetkit_smplx.source import read_smplx

    file = write_body_model(tmp_path / "models", SMPLX_55, "neutral")
    data = amass_clip(SMPLX_55)
    data["gender"] = np.array("neutral")
    np.savez(tmp_path / "x.npz", **data)
    motion, used = read_smplx(tmp_path / "x.npz", tmp_path / "models", up="Y")
    assert used == file and motion.skeleton.profile == "smplx"
    m = np.load(file)
    T = len(data["poses"])
    t = lambda a: torch.as_tensor(np.asarray(a, dtype=np.float64))
    parents = t(m["kintree_table"][0].astype(np.int64)).long()
    parents[0] = -1
    n = 10  # a model with fewer than 300 shape directions: smplx uses 10 betas
    _, joints = lbs(t(np.tile(data["betas"][:n], (T, 1))), t(data["poses"]), t(m["v_template"]),
                    t(m["shapedirs"][:, :, :n]), t(m["posedirs"].reshape(-1, m["posedirs"].shape[-1]).T),
                    t(m["J_regressor"]), parents, t(m["weights"]))
    theirs = joints.numpy() + data["trans"][:, None]
    assert np.abs(motion.positions() - theirs).max() < 1e-5


def _pipeline(tmp_path: Path, clip: Path, models: Path, robot: str = "g1", retargeters=("mink", "placo")) -> Path:
    rts = "\n".join(f"  - {{type: {r}}}" for r in retargeters)
    p = tmp_path / "pipe.yaml"
    p.write_text(f"source: {{type: smplx, path: {clip}, model_path: {models}}}\nrobot: {robot}\nretargeters:\n{rts}\n"
                 f"sinks:\n  - {{type: files, dir: {tmp_path / 'out'}}}\n")
    return p


def test_run_onto_the_whole_g1(smplh_setup, tmp_path):
    from retargetkit.formats.runfolder import read_joints_csv

    models, clip = smplh_setup
    proc = run_cli("run", str(_pipeline(tmp_path, clip, models)), timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    frames = len(np.load(clip)["poses"])
    for name in ("mink", "placo"):
        folder = tmp_path / "out" / name
        joints = read_joints_csv(folder / "joints.csv")
        assert len(joints.times) == frames
        assert joints.root_pos is not None and np.isfinite(joints.q).all()
        m = json.loads((folder / "metrics.json").read_text())
        w = m["whole_body"]
        assert w["penetration_share"] < 0.05 and w["floating_share"] < 0.2, w
        assert m["ee_error_cm"]["left_hand"]["mean"] < 10.0, m["ee_error_cm"]


def test_missing_body_model_is_one_line(smplh_setup, tmp_path):
    _, clip = smplh_setup
    empty = tmp_path / "nothing"
    empty.mkdir()
    proc = run_cli("run", str(_pipeline(tmp_path, clip, empty, robot="torobo", retargeters=("mink",))))
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert str(empty / "smplh" / "SMPLH_MALE.npz") in lines[0] and "https://mano.is.tue.mpg.de" in lines[0]
    assert "source.model_path" in lines[0]


@pytest.mark.parametrize("change, expected", [
    (lambda d: d.pop("trans"), "no 'trans' array"),
    (lambda d: d.update(poses=np.zeros((10, 100))), "(array 'poses'): 100 values per frame; expected (T, 156)"),
    (lambda d: d.pop("mocap_framerate"), "no frame rate"),
    (lambda d: d.update(trans=np.zeros((3, 3))), "(array 'trans'): shape (3, 3)"),
    (lambda d: d["poses"].__setitem__((2, 5), np.nan), "NaN or infinite values in frames 2"),
])
def test_malformed_clip_is_one_line(tmp_path, change, expected):
    from retargetkit_smplx.amass import AmassError, read_amass

    data = amass_clip(SMPLH_52)
    change(data)
    bad = tmp_path / "bad.npz"
    np.savez(bad, **data)
    with pytest.raises(AmassError) as info:
        read_amass(bad)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(str(bad)) and expected in msg, msg


def test_malformed_clip_through_the_cli(tmp_path):
    data = amass_clip(SMPLH_52)
    data["poses"] = data["poses"][:, :150]
    np.savez(tmp_path / "bad.npz", **data)
    write_body_model(tmp_path / "models", SMPLH_52, "male")
    proc = run_cli("run", str(_pipeline(tmp_path, tmp_path / "bad.npz", tmp_path / "models", robot="torobo",
                                        retargeters=("mink",))))
    assert proc.returncode != 0 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "source.path" in proc.stderr and "150 values per frame" in proc.stderr


def test_plugins_list_the_source_with_its_extra_and_profiles():
    proc = run_cli("plugins", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    sources = {e["name"]: e for e in out["registered"]["source"]}
    assert sources["smplx"]["extra"] == "smplx" and sources["smplx"]["missing"] == []
    assert "model_path" in sources["smplx"]["config_keys"]
    profiles = {e["name"] for e in out["registered"]["human_profile"]}
    assert {"smplh", "smplx"} <= profiles


def test_profiles_have_the_whole_body_roles():
    from retargetkit.humans.profiles import get_profile
    from retargetkit.retargeting.targets import REQUIRED_ROLES
    from retargetkit.retargeting.whole_body import LEG_ROLES

    for name in ("smplh", "smplx"):
        prof = get_profile(name)
        assert set(REQUIRED_ROLES) | set(LEG_ROLES) <= set(prof.roles), name
        assert prof.up == "Y" and prof.forward == "Z" and prof.units == "m"
