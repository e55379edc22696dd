"""Contract checks for robot bundles and plugins, for third parties under pytest.

Each ``check_*`` runs the contract on the shipped demo clip (:func:`demo_motion`) and
returns a :class:`ContractReport`; with ``strict=True`` (the default) it raises
:class:`ContractError`, an ``AssertionError`` listing every failed check, so a test is::

    from retargetkit.testing import check_robot_bundle, check_retargeter

    def test_my_robot():
        check_robot_bundle("path/to/my_bundle")          # or an installed name

    def test_my_retargeter():
        check_retargeter("mine", "torobo")

``retargetkit robot check`` runs :func:`check_robot_bundle` and prints the report.
The checks read axes and positions from the bundle's own model, never assume a robot.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from retargetkit.kinematics import rotations as rot
from retargetkit.kinematics.motion import Motion
from retargetkit.robots.bundle import RobotBundle, get_robot

DEMO_CLIP = Path(__file__).parent / "data" / "demo.bvh"
FK_TOLERANCE_M = 1e-3   # the intermediate skeleton vs the robot's own FK
AXIS_TOLERANCE = 1e-4
IK_RETARGETERS = ("mink", "placo")


class ContractError(AssertionError):
    """One or more contract checks failed (the message lists them)."""


@dataclass
class Check:
    name: str
    ok: bool
    detail: str = ""


@dataclass
class ContractReport:
    """The checks run on one subject, in order."""

    subject: str
    checks: list[Check] = field(default_factory=list)
    numbers: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    @property
    def failures(self) -> list[Check]:
        return [c for c in self.checks if not c.ok]

    def add(self, name: str, ok: bool, detail: str = "") -> bool:
        self.checks.append(Check(name, bool(ok), detail))
        return bool(ok)

    def run(self, name: str, fn: Callable[[], str | None]) -> bool:
        """Run ``fn``: passing returns a detail line (or None); failing raises ``AssertionError``
        (the message is the detail) or any other exception (reported with its type)."""
        try:
            detail = fn()
        except AssertionError as e:
            return self.add(name, False, str(e) or "assertion failed")
        except Exception as e:  # a crash in the code under test is a failed check, reported, not raised
            return self.add(name, False, f"{type(e).__name__}: {' '.join(str(e).split())}")
        return self.add(name, True, detail or "")

    def lines(self) -> list[str]:
        out = [f"{'ok  ' if c.ok else 'FAIL'} {c.name}" + (f": {c.detail}" if c.detail else "") for c in self.checks]
        n = len(self.failures)
        out.append(f"{self.subject}: {len(self.checks) - n} of {len(self.checks)} checks passed" + ("" if n == 0 else f", {n} failed"))
        return out

    def raise_for_failures(self) -> "ContractReport":
        if not self.ok:
            raise ContractError(f"{self.subject}: " + "; ".join(f"{c.name}: {c.detail}" for c in self.failures))
        return self

    def merge(self, other: "ContractReport", prefix: str) -> None:
        for c in other.checks:
            self.checks.append(Check(f"{prefix}: {c.name}", c.ok, c.detail))
        self.numbers.update({f"{prefix}.{k}": v for k, v in other.numbers.items()})


def demo_motion(seconds: float | None = None) -> Motion:
    """The shipped demo clip (mocopi skeleton, with its profile), optionally its first ``seconds``."""
    from retargetkit.formats.bvh import read_bvh
    from retargetkit.humans.profiles import with_profile

    m = read_bvh(DEMO_CLIP)
    m = m.with_skeleton(with_profile(m.skeleton))
    return m.slice(0, int(round(seconds * m.fps))) if seconds else m


def _bundle(robot: RobotBundle | str | Path) -> RobotBundle:
    if isinstance(robot, RobotBundle):
        return robot
    return get_robot(str(robot))


# -- robot bundles ------------------------------------------------------------------------------
def check_robot_bundle(robot: RobotBundle | str | Path, *, retargeters: Iterable[str] = IK_RETARGETERS,
                       clip: Motion | None = None, seconds: float = 6.0, strict: bool = True) -> ContractReport:
    """The bundle contract: the model and skeleton agree (FK within 1 mm, the model's own axes),
    home and T-pose are in range and collision-free, the T-pose is a T, and each installed
    retargeter in ``retargeters`` passes :func:`check_retargeter` on it."""
    from retargetkit import registry

    report = ContractReport(f"robot {robot if not isinstance(robot, RobotBundle) else robot.name}")
    try:
        bundle = _bundle(robot)
    except Exception as e:  # the loader's one-line error is the finding
        report.add("loads", False, f"{type(e).__name__}: {' '.join(str(e).split())}")
        return report.raise_for_failures() if strict else report
    report.subject = f"robot {bundle.name} ({bundle.root})"
    report.add("loads", True, f"{bundle.n_joints} joints, model {bundle.model_path.name}")
    report.run("end effectors and frames", lambda: _frames(bundle))
    report.run("skeleton drives each robot joint once", lambda: _skeleton_shape(bundle))
    report.run("home and T-pose in range, collision-free", lambda: _rest_poses(bundle))
    report.run("T-pose: arms straight out sideways", lambda: _tpose_is_a_t(bundle))
    report.run(f"skeleton FK matches the robot (<= {FK_TOLERANCE_M * 1000:g} mm)", lambda: _fk_consistency(bundle, report))
    report.run("skeleton axes are the model's joint axes at the T-pose", lambda: _axes(bundle))
    report.run("q -> rotations -> q round trip", lambda: _round_trip(bundle))
    installed = registry.all_registered("retargeter")
    motion = clip if clip is not None else demo_motion(seconds)
    for name in retargeters:
        if name not in installed:
            report.add(f"{name}", True, "not installed: skipped")
            continue
        sub = check_retargeter(name, bundle, clip=motion, strict=False)
        report.merge(sub, name)
    return report.raise_for_failures() if strict else report


def _frames(bundle: RobotBundle) -> str:
    ee = dict(bundle.end_effectors)
    missing = [r for r in ("head", "left_hand", "right_hand") if r not in ee]
    assert not missing, f"end_effectors lacks {', '.join(missing)}"
    sk = bundle.intermediate.skeleton
    assert set(sk.end_effectors) >= {"head", "left_hand", "right_hand"}, \
        f"intermediate skeleton end effectors: {sorted(sk.end_effectors)}"
    for e in sk.end_effectors.values():
        assert sk.children(sk.index(e)) == [], f"end joint {e} has children"
    ik = [f for f in ("left_shoulder", "right_shoulder", "torso", "waist") if f not in bundle.frames]
    return f"frames {', '.join(bundle.frames)}" + (f"; without {', '.join(ik)} the IK uses fewer tasks" if ik else "")


def _skeleton_shape(bundle: RobotBundle) -> str:
    inter = bundle.intermediate
    driven = [r for r in inter.robot_joint if r is not None]
    twice = sorted({r for r in driven if driven.count(r) > 1})
    missing = sorted(set(bundle.joint_names) - set(driven))
    assert not twice and not missing, f"driven twice: {twice}; not driven: {missing}"
    return f"{inter.skeleton.n_joints} skeleton joints, {len(driven)} actuated"


def _q_at(bundle: RobotBundle, name: str) -> np.ndarray:
    return bundle.home if name == "home" else bundle.q_from_mapping(bundle.intermediate.tpose)


def _rest_poses(bundle: RobotBundle) -> str:
    import mujoco

    kin = bundle.kinematics
    lo, hi = bundle.joint_ranges[:, 0], bundle.joint_ranges[:, 1]
    for pose in ("home", "tpose"):
        q = _q_at(bundle, pose)
        bad = [n for n, v, a, b in zip(bundle.joint_names, q, lo, hi) if not a - 1e-9 <= v <= b + 1e-9]
        assert not bad, f"{pose}: outside the joint range: {', '.join(bad)}"
        kin.set_q(q)
        mujoco.mj_collision(kin.model, kin.data)
        touching = sorted({tuple(sorted((kin.body_names[kin.model.geom_bodyid[c.geom1]], kin.body_names[kin.model.geom_bodyid[c.geom2]])))
                           for c in kin.data.contact[:kin.data.ncon]
                           if kin.model.geom_bodyid[c.geom1] and kin.model.geom_bodyid[c.geom2] and c.dist < 0})
        assert not touching, f"{pose}: bodies touch: {touching[:4]}"
    return ""


def _tpose_is_a_t(bundle: RobotBundle) -> str:
    from retargetkit.kinematics.fk import forward_kinematics

    inter = bundle.intermediate
    sk = inter.skeleton
    pos, _ = forward_kinematics(sk.parents, sk.offsets, rot.identity((sk.n_joints,)))
    out = []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        hand, shoulder = sk.end_effectors[f"{side}_hand"], sk.roles.get(f"{side}_shoulder")
        assert shoulder, f"no {side}_shoulder role"
        v = pos[sk.index(hand)] - pos[sk.index(shoulder)]
        cos = float(v[0] * sign / np.linalg.norm(v))  # BVH +X = the robot's left
        assert cos > 0.95, f"{side} hand is {math.degrees(math.acos(min(1.0, cos))):.0f} deg off sideways"
        out.append(f"{side} {math.degrees(math.acos(min(1.0, cos))):.1f} deg")
    return "off sideways: " + ", ".join(out)


def _fk_consistency(bundle: RobotBundle, report: ContractReport) -> str:
    from retargetkit.kinematics.fk import forward_kinematics

    inter = bundle.intermediate
    sk = inter.skeleton
    names = list(bundle.joint_names)
    M = inter.axes_from_robot
    kin = bundle.kinematics
    m = kin.model
    jid = {n: m.joint(n).id for n in names}
    tpose = bundle.q_from_mapping(inter.tpose)
    kin.set_q(tpose)
    per_m = {"cm": 100.0, "m": 1.0, "mm": 1000.0}[sk.units]
    rest, _ = forward_kinematics(sk.parents, sk.offsets, rot.identity((sk.n_joints,)))
    rest = rest / per_m
    root_shift = rest[0] - M @ kin.data.xpos[kin.body_id(bundle.base_body)]  # the skeleton root vs the base body
    # a fixed joint rides on the body its nearest actuated ancestor moves (or the base)
    carrier: list[int] = []
    for j in range(sk.n_joints):
        a = j
        while a >= 0 and inter.robot_joint[a] is None:
            a = sk.parents[a]
        carrier.append(kin.body_id(bundle.base_body) if a < 0 else int(m.jnt_bodyid[jid[inter.robot_joint[a]]]))
    local = [kin.data.xmat[b].reshape(3, 3).T @ (M.T @ (rest[j] - root_shift) - kin.data.xpos[b]) for j, b in enumerate(carrier)]
    lo, hi = bundle.joint_ranges[:, 0], bundle.joint_ranges[:, 1]
    qs = np.random.default_rng(2).uniform(lo, hi, size=(100, len(names)))
    pos, _ = forward_kinematics(sk.parents, sk.offsets, inter.rotations_from_q(qs, names))
    pos = pos / per_m
    worst = 0.0
    for t, q in enumerate(qs):
        kin.set_q(q)
        for j, b in enumerate(carrier):
            world = kin.data.xpos[b] + kin.data.xmat[b].reshape(3, 3) @ local[j]
            worst = max(worst, float(np.linalg.norm(pos[t, j] - (M @ world + root_shift))))
    report.numbers["fk_error_mm"] = worst * 1000
    assert worst <= FK_TOLERANCE_M, f"max joint distance {worst * 1000:.3f} mm over 100 random poses"
    return f"max {worst * 1000:.4f} mm over 100 random poses"


def _axes(bundle: RobotBundle) -> str:
    inter = bundle.intermediate
    kin = bundle.kinematics
    kin.set_q(bundle.q_from_mapping(inter.tpose))
    worst = 0.0
    for j in inter.actuated:
        jid = kin.model.joint(inter.robot_joint[j]).id
        worst = max(worst, float(np.max(np.abs(inter.axis[j] * inter.sign[j] - inter.axes_from_robot @ kin.data.xaxis[jid]))))
    assert worst <= AXIS_TOLERANCE, f"largest axis difference {worst:.2e}"
    return f"largest difference {worst:.1e}"


def _round_trip(bundle: RobotBundle) -> str:
    inter = bundle.intermediate
    names = list(bundle.joint_names)
    tpose = bundle.q_from_mapping(inter.tpose)
    lo = np.maximum(bundle.joint_ranges[:, 0], tpose - np.pi + 1e-3)
    hi = np.minimum(bundle.joint_ranges[:, 1], tpose + np.pi - 1e-3)
    qs = np.random.default_rng(3).uniform(lo, hi, size=(100, len(names)))
    back = inter.q_from_rotations(inter.rotations_from_q(qs, names), names)
    err = float(np.max(np.abs(back - qs)))
    assert err < 1e-6, f"max difference {err:.2e} rad"
    return ""


# -- retargeters ---------------------------------------------------------------------------------
def check_retargeter(retargeter: str | Callable[..., Any], robot: RobotBundle | str | Path, *,
                     config: Mapping[str, Any] | None = None, clip: Motion | None = None, seconds: float = 6.0,
                     strict: bool = True) -> ContractReport:
    """The Retargeter contract on ``clip`` (default: the demo clip): built through its registered
    factory (or ``retargeter(config, context)``); ``retarget`` (with and without ``progress``) and
    ``step`` give finite joint values within the ranges, in the robot's joint order; ``reset``
    restarts; a non-finite input frame gives a finite command; the hands follow the human."""
    from retargetkit.retargeter import Retargeter

    bundle, report, motion, make = _subject("retargeter", retargeter, robot, config, clip, seconds)
    built: dict[str, Any] = {}

    def build() -> str:
        rt = make()
        assert isinstance(rt, Retargeter), f"the factory returned {type(rt).__name__}, not a Retargeter"
        built["rt"] = rt
        return type(rt).__name__

    if not report.run("builds", build):
        return report.raise_for_failures() if strict else report
    rt = built["rt"]
    lo, hi = bundle.joint_ranges[:, 0] - 1e-6, bundle.joint_ranges[:, 1] + 1e-6

    def valid(q: np.ndarray, what: str) -> None:
        assert np.all(np.isfinite(q)), f"{what}: non-finite joint values"
        out = np.flatnonzero(np.any((q < lo) | (q > hi), axis=tuple(range(q.ndim - 1))) if q.ndim > 1 else (q < lo) | (q > hi))
        assert out.size == 0, f"{what}: outside the joint range: {', '.join(bundle.joint_names[i] for i in out[:4])}"

    def offline() -> str:
        seen: list[int] = []
        t0 = time.perf_counter()
        traj = rt.retarget(motion, progress=seen.append)
        wall = time.perf_counter() - t0
        assert tuple(traj.joint_names) == tuple(bundle.joint_names), "joint names are not the robot's, in its order"
        assert traj.q.shape == (motion.n_frames, bundle.n_joints), f"shape {traj.q.shape}"
        valid(traj.q, "retarget")
        assert sum(seen) == motion.n_frames, f"progress() reported {sum(seen)} frames of {motion.n_frames}"
        built["traj"] = traj
        report.numbers["ms_per_frame"] = 1000 * wall / motion.n_frames
        return f"{motion.n_frames} frames, {1000 * wall / motion.n_frames:.2f} ms/frame"

    def streaming() -> str:
        rt.reset()
        n = min(motion.n_frames, 30)
        first = np.array([rt.step(motion.slice(max(0, t - 1), t + 1)) for t in range(n)])
        assert first.shape == (n, bundle.n_joints), f"step shape {first.shape[1:]}"
        valid(first, "step")
        rt.reset()
        again = np.array([rt.step(motion.slice(max(0, t - 1), t + 1)) for t in range(n)])
        d = float(np.max(np.abs(again - first)))
        assert d < 1e-6, f"after reset() the same frames give different commands (max {d:.2e} rad)"
        return ""

    def nonfinite() -> str:
        rt.reset()
        rt.step(motion.slice(0, 1))
        from dataclasses import replace

        one = motion.slice(1, 2)
        with np.errstate(invalid="ignore"):
            q = rt.step(replace(one, rotations=np.full_like(one.rotations, np.nan)))
        valid(np.asarray(q), "step on a NaN frame")
        return ""

    def follows() -> str:
        from retargetkit.evaluation.limb_error import human_limbs, limb_relative_errors_cm, robot_limbs, robot_positions_m
        from retargetkit.retargeting.targets import TargetBuilder

        assert "traj" in built, "no retarget() output"
        ref = TargetBuilder(bundle, motion.skeleton).human_world(motion)
        err = limb_relative_errors_cm(ref, human_limbs(motion.skeleton), robot_positions_m(bundle, built["traj"]), robot_limbs(bundle))
        reach = _arm_reach_cm(bundle)
        report.numbers.update({f"limb_error_cm.{k}": v for k, v in err.items()})
        worst = max(err["left_hand"], err["right_hand"]) / reach
        assert worst < 0.5, f"hands {err['left_hand']:.1f} / {err['right_hand']:.1f} cm RMS off, half the arm's reach ({reach:.0f} cm)"
        return f"limb-relative error head / hands {err['head']:.1f} / {err['left_hand']:.1f} / {err['right_hand']:.1f} cm (arm reach {reach:.0f} cm)"

    report.run("retarget(motion, progress=...) in range and finite", offline)
    report.run("step() after reset() in range, finite, repeatable", streaming)
    report.run("a NaN input frame gives a finite command", nonfinite)
    report.run("hands follow the human (limb-relative)", follows)
    return report.raise_for_failures() if strict else report


def _subject(kind: str, plugin: str | Callable[..., Any], robot: RobotBundle | str | Path, config: Mapping[str, Any] | None,
             clip: Motion | None, seconds: float):
    """The bundle, an empty report, the clip and a maker of the plugin under test: through its
    registered factory (and config class) for a name, else ``plugin(config, context)``."""
    from retargetkit import registry
    from retargetkit.context import BuildContext

    bundle = _bundle(robot)
    name = plugin if isinstance(plugin, str) else getattr(plugin, "__name__", kind)
    motion = clip if clip is not None else demo_motion(seconds)
    cfg = dict(config or {"type": name})
    ctx = BuildContext(robot=bundle, human=motion.skeleton, fps=motion.fps, key=kind)
    make = (lambda: registry.build(kind, name, cfg, ctx)) if isinstance(plugin, str) else (lambda: plugin(cfg, ctx))
    return bundle, ContractReport(f"{kind} {name} on {bundle.name}"), motion, make


def _arm_reach_cm(bundle: RobotBundle) -> float:
    from retargetkit.kinematics.fk import forward_kinematics

    sk = bundle.intermediate.skeleton
    pos, _ = forward_kinematics(sk.parents, sk.offsets, rot.identity((sk.n_joints,)))
    scale = {"cm": 1.0, "m": 100.0, "mm": 0.1}[sk.units]
    return float(np.linalg.norm(pos[sk.index(sk.end_effectors["left_hand"])] - pos[sk.index(sk.roles["left_shoulder"])])) * scale


# -- live sources -----------------------------------------------------------------------------
def check_live_source(make_source: Callable[[], Any], feed: Callable[[Any, Motion], None], *,
                      clip: Motion | None = None, n_frames: int = 20, timeout: float = 5.0,
                      strict: bool = True) -> ContractReport:
    """The LiveSource contract: ``make_source()`` builds the source (adapted by
    :func:`~retargetkit.source.as_live` if it only implements ``frames()``); ``feed(source, motion)``
    sends ``motion``'s frames to it the way the device would (for mocopi: UDP datagrams to
    its address). Then: the skeleton comes (with the roles the retargeters need); :meth:`drain`
    gives every fed frame once, in order, as 1-frame motions on that skeleton, without waiting;
    :meth:`latest` is the newest and is not consumed; :meth:`stats` is a mapping of counts;
    :meth:`close` is idempotent and ends :meth:`frames`."""
    from retargetkit.source import LiveSource, as_live
    from retargetkit.retargeting.targets import REQUIRED_ROLES

    motion = (clip if clip is not None else demo_motion()).slice(0, n_frames)
    report = ContractReport("live source")
    state: dict[str, Any] = {}

    def build() -> str:
        src = make_source()
        state["raw"] = src
        state["src"] = as_live(src)
        report.subject = f"live source {state['src'].describe()}"
        return "" if isinstance(src, LiveSource) else f"{type(src).__name__} is not a LiveSource: adapted by as_live"

    if not report.run("builds", build):
        return report.raise_for_failures() if strict else report
    src = state["src"]

    def skeleton() -> str:
        feed(state["raw"], motion.slice(0, 1))
        sk = src.wait_for_skeleton(timeout)
        missing = [r for r in REQUIRED_ROLES if not sk.has_role(r)]
        assert not missing, f"the skeleton lacks roles {missing}"
        state["sk"] = sk
        return f"{sk.n_joints} joints, profile {sk.profile}"

    def drain() -> str:
        import time

        t_end = time.monotonic() + timeout
        got = list(src.drain())
        feed(state["raw"], motion)
        while time.monotonic() < t_end:
            got += src.drain()
            if len(got) >= motion.n_frames:
                break
            time.sleep(0.01)
        fresh = got[-motion.n_frames:]
        assert len(fresh) >= motion.n_frames, f"{len(got)} frames drained, {motion.n_frames} fed"
        seqs = [f.seq for f in got]
        assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs), "drain() frames out of order or repeated"
        for f in fresh:
            assert f.motion.n_frames == 1, "a SourceFrame holds one frame"
            assert f.motion.skeleton.n_joints == state["sk"].n_joints, "frames are not on the announced skeleton"
            assert np.all(np.isfinite(f.motion.rotations)), "non-finite rotations"
        t0 = time.perf_counter()
        again = src.drain()
        took = time.perf_counter() - t0
        assert again == [], "drain() twice gave frames twice"
        assert took < 0.05, f"drain() waited {took * 1000:.0f} ms"
        last = src.latest()
        assert last is not None and last.seq == got[-1].seq, "latest() is not the newest frame"
        assert src.latest() is last, "latest() consumed the frame"
        return f"{len(got)} frames in order"

    def stats() -> str:
        st = src.stats()
        assert isinstance(st, Mapping) and all(isinstance(v, int) for v in st.values()), f"stats() gave {st!r}"
        return ", ".join(f"{k} {v}" for k, v in st.items())

    def close() -> str:
        import threading

        src.close()
        src.close()
        done = threading.Event()
        threading.Thread(target=lambda: (list(src.frames()), done.set()), daemon=True).start()
        assert done.wait(timeout), "frames() does not end after close()"
        return ""

    ok = report.run("the skeleton arrives, with the retargeters' roles", skeleton)
    if ok:
        report.run("drain() / latest(): every frame once, in order, without waiting", drain)
    report.run("stats() counts", stats)
    report.run("close() is idempotent and ends frames()", close)
    return report.raise_for_failures() if strict else report


# -- sinks ------------------------------------------------------------------------------------
def check_sink(sink: str | Callable[..., Any], robot: RobotBundle | str | Path, config: Mapping[str, Any] | None = None, *,
               clip: Motion | None = None, seconds: float = 2.0, strict: bool = True) -> ContractReport:
    """The RobotSink contract: built through its registered factory (or ``sink(config, context)``),
    it takes ``open``, an offline result as the runner hands it over (``metrics`` returns a mapping
    of new keys, merged, then ``write_result``), live ``send`` commands and ``close``; ``outputs()``
    lists paths that exist; ``close(error)`` after a failure leaves no finished-looking result
    behind and raises nothing."""
    from retargetkit.evaluation.metrics import evaluate
    from retargetkit.sink import RetargetResult, RobotSink, sink_metrics
    from retargetkit.trajectory import JointCommand

    bundle, report, motion, build = _subject("sink", sink, robot, config, clip, seconds)

    def make() -> RobotSink:
        s = build()
        assert isinstance(s, RobotSink), f"the factory returned {type(s).__name__}, not a RobotSink"
        return s

    def trajectory():
        from retargetkit.trajectory import JointTrajectory

        q = np.tile(bundle.home, (motion.n_frames, 1))
        lo, hi = bundle.joint_ranges[:, 0], bundle.joint_ranges[:, 1]
        q = q + 0.2 * np.sin(np.linspace(0, np.pi, motion.n_frames))[:, None] * (hi - lo) / 4
        return JointTrajectory(bundle.joint_names, motion.times, bundle.clamp(q))

    def offline() -> str:
        s = make()
        traj = trajectory()
        s.open(bundle, ["contract"])
        result = RetargetResult("contract", traj, motion, bundle, evaluate(bundle, traj, None))
        declared = sink_metrics([s], result)  # a mapping of keys the evaluation does not have
        assert all(isinstance(k, str) for k in declared), f"metrics() keys must be strings: {list(declared)[:3]}"
        result.metrics.update(declared)
        s.write_result(result)
        s.close(None)
        outs = s.outputs()
        missing = [o for o in outs if "://" not in o and not Path(o).exists()]
        assert not missing, f"outputs() lists paths that do not exist: {missing[:3]}"
        return f"outputs: {', '.join(outs) or '(none)'}" + (f"; metrics: {', '.join(declared)}" if declared else "")

    def live() -> str:
        s = make()
        s.open(bundle, ["contract"])
        for t, q in enumerate(trajectory().q[:10]):
            s.send("contract", JointCommand(t, float(t) / motion.fps, bundle.joint_names, q))
        s.close(None)
        return ""

    def failed_run() -> str:
        s = make()
        s.open(bundle, ["contract"])
        s.close(RuntimeError("the run failed"))
        return ""

    report.run("open / metrics / write_result / close, outputs() exist", offline)
    report.run("open / send x 10 / close", live)
    report.run("close(error) after a failed run raises nothing", failed_run)
    return report.raise_for_failures() if strict else report
