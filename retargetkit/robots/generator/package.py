"""``retargetkit robot init``: a pip-installable robot bundle drafted from an MJCF or URDF.

The folder it writes::

    OUT/pyproject.toml                      distribution retargetkit-robot-NAME, entry point
    OUT/README.md                           what was guessed and what to confirm
    OUT/retargetkit_robot_NAME/__init__.py  registers the bundle (pluggy hook)
    OUT/retargetkit_robot_NAME/robot.yaml   frames, limits, the intermediate skeleton
    OUT/retargetkit_robot_NAME/NAME.xml     the MJCF: the whole body on a floating base (a legged
                                            model), or the upper body on a fixed base (legs frozen)
    OUT/retargetkit_robot_NAME/meshes/      the mesh files that exist (for the viewer)
    OUT/retargetkit_robot_NAME/LICENSE.*    the description's licence files, kept
"""

from __future__ import annotations

import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from retargetkit.errors import ConfigError
from retargetkit.robots.generator.legs import LegDraft, add_sole_box, draft_legs, sole_box_height, sole_corners_world
from retargetkit.robots.generator.model import (LoadedModel, add_free_joint, add_position_actuators, add_primitive_geometry,
                                                exclude_touching_pairs, freeze_joints, has_free_joint, has_position_servos,
                                                load_model, raise_base, robot_bodies_with_collision)
from retargetkit.robots.generator.skeleton import (GeneratedSkeleton, Pose, intermediate_skeleton, neutral, round_in_range,
                                                   solve_tpose, vertical_extent)
from retargetkit.robots.generator.tree import SIDES, BodyPlan, ModelTreeError, plan_upper_body

NAME_RE = re.compile(r"^[a-z][a-z0-9_]*$")
DEFAULT_VELOCITY = 3.0      # rad/s where the model gives none
LEG_VELOCITY = 10.0         # rad/s for leg hinges where the model gives none (legs move faster than arms)
DEFAULT_ACCELERATION = 15.0  # rad/s^2


class RobotInitError(ConfigError):
    """The model cannot be made into a bundle (the message says why)."""


@dataclass
class DraftedBundle:
    """What :func:`draft_bundle` made; ``write`` puts it on disk."""

    name: str
    source: Path
    spec: object
    robot_yaml: dict
    plan_text: list[str]
    notes: list[str] = field(default_factory=list)
    mesh_files: dict[str, Path] = field(default_factory=dict)
    licence_files: list[Path] = field(default_factory=list)
    spdx: str | None = None      # the licence's SPDX identifier, where it was recognised
    whole_body: bool = False     # legs and a floating base (else the upper body on a fixed base)
    upper_body: bool = False     # the upper body was asked for (``--upper-body``)


def _one_line(e: BaseException) -> str:
    """MuJoCo's multi-line parse and compile messages, on one line."""
    return " ".join(str(e).split())[:400]


def _compile(spec, source: Path):
    try:
        return spec.compile()
    except Exception as e:  # mujoco raises ValueError with a multi-line message
        raise RobotInitError(f"MuJoCo cannot compile the model: {_one_line(e)}", str(source)) from None


def _licence(source: Path) -> tuple[str, str | None, list[Path]]:
    """robot.yaml's licence text, the SPDX identifier (None: not recognised) and the licence files."""
    files = sorted(p for p in source.parent.iterdir() if p.is_file() and p.name.upper().startswith(("LICENSE", "LICENCE", "COPYING", "NOTICE")))
    text = " ".join(p.read_text(errors="replace")[:400] for p in files)
    spdx = None
    for pat, ident in (("BSD 3-Clause", "BSD-3-Clause"), ("BSD-3-Clause", "BSD-3-Clause"), ("Apache License", "Apache-2.0"),
                       ("MIT License", "MIT"), ("BSD 2-Clause", "BSD-2-Clause")):
        if pat.lower() in text.lower():
            spdx = ident
            break
    if spdx:
        return f"{spdx}, from {source.name}'s licence ({', '.join(p.name for p in files)}, kept in this package)", spdx, files
    if files:
        return f"see {', '.join(p.name for p in files)} (kept in this package)", None, files
    return f"unknown: no licence file next to {source.name}; confirm before you share this bundle", None, files


