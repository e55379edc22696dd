"""The joint layouts the ``positions`` source knows: the SMPL family (from the core), holosoma's OMOMO
SMPL-H order, Human3.6M-17 and COCO-17 (3D). One definition each; the plugin registers their profiles."""

from __future__ import annotations

from retargetkit.humans.layouts import SMPL_24, SMPLH_52, SMPLX_55, JointLayout, layout_from

FINGERS = ("Index", "Middle", "Pinky", "Ring", "Thumb")


def _omomo() -> JointLayout:
    """SMPL-H's 52 joints in the depth-first order holosoma's OMOMO demo data uses (``demo_data/OMOMO_new``)."""
    names = ["Pelvis", "L_Hip", "L_Knee", "L_Ankle", "L_Toe", "R_Hip", "R_Knee", "R_Ankle", "R_Toe",
             "Torso", "Spine", "Chest", "Neck", "Head"]
    parents = [-1, 0, 1, 2, 3, 0, 5, 6, 7, 0, 9, 10, 11, 12]
    for side in ("L", "R"):
        names += [f"{side}_Thorax", f"{side}_Shoulder", f"{side}_Elbow", f"{side}_Wrist"]
        base = len(parents)
        parents += [11, base, base + 1, base + 2]
        wrist = base + 3
        for f in FINGERS:
            for k in (1, 2, 3):
                names.append(f"{side}_{f}{k}")
                parents.append(wrist if k == 1 else len(parents) - 1)
    roles = {"pelvis": "Pelvis", "spine": "Torso", "chest": "Chest", "neck": "Neck", "head": "Head"}
    for side, s in (("left", "L"), ("right", "R")):
        roles.update({f"{side}_shoulder": f"{s}_Thorax", f"{side}_upper_arm": f"{s}_Shoulder",
                      f"{side}_forearm": f"{s}_Elbow", f"{side}_hand": f"{s}_Wrist", f"{side}_upper_leg": f"{s}_Hip",
                      f"{side}_lower_leg": f"{s}_Knee", f"{side}_foot": f"{s}_Ankle", f"{side}_toes": f"{s}_Toe"})
    return layout_from("omomo", "SMPL-H, 52 joints in holosoma's order (OMOMO_new demo data: columns 162:318)",
                       names, parents, roles, spine_chain=("Torso", "Spine", "Chest"))


def _h36m() -> JointLayout:
    """Human3.6M's 17 joints as 3D pose estimators (VideoPose3D and its followers) write them."""
    names = ["Hip", "RHip", "RKnee", "RFoot", "LHip", "LKnee", "LFoot", "Spine", "Thorax", "Neck", "Head",
             "LShoulder", "LElbow", "LWrist", "RShoulder", "RElbow", "RWrist"]
    parents = [-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 9, 8, 11, 12, 8, 14, 15]
    roles = {"pelvis": "Hip", "spine": "Spine", "chest": "Thorax", "neck": "Neck", "head": "Head"}
    for side, s in (("left", "L"), ("right", "R")):
        roles.update({f"{side}_upper_arm": f"{s}Shoulder", f"{side}_forearm": f"{s}Elbow", f"{side}_hand": f"{s}Wrist",
                      f"{side}_upper_leg": f"{s}Hip", f"{side}_lower_leg": f"{s}Knee", f"{side}_foot": f"{s}Foot"})
    return layout_from("h36m17", "Human3.6M, 17 joints (Hip ... RWrist; RFoot/LFoot are the ankles)", names, parents,
                       roles, spine_chain=("Spine", "Thorax"))


def _coco() -> JointLayout:
    """COCO's 17 keypoints in 3D; the pelvis, thorax and head are derived (means of the hips, shoulders, ears)."""
    names = ("nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder", "left_elbow",
             "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee", "right_knee",
             "left_ankle", "right_ankle")
    parents = ("head",) * 5 + ("thorax", "thorax", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
                               "pelvis", "pelvis", "left_hip", "right_hip", "left_knee", "right_knee")
    derived = (("pelvis", None, ("left_hip", "right_hip")), ("thorax", "pelvis", ("left_shoulder", "right_shoulder")),
               ("head", "thorax", ("left_ear", "right_ear")))
    roles = {"pelvis": "pelvis", "chest": "thorax", "head": "head"}
    for side in ("left", "right"):
        roles.update({f"{side}_upper_arm": f"{side}_shoulder", f"{side}_forearm": f"{side}_elbow",
                      f"{side}_hand": f"{side}_wrist", f"{side}_upper_leg": f"{side}_hip",
                      f"{side}_lower_leg": f"{side}_knee", f"{side}_foot": f"{side}_ankle"})
    ee = {r: roles[r] for r in ("head", "left_hand", "right_hand", "left_foot", "right_foot")}
    return JointLayout("coco17", "COCO, 17 keypoints in 3D (nose ... right_ankle); pelvis, thorax, head derived",
                       names, parents, roles, ee, ("thorax",), derived)


OMOMO_52, H36M_17, COCO_17 = _omomo(), _h36m(), _coco()
#: every layout ``layout:`` names
LAYOUTS: dict[str, JointLayout] = {l.name: l for l in (SMPL_24, SMPLH_52, SMPLX_55, OMOMO_52, H36M_17, COCO_17)}
#: the layouts whose profiles this plugin registers (smplh and smplx are the smplx plugin's)
OWN_PROFILES = ("smpl24", "omomo", "h36m17", "coco17")
#: where a layout's joints start in a wider 2-D row (holosoma's OMOMO rows: 591 values, the joints at 162:318)
DEFAULT_COLUMNS = {"omomo": 162}
