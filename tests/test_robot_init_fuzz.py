"""Fuzzing ``retargetkit robot init`` and ``robot check`` on untrusted robot descriptions.

Small valid synthetic humanoids (MJCF from :mod:`synthetic_robots`, URDF from :func:`urdf_humanoid`)
are mutated: attributes deleted or given wrong, huge or NaN values, joint types changed, elements
deleted, duplicated or moved, link cycles, missing meshes, self-including files, deep trees. Whatever
the file, ``robot init`` either drafts a bundle (which ``robot check`` then reports on) or exits 2
with one line on stderr, never a traceback or a hang. ``robot check`` on a drafted bundle whose
``robot.yaml`` or model was then mutated likewise: a report (exit 0 or 1) whose failures are the
checks' own findings, not crashes, or one line.

The CLI runs in-process, each call under a hard deadline (:mod:`fuzzing`).
"""

from __future__ import annotations

import inspect
import re
import shutil
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from fuzzing import CRASH, assert_one_error_line, cli, forget_bundles, fresh, fuzz_settings, mutate_yaml_data, working_dir
from synthetic_robots import Humanoid


def check_bundle(out: Path) -> None:
    """``robot check OUT --no-ik``: a report (0: all passed, 1: findings), each failure a finding, not a crash."""
    code, stdout, err = cli("robot", "check", str(out), "--no-ik")
    assert "Traceback" not in stdout + err, stdout + err
    if code == 2:  # not a bundle at all
        assert_one_error_line(code, err)
        return
    assert code in (0, 1) and not err.strip(), (code, err)
    fails = [ln for ln in stdout.splitlines() if ln.startswith("FAIL")]
    assert (code == 1) == bool(fails), stdout
    for ln in fails:
        assert not CRASH.search(ln), ln


# -- the valid starting points ------------------------------------------------------------
def urdf_humanoid(arm_dof: int = 4, legs: bool = False) -> str:
    """A small URDF humanoid (facing +x, left = +y): pelvis, a waist hinge, a head hinge, arms of
    ``arm_dof`` hinges and a fixed hand, optionally legs of hip, knee and ankle hinges; every link
    has an inertial and a collision primitive."""
    links, joints = [], []

    def link(name: str, geom: str, origin: str = "0 0 0") -> None:
        links.append(f'<link name="{name}"><inertial><origin xyz="0 0 0"/><mass value="1"/>'
                     f'<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'
                     f'<collision><origin xyz="{origin}"/><geometry>{geom}</geometry></collision></link>')

    def joint(name: str, parent: str, child: str, xyz: str, axis: str, lo: float, hi: float, kind: str = "revolute") -> None:
        limit = f'<limit lower="{lo}" upper="{hi}" effort="10" velocity="3"/>' if kind == "revolute" else ""
        joints.append(f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
                      f'<origin xyz="{xyz}" rpy="0 0 0"/><axis xyz="{axis}"/>{limit}</joint>')

    link("pelvis", '<box size="0.1 0.2 0.1"/>')
    link("torso", '<cylinder radius="0.1" length="0.25"/>', "0 0 0.175")
    joint("waist_yaw", "pelvis", "torso", "0 0 0.1", "0 0 1", -0.6, 0.6)
    link("head", '<sphere radius="0.1"/>', "0 0 0.1")
    joint("head_yaw", "torso", "head", "0 0 0.41", "0 0 1", -1, 1)
    axes = ["0 1 0", "1 0 0", "0 0 1", "0 1 0", "0 0 1", "0 1 0", "1 0 0"]
    for side, s in (("left", 1), ("right", -1)):
        offsets = [f"0 {s * 0.18} 0.3", f"0 {s * 0.03} -0.02", "0 0 -0.03", "0 0 -0.26", "0 0 -0.25", "0 0 -0.04", "0 0 -0.04"]
        ranges = [(-3, 2), (-0.5, 3) if s > 0 else (-3, 0.5), (-2, 2), (-0.2, 2.5), (-2, 2), (-1.5, 1.5), (-1.5, 1.5)]
        parent = "torso"
        for k in range(arm_dof):
            name = f"{side}_arm_{k}"
            nxt = offsets[k + 1] if k + 1 < arm_dof else "0 0 -0.25"
            link(name, '<sphere radius="0.035"/>', " ".join(str(float(v) / 2) for v in nxt.split()))
            joint(f"{name}_joint", parent, name, offsets[k], axes[k], *ranges[k])
            parent = name
        link(f"{side}_hand", '<sphere radius="0.03"/>')
        joint(f"{side}_hand_fixed", parent, f"{side}_hand", "0 0 -0.25", "1 0 0", 0, 0, kind="fixed")
    if legs:
        for side, s in (("left", 1), ("right", -1)):
            link(f"{side}_thigh", '<cylinder radius="0.05" length="0.4"/>', "0 0 -0.2")
            joint(f"{side}_hip_pitch", "pelvis", f"{side}_thigh", f"0 {s * 0.09} -0.05", "0 1 0", -2, 2)
            link(f"{side}_shin", '<cylinder radius="0.045" length="0.34"/>', "0 0 -0.17")
            joint(f"{side}_knee", f"{side}_thigh", f"{side}_shin", "0 0 -0.4", "0 1 0", 0, 2.5)
            link(f"{side}_foot", '<box size="0.18 0.08 0.02"/>', "0.04 0 -0.05")
            joint(f"{side}_ankle", f"{side}_shin", f"{side}_foot", "0 0 -0.4", "0 1 0", -1, 1)
    return f'<robot name="fuzz">{"".join(links)}{"".join(joints)}</robot>'