def draft_bundle(model_path: str | Path, name: str, upper_body: bool = False) -> DraftedBundle:
    """Read the model, find the body plan, the T-pose and the skeleton; build the bundle's model.

    A legged model is drafted whole, on a floating base (its free joint kept, or one added on the
    base body), unless ``upper_body``: then, as a model without legs, the upper body on a fixed
    base with anything else frozen."""
    source = Path(model_path).resolve()
    if not NAME_RE.match(name):
        raise RobotInitError(f"robot name {name!r}: expected lower case letters, digits and _ (a Python identifier)", key="--name")
    if not source.is_file():
        raise RobotInitError(f"model file {source} not found")
    if source.suffix.lower() not in (".xml", ".mjcf", ".urdf"):
        raise RobotInitError(f"expected an MJCF (.xml) or URDF (.urdf) file, got {source.name}")
    whole = None if upper_body else _whole_body_model(source)
    if isinstance(whole, tuple):
        draft = _finish(name, source, *whole)
    else:
        loaded, model, plan, notes = _upper_body_model(source)
        if whole:  # legs found but not usable
            notes.insert(0, f"legs found but not drafted ({whole}): the upper body on a fixed base")
        draft = _finish(name, source, loaded, model, plan, notes, None)
    draft.upper_body = upper_body
    return draft


def _load(source: Path, keep_free: bool) -> LoadedModel:
    try:
        return load_model(source, keep_free=keep_free)
    except Exception as e:
        raise RobotInitError(f"cannot read the model: {_one_line(e)}", str(source)) from None


def _plan(model, source: Path, keep_legs: bool = False) -> BodyPlan:
    try:
        return plan_upper_body(model, keep_legs=keep_legs)
    except ModelTreeError as e:
        raise RobotInitError(str(e), str(source)) from None


def _freeze(spec, model, plan: BodyPlan, source: Path, notes: list[str], why: str):
    """Freeze ``plan.frozen``; the recompiled model and its new plan."""
    frozen = [model.joint(j).name for j in plan.frozen]
    if not frozen:
        return model, plan
    freeze_joints(spec, frozen, model)
    notes.append(f"{len(frozen)} joints {why}: {', '.join(frozen)}")
    model = _compile(spec, source)
    return model, _plan(model, source, keep_legs=plan.keep_legs)


def _upper_body_model(source: Path) -> tuple[LoadedModel, object, BodyPlan, list[str]]:
    """The upper body on a fixed base: free joints removed, everything but its hinges frozen."""
    loaded = _load(source, keep_free=False)
    notes = list(loaded.notes)
    model = _compile(loaded.spec, source)
    plan = _plan(model, source)
    model, plan = _freeze(loaded.spec, model, plan, source, notes, "outside the upper body's hinges frozen at 0 (legs stand straight)")
    return loaded, model, plan, notes


def _whole_body_model(source: Path) -> tuple[LoadedModel, object, BodyPlan, list[str], LegDraft] | str | None:
    """The whole body on a floating base; None where the model has no legs, why where its legs
    cannot be drafted."""
    loaded = _load(source, keep_free=True)
    spec, notes = loaded.spec, list(loaded.notes)
    model = _compile(spec, source)
    plan = _plan(model, source, keep_legs=True)
    if not plan.keep_legs:
        return None
    base = model.body(plan.base_body).name
    if not has_free_joint(model, plan.base_body):
        if int(model.body_jntnum[plan.base_body]):
            return f"the base body {base} has joints of its own but no free joint"
        add_free_joint(spec, base)
        notes.append(f"the model has no free joint: added one on the base body {base} (a legged robot's floating base)")
        model = _compile(spec, source)
        plan = _plan(model, source, keep_legs=True)
    model, plan = _freeze(spec, model, plan, source, notes, "outside the driven hinges frozen at 0")
    try:
        legs = draft_legs(model, plan.legs)
    except ModelTreeError as e:
        return str(e)
    notes += legs.notes
    if not all(s.from_geometry for s in legs.soles.values()):
        for s in legs.soles.values():
            if not s.from_geometry:
                add_sole_box(spec, model, s, sole_box_height(model, legs.parts[s.side], s, legs.home))
        model = _compile(spec, source)
    dz = -floor_offset(model, plan, legs)
    raise_base(spec, base, dz)
    model = _compile(spec, source)
    notes.append(f"base {base} at {model.qpos0[model.jnt_qposadr[_free_joint(model, plan.base_body)] + 2]:.4f} m "
                 "(the free joint's reference pose): the soles flat on the floor (z = 0) at home")
    return loaded, model, plan, notes, legs