MJCF_MODELS = [Humanoid(arm_dof=4, waist=1, head=1, legs=False, floating=False).xml(),
               Humanoid(arm_dof=4, waist=0, head=0, legs=True, leg_dof=3).xml(),
               Humanoid(arm_dof=4, waist=1, head=0, legs=False, floating=True, missing_mesh=True).xml()]
URDF_MODELS = [urdf_humanoid(4), urdf_humanoid(4, legs=True)]

# -- mutations ----------------------------------------------------------------------------------
NUMBERS = st.one_of(
    st.sampled_from(["nan", "-nan", "inf", "-inf", "1e308", "-1e308", "1e400", "1e-320", "0", "-0", "-1", "1e6", "-1e6",
                     "3.14159", "0x10", "1_0", "", " ", "abc", "true", "\u0663", "1e", "--1"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)
VALUES = st.one_of(NUMBERS, st.lists(NUMBERS, min_size=2, max_size=12).map(" ".join),
                   st.text(alphabet=st.characters(blacklist_categories=("Cs", "Cc")), max_size=12))
NAMES = st.sampled_from(["", " ", "a b", "left_shoulder", "head", "torso_link", "pelvis", "world", "x/y", "ü", "1",
                         "floating_base", "left_hand", "../x", "a" * 300])
MJCF_JOINT_TYPES = st.sampled_from(["hinge", "slide", "ball", "free", "", "bogus"])
URDF_JOINT_TYPES = st.sampled_from(["revolute", "continuous", "prismatic", "fixed", "floating", "planar", "", "bogus"])


def all_elements(root: ET.Element) -> list[tuple[ET.Element, ET.Element | None]]:
    """Every element of the tree with its parent (None for the root)."""
    out = [(root, None)]
    for parent in root.iter():
        out += [(child, parent) for child in parent]
    return out


def deep_chain(depth: int, urdf: bool, parent_link: str = "torso") -> tuple[list[ET.Element], ET.Element | None]:
    """A chain of ``depth`` hinged bodies (MJCF: one nested element; URDF: links and joints)."""
    if not urdf:
        top = cur = None
        for k in range(depth):
            b = ET.Element("body", name=f"deep{k}", pos="0 0 0.01")
            ET.SubElement(b, "joint", name=f"deep{k}_joint", axis="0 1 0")
            ET.SubElement(b, "geom", size="0.005")
            if cur is None:
                top = b
            else:
                cur.append(b)
            cur = b
        return [top], None
    elems, parent = [], parent_link
    for k in range(depth):
        link = ET.Element("link", name=f"deep{k}")
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "mass", value="0.1")
        ET.SubElement(inertial, "inertia", ixx="0.001", ixy="0", ixz="0", iyy="0.001", iyz="0", izz="0.001")
        joint = ET.Element("joint", name=f"deep{k}_joint", type="revolute")
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=f"deep{k}")
        ET.SubElement(joint, "origin", xyz="0 0 0.01")
        ET.SubElement(joint, "axis", xyz="0 1 0")
        ET.SubElement(joint, "limit", lower="-1", upper="1", effort="1", velocity="1")
        elems += [link, joint]
        parent = f"deep{k}"
    return elems, None