def _free_joint(model, body: int) -> int:
    import mujoco

    return next(j for j in range(model.njnt) if int(model.jnt_bodyid[j]) == body
                and int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE))


def _home_q(model, plan: BodyPlan, legs: LegDraft | None) -> dict[int, float]:
    """Home (joint id -> rad): the driven hinges at 0 or their neutral value, the legs' home values."""
    q = {j: neutral(model, j) for j in plan.driven_joints()}
    q.update(legs.home if legs is not None else {})
    return q


def floor_offset(model, plan: BodyPlan, legs: LegDraft, q: dict[int, float] | None = None) -> float:
    """World z (m) of the lowest sole corner at ``q`` (default: home)."""
    pose = Pose(model)
    pose.set(_home_q(model, plan, legs) if q is None else q)
    return float(min(sole_corners_world(pose, s)[:, 2].min() for s in legs.soles.values()))


def _finish(name: str, source: Path, loaded: LoadedModel, model, plan: BodyPlan, notes: list[str],
            legs: LegDraft | None) -> DraftedBundle:
    """T-pose, skeleton, collision geometry, servos and robot.yaml of the prepared model."""
    spec = loaded.spec
    for side, arm in plan.arms.items():
        if not 4 <= len(arm.joints) <= 7:
            notes.append(f"the {side} arm has {len(arm.joints)} hinges (4-7 tested)")
    tpose = solve_tpose(model, plan, legs.home if legs is not None else None)
    skel = intermediate_skeleton(model, plan, tpose, legs)
    notes += skel.notes

    # collision geometry
    structure = {plan.base_body, plan.chest_body} | {int(model.jnt_bodyid[j]) for j in plan.driven_joints()}
    bodies_without = sorted(structure - robot_bodies_with_collision(model))  # the bodies the hinges move
    if bodies_without:
        points = _rest_points(model, skel, plan)
        floor = None if legs is None else floor_offset(model, plan, legs, {})
        n = add_primitive_geometry(spec, model, plan, points, floor=floor)
        notes.append(f"{len(bodies_without)} of the {len(structure)} moving bodies had no collision geometry: "
                     f"built {n} primitive capsules between the joint origins")
        model = _compile(spec, source)
    if not has_position_servos(model):
        had = model.nu
        n = add_position_actuators(spec, model)
        notes.append(f"the model has no position servos ({had} other actuators): {n} position servos (kp 100, kv 10, "
                     "armature 0.1) for the physics mode instead (confirm the gains)")
        model = _compile(spec, source)
    home_q = _home_q(model, plan, legs)
    poses = []
    for q in (home_q, tpose):
        qpos = model.qpos0.copy()
        for j, v in q.items():
            qpos[model.jnt_qposadr[j]] = v
        poses.append(qpos)
    excluded = exclude_touching_pairs(spec, model, poses)
    if excluded:
        notes.append(f"{len(excluded)} body pairs touching at home or the T-pose excluded from contacts")
        model = _compile(spec, source)
    bottom, top = vertical_extent(model, {} if legs is None else home_q)
    height = top - min(bottom, 0.0)  # above the floor (z = 0), or above the lowest point where that is lower

    licence, spdx, licence_files = _licence(source)
    data = _robot_yaml(name, source, model, plan, legs, skel, home_q, height, licence,
                       _velocity_limits(model, plan, loaded, notes))
    text = _plan_lines(model, plan, tpose, skel, height, legs)
    return DraftedBundle(name, source, spec, data, text, notes, loaded.mesh_files, licence_files, spdx, legs is not None)