def mutate_xml(data, text: str, urdf: bool, model_name: str) -> str:
    """1 to 4 mutations of the model's XML, drawn by hypothesis."""
    root = ET.fromstring(text)
    kinds = ["delete_attribute", "bad_value", "joint_type", "delete_element", "duplicate_element", "move_element",
             "missing_mesh", "deep_tree", "rename", "scale", "self_include"]
    if urdf:
        kinds += ["cycle", "dangling_link", "second_root"]
    for _ in range(data.draw(st.integers(1, 4), label="n_mutations")):
        elements = all_elements(root)
        kind = data.draw(st.sampled_from(kinds), label="kind")
        el, parent = elements[data.draw(st.integers(0, len(elements) - 1), label="element")]
        if kind == "delete_attribute" and el.attrib:
            del el.attrib[data.draw(st.sampled_from(sorted(el.attrib)), label="attribute")]
        elif kind == "bad_value":
            attrs = sorted(el.attrib) or ["pos"]
            el.set(data.draw(st.sampled_from(attrs + ["range", "size", "mass", "axis", "xyz", "rpy", "value"]), label="attr"),
                   data.draw(VALUES, label="value"))
        elif kind == "joint_type":
            joints = [e for e, _ in elements if e.tag in ("joint", "freejoint")]
            if joints:
                j = joints[data.draw(st.integers(0, len(joints) - 1), label="joint")]
                j.tag = "joint"
                j.set("type", data.draw(URDF_JOINT_TYPES if urdf else MJCF_JOINT_TYPES, label="type"))
        elif kind == "delete_element" and parent is not None:
            parent.remove(el)
        elif kind == "duplicate_element" and parent is not None:
            parent.append(ET.fromstring(ET.tostring(el)))
        elif kind == "move_element" and parent is not None:
            targets = [e for e, _ in all_elements(root) if e is not el and el not in list(e.iter())]
            if targets:
                parent.remove(el)
                targets[data.draw(st.integers(0, len(targets) - 1), label="target")].append(el)
        elif kind == "missing_mesh":
            mesh = data.draw(st.sampled_from(["missing.stl", "../missing.obj", "/nonexistent/x.stl", "", "a b.stl"]), label="file")
            if urdf:
                links = root.findall("link") or [root]
                link = links[data.draw(st.integers(0, len(links) - 1), label="link")]
                c = ET.SubElement(link, data.draw(st.sampled_from(["collision", "visual"]), label="where"))
                ET.SubElement(ET.SubElement(c, "geometry"), "mesh", filename=mesh)
            else:
                asset = root.find("asset") if root.find("asset") is not None else ET.SubElement(root, "asset")
                ET.SubElement(asset, "mesh", name="fuzz_mesh", file=mesh)
                bodies = list(root.iter("body")) or [root]
                ET.SubElement(bodies[data.draw(st.integers(0, len(bodies) - 1), label="body")], "geom", type="mesh",
                              mesh="fuzz_mesh")
        elif kind == "deep_tree":
            depth = data.draw(st.sampled_from([3, 30, 150]), label="depth")  # deeper: test_a_deep_tree
            elems, _ = deep_chain(depth, urdf)
            if urdf:
                root.extend(elems)
            else:
                world = root.find("worldbody")
                bodies = list(root.iter("body")) or [root if world is None else world]
                bodies[data.draw(st.integers(0, len(bodies) - 1), label="body")].extend(elems)
        elif kind == "rename" and ("name" in el.attrib or el.tag in ("link", "joint", "body")):
            el.set("name", data.draw(NAMES, label="name"))
        elif kind == "scale":
            for e in el.iter():
                for a, v in list(e.attrib.items()):
                    try:
                        nums = [float(x) for x in v.split()]
                    except ValueError:
                        continue
                    f = data.draw(st.sampled_from([1e-9, -1.0, 1e3, 1e12]), label="factor")
                    e.set(a, " ".join(repr(x * f) for x in nums))
        elif kind == "self_include" and not urdf:
            root.append(ET.Element("include", file=model_name))
        elif kind == "cycle":
            js = root.findall("joint")
            if len(js) >= 2:
                a, b = (js[data.draw(st.integers(0, len(js) - 1), label=f"joint{k}")] for k in range(2))
                if a.find("child") is not None and b.find("parent") is not None:
                    b.find("parent").set("link", a.find("child").get("link", ""))
                    a.find("child").set("link", b.find("child").get("link", "") if b.find("child") is not None else "")
        elif kind == "dangling_link":
            js = root.findall("joint")
            if js:
                j = js[data.draw(st.integers(0, len(js) - 1), label="joint")]
                which = j.find(data.draw(st.sampled_from(["parent", "child"]), label="end"))
                if which is not None:
                    which.set("link", "no_such_link")
        elif kind == "second_root":
            ET.SubElement(root, "link", name=data.draw(NAMES, label="name"))
    return ET.tostring(root, encoding="unicode")