def _velocity_limits(model, plan: BodyPlan, loaded: LoadedModel, notes: list[str]) -> dict[str, float]:
    """``default``, the model's own limits (a URDF's ``<limit velocity>``), leg hinges without one at
    :data:`LEG_VELOCITY`."""
    import mujoco

    hinges = [model.joint(j).name for j in range(model.njnt) if int(model.jnt_type[j]) != int(mujoco.mjtJoint.mjJNT_FREE)]
    from_model = {n: v for n, v in loaded.velocity_limits.items() if n in hinges}
    legs = [model.joint(j).name for j in plan.leg_joints() if model.joint(j).name not in from_model]
    vel: dict[str, float] = {"default": DEFAULT_VELOCITY}
    vel.update({n: round(v, 4) for n, v in from_model.items()})
    vel.update({n: LEG_VELOCITY for n in legs})
    if len(from_model) < len(hinges):
        leg_text = f", {len(legs)} leg hinges {LEG_VELOCITY} rad/s" if legs else ""
        notes.append(f"velocity limits: {len(from_model)} of {len(hinges)} from the model{leg_text}, "
                     f"the others {DEFAULT_VELOCITY} rad/s (confirm)")
    return vel


def _robot_yaml(name: str, source: Path, model, plan: BodyPlan, legs: LegDraft | None, skel: GeneratedSkeleton,
                home_q: dict[int, float], height: float, licence: str, vel: dict[str, float]) -> dict:
    jname = lambda j: model.joint(j).name
    ee = {"head": "head", "left_hand": "left_hand", "right_hand": "right_hand"}
    counts = (f"{len(plan.waist.joints)} waist, {len(plan.head.joints)} head and 2 x {len(plan.arms['left'].joints)} "
              "arm hinges")
    data = {"name": name, "model": f"{name}.xml", "license": licence}
    if legs is None:
        data["description"] = (f"{name}: upper body drafted by `retargetkit robot init` from {source.name}: {counts} "
                               f"({model.njnt} in all) on a fixed base. Faces +x, left = +y, z up.")
    else:
        n_leg = len(plan.legs["left"].joints)
        data["description"] = (f"{name}: whole body drafted by `retargetkit robot init` from {source.name}: 2 x {n_leg} leg, "
                               f"{counts} ({len(plan.driven_joints())} in all) on a floating base. Faces +x, left = +y, "
                               "z up, the soles on the floor (z = 0) at home.")
        ee.update(left_foot="left_foot", right_foot="right_foot")
    data["height"] = round(height, 4)
    data["base_body"] = model.body(plan.base_body).name
    if legs is not None:
        data["base"] = "floating"
        data["feet"] = {s: {"frame": f"{s}_foot", "size": [round(v, 4) for v in legs.soles[s].size]} for s in SIDES}
        data["legs"] = {s: [jname(j) for j in legs.parts[s].leg_joints] for s in SIDES}
    data.update({
        "velocity_limits": vel,
        "acceleration_limits": {"default": DEFAULT_ACCELERATION},
        "home": {jname(j): round_in_range(model, j, v) for j, v in home_q.items() if v != 0},
        "frames": skel.frames,
        "end_effectors": ee,
        "intermediate_skeleton": skel.block,
    })
    return data


def _rest_points(model, skel: GeneratedSkeleton, plan: BodyPlan) -> dict[str, np.ndarray]:
    """World points at q = 0 the primitive geometry is built around."""
    import mujoco

    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)

    def frame(name: str) -> np.ndarray:
        f = skel.frames[name]
        b = model.body(f["body"]).id
        return d.xpos[b] + d.xmat[b].reshape(3, 3) @ np.asarray(f.get("pos", [0.0, 0.0, 0.0]))

    return {
        "left_shoulder": d.xanchor[plan.arms["left"].joints[0]].copy(),
        "right_shoulder": d.xanchor[plan.arms["right"].joints[0]].copy(),
        "chest": frame("torso"), "head": frame("head"),
        "left_hand": frame("left_hand"), "right_hand": frame("right_hand"),
    }