def run_init(d: Path, name: str, text: str, upper_body: bool, check: bool = True) -> None:
    """``robot init`` on ``text``; ``robot check`` on what it drafted (with ``check``)."""
    src = d / name
    src.write_text(text)
    out = d / "bundle"
    try:
        code, _, err = cli("robot", "init", str(src), "--name", "fuzz", "--out", str(out),
                           *(["--upper-body"] if upper_body else []))
        if code != 0:
            assert_one_error_line(code, err)
            return
        assert "Traceback" not in err, err
        if check:
            check_bundle(out)
    finally:
        forget_bundles()
        shutil.rmtree(d, ignore_errors=True)


@pytest.fixture(scope="module")
def tmp(tmp_path_factory) -> Path:
    """The examples' folder, also the working directory."""
    with working_dir(tmp_path_factory.mktemp("init_fuzz")) as d:
        yield d


def test_the_starting_points_are_valid(tmp):
    """Unmutated, every starting model drafts a bundle that passes robot check."""
    for i, text in enumerate(MJCF_MODELS + URDF_MODELS):
        d = fresh(tmp)
        src = d / ("model.xml" if i < len(MJCF_MODELS) else "model.urdf")
        src.write_text(text)
        assert cli("robot", "init", str(src), "--name", "fuzz", "--out", str(d / "b"))[0] == 0
        assert cli("robot", "check", str(d / "b"), "--no-ik")[0] == 0


def _mutated_descriptions(data, tmp: Path) -> None:
    urdf = data.draw(st.booleans(), label="urdf")
    base = data.draw(st.sampled_from(URDF_MODELS if urdf else MJCF_MODELS), label="model")
    name = "model.urdf" if urdf else "model.xml"
    run_init(fresh(tmp), name, mutate_xml(data, base, urdf, name), data.draw(st.booleans(), label="upper_body"))