def _plan_lines(model, plan: BodyPlan, tpose: dict[int, float], skel: GeneratedSkeleton, height: float,
                legs: LegDraft | None = None) -> list[str]:
    jn = lambda js: ", ".join(model.joint(j).name for j in js) or "(none)"
    lines = [
        f"base body    {model.body(plan.base_body).name} ({'fixed' if legs is None else 'floating'})",
        f"waist        {jn(plan.waist.joints)}",
        f"chest body   {model.body(plan.chest_body).name}",
        f"head         {jn(plan.head.joints)}",
        f"left arm     {jn(plan.arms['left'].joints)}",
        f"right arm    {jn(plan.arms['right'].joints)}",
    ]
    if legs is not None:
        lines += [f"{side + ' leg':<12} {jn(plan.legs[side].joints)}" for side in SIDES]
        lines.append("knees        " + ", ".join(model.joint(p.chain.joints[p.knee]).name for p in legs.parts.values()))
        lines.append("feet         " + ", ".join(
            f"{s.side} sole {s.size[0]:.3f} x {s.size[1]:.3f} m on {model.body(s.body).name}" for s in legs.soles.values()))
    lines += [
        "T-pose       " + (", ".join(f"{model.joint(j).name} {v:+.4f}" for j, v in tpose.items() if v) or "q = 0"),
        "roles        " + ", ".join(f"{k}={v}" for k, v in skel.block["roles"].items()),
        "frames       " + ", ".join(f"{k}={v['body']}" for k, v in skel.frames.items()),
    ]
    if legs is None:
        lines.append(f"height       {height:.3f} m (top of the geometry at q = 0 above z = 0, or above its lowest point)")
    else:
        lines.append(f"height       {height:.3f} m (floor to the top of the geometry at home, the soles on z = 0)")
    return lines


def _dump_robot_yaml(data: dict, header: list[str]) -> str:
    """robot.yaml: block style, one flow line per skeleton joint."""
    flow = lambda x: yaml.safe_dump(x, default_flow_style=True, width=10_000, sort_keys=False).strip()
    out = [f"# {h}" if h else "#" for h in header]
    for key, value in data.items():
        if key == "intermediate_skeleton":
            out.append("intermediate_skeleton:")
            for k, v in value.items():
                if k == "joints":
                    out.append("  joints:")
                    out += [f"    - {flow(j)}" for j in v]
                elif k == "axes_from_robot":
                    out.append(f"  axes_from_robot: {flow(v)}   # BVH = M @ robot: Y up, facing +Z, robot's left = +X")
                else:
                    out.append("  " + yaml.safe_dump({k: v}, sort_keys=False, width=10_000).strip().replace("\n", "\n  "))
        elif key in ("feet", "legs"):
            out.append(f"{key}:")
            out += [f"  {k}: {flow(v)}" for k, v in value.items()]
        elif key == "frames":
            out.append("frames:                     # body + offset in the body frame (m)")
            out += [f"  {k}: {flow(v)}" for k, v in value.items()]
        else:
            out.append(yaml.safe_dump({key: value}, sort_keys=False, width=100).strip())
    return "\n".join(out) + "\n"


PYPROJECT = """[build-system]
requires = ["setuptools>=77", "wheel"]
build-backend = "setuptools.build_meta"

[project]
name = "retargetkit-robot-{dist}"
version = "0.1.0"
description = "{name} robot bundle for retargetkit (drafted by retargetkit robot init from {source})."
requires-python = ">=3.10"
{license}dependencies = ["retargetkit>=0.1"]

[project.entry-points.retargetkit]
{name} = "{pkg}"

[tool.setuptools.packages.find]
include = ["{pkg}*"]

[tool.setuptools.package-data]
{pkg} = ["*.yaml", "*.xml", "*.json", "*.safetensors", "LICENSE*", "meshes/*", "models/*"]
"""

INIT = '''"""{name} robot bundle for retargetkit (drafted by ``retargetkit robot init`` from {source})."""

from __future__ import annotations

from pathlib import Path

from retargetkit.hookspecs import hookimpl

BUNDLE_DIR = Path(__file__).parent


@hookimpl
def retargetkit_register_robots(register):
    register("{name}", BUNDLE_DIR / "robot.yaml", description={description!r})
'''


def write_bundle(draft: DraftedBundle, out: str | Path, force: bool = False) -> Path:
    """Write the package folder; refuses to overwrite a non-empty folder unless ``force``."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise RobotInitError(f"{out} is a file, expected a folder to write the package into", key="--out")
    if out.exists() and any(out.iterdir()) and not force:
        raise RobotInitError(f"output folder {out} is not empty (use --force to overwrite)", key="--out")
    try:
        return _write(draft, out)
    except OSError as e:
        raise RobotInitError(f"cannot write the package: {e.strerror or e} ({e.filename or out})", key="--out") from None


def _write(draft: DraftedBundle, out: Path) -> Path:
    pkg_name = f"retargetkit_robot_{draft.name}"
    pkg = out / pkg_name
    pkg.mkdir(parents=True, exist_ok=True)
    spec = draft.spec
    if draft.mesh_files:
        (pkg / "meshes").mkdir(exist_ok=True)
        spec.meshdir = "meshes"
        spec.modelfiledir = str(pkg)  # the copied meshes resolve next to the written model
        for m in spec.meshes:
            src = draft.mesh_files[m.name]
            shutil.copy2(src, pkg / "meshes" / src.name)
            m.file = src.name
    (pkg / f"{draft.name}.xml").write_text(spec.to_xml())
    for f in draft.licence_files:
        shutil.copy2(f, pkg / (f.name if f.name.upper().startswith("LICENSE") else f"LICENSE.{f.name}"))
    flag = " --upper-body" if draft.upper_body else ""
    header = [f"{draft.name} robot bundle for retargetkit. Schema: retargetkit/robots/schema.py.",
              f"Drafted by `retargetkit robot init {draft.source.name} --name {draft.name}{flag}`: what it guessed is",
              "listed in ../README.md; check it with `retargetkit robot check` after any edit.", ""]
    (pkg / "robot.yaml").write_text(_dump_robot_yaml(draft.robot_yaml, header))
    desc = draft.robot_yaml["description"].split(":")[0]
    (pkg / "__init__.py").write_text(INIT.format(name=draft.name, source=draft.source.name, description=desc))
    licence = f'license = "{draft.spdx}"\n' if draft.spdx else ""
    (out / "pyproject.toml").write_text(PYPROJECT.format(dist=draft.name.replace("_", "-"), name=draft.name, pkg=pkg_name,
                                                         source=draft.source.name, license=licence))
    (out / "README.md").write_text(readme(draft))
    return out


def readme(draft: DraftedBundle) -> str:
    lines = [f"# retargetkit-robot-{draft.name.replace('_', '-')}", "",
             f"Drafted by `retargetkit robot init` from `{draft.source.name}`.", "",
             "## What was guessed", "", "```", *draft.plan_text, "```", "",
             "## Confirm", "", *[f"- {n}" for n in draft.notes],
             "- the frames' offsets (the hand frame is one segment beyond the last arm joint, not the palm centre)",
             "- the velocity and acceleration limits",
             *(["- the soles (`feet`: each sole's size and its `*_foot` frame at the sole's centre, on its underside) and "
                "the home pose (the soles flat on the floor, z = 0, at the free joint's reference pose)"]
               if draft.whole_body else []), "",
             "## Use", "", "```", f"retargetkit robot check {'.'}", "pip install .", f"retargetkit robots   # lists {draft.name}", "```", ""]
    return "\n".join(lines)