@fuzz_settings(slow=False)
@given(data=st.data())
def test_mutated_descriptions(data, tmp):
    _mutated_descriptions(data, tmp)


@pytest.mark.slow
@fuzz_settings(slow=True)
@given(data=st.data())
def test_mutated_descriptions_long(data, tmp):
    _mutated_descriptions(data, tmp)


@fuzz_settings(slow=False)
@given(text=st.one_of(st.text(max_size=300), st.binary(max_size=300).map(lambda b: b.decode("latin-1"))),
       urdf=st.booleans())
def test_random_text(text, urdf, tmp):
    d = fresh(tmp)
    run_init(d, "model.urdf" if urdf else "model.xml", text, False)


# -- robot check on edited bundles ----------------------------------------------------------------
@pytest.fixture(scope="module")
def drafted(tmp) -> dict[str, Path]:
    """Drafted bundles (fixed and floating base) to edit."""
    out = {}
    for key, model in (("fixed", MJCF_MODELS[0]), ("floating", MJCF_MODELS[1])):
        d = fresh(tmp)
        (d / "model.xml").write_text(model)
        assert cli("robot", "init", str(d / "model.xml"), "--name", "fuzz", "--out", str(d / "b"))[0] == 0
        out[key] = d / "b"
    return out


def _edited_bundle(data, drafted: dict[str, Path], tmp: Path) -> None:
    src = drafted[data.draw(st.sampled_from(sorted(drafted)), label="bundle")]
    d = fresh(tmp)
    out = d / "b"
    shutil.copytree(src, out)
    pkg = out / "retargetkit_robot_fuzz"
    if data.draw(st.booleans(), label="edit_yaml"):
        doc = yaml.safe_load((pkg / "robot.yaml").read_text())
        doc = mutate_yaml_data(data, doc)
        (pkg / "robot.yaml").write_text(yaml.safe_dump(doc, sort_keys=False, allow_unicode=True))
    else:
        (pkg / "fuzz.xml").write_text(mutate_xml(data, (pkg / "fuzz.xml").read_text(), False, "fuzz.xml"))
    try:
        check_bundle(out)
    finally:
        forget_bundles()
        shutil.rmtree(d, ignore_errors=True)


@fuzz_settings(slow=False)
@given(data=st.data())
def test_edited_bundles(data, drafted, tmp):
    _edited_bundle(data, drafted, tmp)


@pytest.mark.slow
@fuzz_settings(slow=True)
@given(data=st.data())
def test_edited_bundles_long(data, drafted, tmp):
    _edited_bundle(data, drafted, tmp)


# -- what the fuzzers found (each fixed; kept as plain tests) ----------------------------------
def _draft(tmp: Path, text: str, name: str = "model.xml", *flags: str) -> tuple[int, str, str, Path]:
    d = fresh(tmp)
    (d / name).write_text(text)
    code, out, err = cli("robot", "init", str(d / name), "--name", "fuzz", "--out", str(d / "b"), *flags)
    return code, out, err, d / "b"


def test_a_deep_tree_needs_no_deep_stack(tmp):
    """A chain of 300 links below the pelvis: drafted with a Python stack of 120 frames to spare (the hinge
    depth was recursive: RecursionError on trees of some 600 links)."""
    assert _draft(tmp, urdf_humanoid(4), "model.urdf")[0] == 0  # everything imported before the stack is cut
    root = ET.fromstring(urdf_humanoid(4))
    root.extend(deep_chain(300, urdf=True, parent_link="pelvis")[0])
    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(len(inspect.stack()) + 120)
    try:
        code, _, err, out = _draft(tmp, ET.tostring(root, encoding="unicode"), "model.urdf")
    finally:
        sys.setrecursionlimit(limit)
    assert code == 0, err
    forget_bundles()


def test_unnamed_bodies_and_joints_are_named(tmp):
    """robot.yaml names bodies and joints: unnamed ones got ``None`` into it (a TypeError); now named."""
    root = ET.fromstring(MJCF_MODELS[0])
    for tag in ("body", "joint"):
        for e in root.iter(tag):
            if e.get("name", "").startswith(("right_", "waist")):
                del e.attrib["name"]
    code, out, err, bundle = _draft(tmp, ET.tostring(root, encoding="unicode"))
    assert code == 0, err
    assert "unnamed bodies and joints named" in out
    text = (bundle / "retargetkit_robot_fuzz" / "robot.yaml").read_text()
    assert "joint_" in text and "body_" in text
    assert cli("robot", "check", str(bundle), "--no-ik")[0] == 0
    forget_bundles()


def test_a_hinge_named_floating_base(tmp):
    """The free joint added to a legged model took the name ``floating_base`` even where a hinge had it
    (MuJoCo: repeated name); a base body with joints of its own but no free joint drafts the upper body."""
    xml = MJCF_MODELS[1].replace('<freejoint name="floating_base"/>', "").replace('name="left_knee_joint"', 'name="floating_base"')
    code, out, err, _ = _draft(tmp, xml)
    assert code == 0, err
    assert "added one on the base body" in out
    xml = MJCF_MODELS[1].replace('<freejoint name="floating_base"/>', '<joint name="floating_base" axis="0 0 1"/>')
    code, out, err, _ = _draft(tmp, xml)
    assert code == 0, err
    assert "has joints of its own but no free joint" in out and "(fixed)" in out
    forget_bundles()


def test_robot_check_names_what_an_edited_bundle_lacks(drafted, tmp, capsys):
    """An unnamed body in the bundle's model (the loader's listing of bodies raised TypeError), a skeleton
    without a hand end effector (KeyError in the T-pose check), a T-pose far outside a joint range (ValueError
    in the round trip): findings, not crashes."""
    d = fresh(tmp)
    shutil.copytree(drafted["fixed"], d / "b")
    pkg = d / "b" / "retargetkit_robot_fuzz"
    model = (pkg / "fuzz.xml").read_text()
    (pkg / "fuzz.xml").write_text(model.replace('<body name="head_0_link"', "<body"))
    code, out, _ = cli("robot", "check", str(d / "b"), "--no-ik")
    assert code == 1 and "frames.head.body: unknown body 'head_0_link' (bodies: left_elbow_link," in out, out
    forget_bundles()
    unnamed = re.sub(r'<general [^>]*joint="head_0_joint"[^>]*/>', "", model).replace('name="head_0_joint"', "")
    (pkg / "fuzz.xml").write_text(unnamed)  # the joint, without its servo
    code, out, _ = cli("robot", "check", str(d / "b"), "--no-ik")
    assert code == 1 and re.search(r"model: joint \d+ \(on body 'head_0_link'\) has no name: every hinge and slide "
                                   "joint needs one", out), out
    forget_bundles()
    d = fresh(tmp)
    shutil.copytree(drafted["fixed"], d / "b")
    pkg = d / "b" / "retargetkit_robot_fuzz"
    doc = yaml.safe_load((pkg / "robot.yaml").read_text())
    for j in doc["intermediate_skeleton"]["joints"]:
        if j.get("end_effector") == "left_hand":
            del j["end_effector"]
    first = next(iter(doc["intermediate_skeleton"]["tpose"]))
    doc["intermediate_skeleton"]["tpose"][first] = 100.0
    (pkg / "robot.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
    code, out, _ = cli("robot", "check", str(d / "b"), "--no-ik")
    assert code == 1, out
    assert "FAIL T-pose: arms straight out sideways: no left_hand end effector in the intermediate skeleton" in out
    assert f"FAIL q -> rotations -> q round trip: T-pose more than pi outside the joint range of {first}" in out
    assert not CRASH.search(out), out
    forget_bundles()
