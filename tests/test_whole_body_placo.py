"""placo on a floating-base robot (issue 20): the exported URDF's free flyer is MuJoCo's free joint,
MuJoCo's rows mapped to pinocchio's tangent space, mink's frame task on placo's kinematics, and the
whole body on a real walk: planted soles still, nothing below the floor, the root travels, joints
in range, and the same result as mink's."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from conftest import load_robot, shared_clip, stream_trajectory

pytest.importorskip("placo")

WALK = "bandai2/dataset-2_walk_active_001.bvh"


@pytest.fixture(scope="module")
def floater(tmp_path_factory):
    """The small floating-base bundle of tests/floating_robot.py (its pelvis's reference turned 90 degrees)."""
    from floating_robot import write_floating_bundle
    from retargetkit.robots.bundle import get_robot

    return get_robot(str(write_floating_bundle(tmp_path_factory.mktemp("bundle") / "floater")))


def _placo_state(robot, rng):
    """A placo wrapper of ``robot`` and a MuJoCo model of it (frame sites) at one random root pose and
    joint vector, in sync (:class:`retargetkit_placo.whole_body.DofMap`)."""
    import placo

    from retargetkit.retargeting.ik.model import joint_addresses, model_with_frame_sites
    from retargetkit_placo.urdf import bundle_to_urdf
    from retargetkit_placo.whole_body import DofMap

    text, links = bundle_to_urdf(robot)
    wrapper = placo.RobotWrapper("", 0, text)
    model = model_with_frame_sites(robot)
    data = mujoco.MjData(model)
    dmap = DofMap(model, wrapper, robot.base_body)
    qadr, _ = joint_addresses(model, robot)
    quat = rng.normal(size=4)
    data.qpos[dmap.root_qadr:dmap.root_qadr + 3] = rng.normal(size=3)
    data.qpos[dmap.root_qadr + 3:dmap.root_qadr + 7] = quat / np.linalg.norm(quat)
    data.qpos[qadr] = rng.uniform(robot.joint_ranges[:, 0], robot.joint_ranges[:, 1])
    dmap.sync(data)
    return wrapper, links, model, data, dmap


def test_floating_urdf_puts_every_frame_where_mujoco_does(floater):
    """The free body is the URDF's root link and placo's free flyer its MuJoCo pose."""
    from retargetkit.retargeting.ik.model import joint_addresses

    rng = np.random.default_rng(0)
    for _ in range(3):
        wrapper, links, model, data, dmap = _placo_state(floater, rng)
        r = dmap.root_qadr
        q = data.qpos[joint_addresses(model, floater)[0]]
        floater.kinematics.set_q(q, data.qpos[r:r + 3], data.qpos[r + 3:r + 7])
        for frame, link in links.items():
            np.testing.assert_allclose(wrapper.get_T_world_frame(link)[:3, 3], floater.kinematics.frame_position(frame),
                                       atol=1e-9, err_msg=frame)


def test_mujoco_rows_map_to_pinocchio_columns_and_steps_back(floater):
    """A MuJoCo point Jacobian (world linear, body angular free-joint columns) mapped to pinocchio's
    tangent space is placo's own; a pinocchio step integrated the MuJoCo way moves the point by it."""
    from retargetkit.retargeting.ik.model import site_name

    rng = np.random.default_rng(1)
    wrapper, links, model, data, dmap = _placo_state(floater, rng)
    for frame in ("left_foot", "right_hand", "head"):
        sid = model.site(site_name(frame)).id
        jacp = np.zeros((3, model.nv))
        mujoco.mj_jac(model, data, jacp, None, data.site_xpos[sid], int(model.site_bodyid[sid]))
        mapped = dmap.rows(jacp, data)
        own = wrapper.frame_jacobian(links[frame], "local_world_aligned")[:3]
        np.testing.assert_allclose(mapped, own, atol=1e-10, err_msg=frame)
    sid = model.site(site_name("left_foot")).id
    p0 = data.site_xpos[sid].copy()
    dq = rng.normal(size=dmap.nv) * 1e-6
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jac(model, data, jacp, None, p0, int(model.site_bodyid[sid]))
    expected = dmap.rows(jacp, data) @ dq
    mujoco.mj_integratePos(model, data.qpos, dmap.to_mujoco(dq, data), 1.0)
    dmap.sync(data)
    np.testing.assert_allclose(data.site_xpos[sid] - p0, expected, atol=1e-11)
    np.testing.assert_allclose(wrapper.get_T_world_frame(links["left_foot"])[:3, 3], data.site_xpos[sid], atol=1e-9)


def test_frame_task_is_minks(floater):
    """placo's whole-body frame task has mink's FrameTask objective (error and Jacobian) at any pose."""
    import mink

    from retargetkit.retargeting.ik.model import site_name
    from retargetkit_placo.whole_body import FrameTask

    rng = np.random.default_rng(2)
    wrapper, links, model, data, dmap = _placo_state(floater, rng)
    configuration = mink.Configuration(model, data.qpos.copy())
    R = mink.SO3.exp(rng.normal(size=3)).as_matrix()
    p = rng.normal(size=3)
    ours = FrameTask(wrapper, links["left_foot"], 100.0, 5.0)
    ours.set_target(R, p)
    theirs = mink.FrameTask(site_name("left_foot"), "site", position_cost=100.0, orientation_cost=5.0)
    theirs.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R), p))
    H, c = theirs.compute_qp_objective(configuration)  # 1/2 x^T H x + c^T x, MuJoCo's dofs
    A, b = ours.rows()  # |A dq - b|^2, pinocchio's tangent space
    # pinocchio's tangent space from MuJoCo's: dq_pin = M dq_mj
    M = np.zeros((dmap.nv, model.nv))
    M[dmap.pin_v, dmap.dof] = 1.0
    rot = data.xmat[model.body(floater.base_body).id].reshape(3, 3)
    M[0:3, dmap.root_dof:dmap.root_dof + 3] = rot.T
    M[3:6, dmap.root_dof + 3:dmap.root_dof + 6] = np.eye(3)
    Am = A @ M
    np.testing.assert_allclose(Am.T @ Am, H, atol=1e-8 * np.abs(H).max())
    np.testing.assert_allclose(-Am.T @ b, c, atol=1e-8 * np.abs(c).max())


@pytest.fixture(scope="module")
def walk():
    """placo on the whole G1 over 3 s of a real walk (its defaults), the targets, and placo and mink
    at the fixed base's torso cost (2.0) for :func:`test_placo_and_mink_give_the_same_whole_body`."""
    from retargetkit.retargeting.ik.config import IKConfig, parse_ik_config
    from retargetkit_mink.retargeter import MinkRetargeter
    from retargetkit_placo.retargeter import PlacoRetargeter

    from retargetkit.evaluation.metrics import evaluate

    robot = load_robot("g1")
    motion = shared_clip(WALK, 3.0)
    out = {}
    rt = PlacoRetargeter(robot, motion.skeleton, IKConfig())
    traj = rt.retarget(motion)
    targets = rt.whole.build(motion)
    failures, softened = rt.failures, rt.ground_fallbacks["softened"]
    metrics = evaluate(robot, traj, rt.targets(motion))
    for cls in (PlacoRetargeter, MinkRetargeter):
        out[cls.backend] = cls(robot, motion.skeleton, parse_ik_config({"weights": {"torso": 2.0}})).retarget(motion)
    out["placo_default"] = traj
    return robot, motion, out, targets, failures, softened, metrics


def _scored(robot, traj):
    """Per frame: the toe-edge midpoints of both soles ``(T, 2, 3)`` and the lowest geom point's height."""
    from retargetkit.retargeting.ik.ground_rows import FloorRows, PlantedSoles
    from retargetkit.retargeting.ik.model import joint_addresses, model_with_frame_sites, site_name

    model = model_with_frame_sites(robot)
    data = mujoco.MjData(model)
    qadr, _ = joint_addresses(model, robot)
    r = int(model.jnt_qposadr[model.body(robot.base_body).jntadr[0]])
    floor = FloorRows(model)
    soles = PlantedSoles(model, {s: site_name(robot.feet[s].frame) for s in ("left", "right")},
                         {s: robot.feet[s].corners()[:2] for s in ("left", "right")})
    toe, low = np.zeros((len(traj.q), 2, 3)), np.zeros(len(traj.q))
    for t in range(len(traj.q)):
        data.qpos[:] = model.qpos0
        data.qpos[r:r + 3], data.qpos[r + 3:r + 7] = traj.root_pos[t], traj.root_quat[t]
        data.qpos[qadr] = traj.q[t]
        mujoco.mj_kinematics(model, data)
        low[t] = floor.min_height(data)
        toe[t] = [soles.points(data, s).mean(axis=0) for s in ("left", "right")]
    return toe, low


def test_placo_walks_with_still_planted_soles_and_nothing_below_the_floor(walk):
    robot, motion, out, targets, failures, softened, metrics = walk
    traj = out["placo_default"]
    assert traj.root_pos is not None and traj.root_quat is not None
    assert failures == 0 and softened == 0
    toe, low = _scored(robot, traj)
    for i, side in enumerate(("left", "right")):
        planted = targets.feet[side].planted.copy()
        planted[0] = False  # held from the first frame's solve on
        assert planted.sum() > 10, f"{side}: too few planted frames to judge"
        step = np.linalg.norm(np.diff(toe[:, i, :2], axis=0), axis=1)[planted[1:]]  # m per frame, while held
        assert step.max() < 0.002, f"{side} toe moved {step.max() * 1e3:.2f} mm in a planted frame"
        assert (step * motion.fps > 0.01).mean() < 0.05, f"{side} toe slides faster than 1 cm/s too often"
    assert low.min() > -0.01, f"a geom {-low.min() * 100:.1f} cm below the floor"
    travel = np.linalg.norm(traj.root_pos[-1, :2] - traj.root_pos[0, :2])
    target = np.linalg.norm(targets.root_position[-1, :2] - targets.root_position[0, :2])
    assert target > 1.0 and abs(travel - target) < 0.1 * target, f"root travelled {travel:.2f} m of {target:.2f} m"
    lo, hi = robot.joint_ranges[:, 0], robot.joint_ranges[:, 1]
    assert int(((traj.q < lo - 1e-9) | (traj.q > hi + 1e-9)).sum()) == 0
    assert np.all(np.isfinite(traj.q)) and np.allclose(np.linalg.norm(traj.root_quat, axis=1), 1.0)
    # the same, as metrics.json has it
    wb = metrics["whole_body"]
    assert wb["penetration_share"] == 0.0 and wb["foot_sliding_share"] <= 0.05
    assert wb["root_travel_m"] == pytest.approx(wb["root_target_travel_m"], rel=0.1)
    assert metrics["joint_limit_violations"] == 0


def test_placo_and_mink_give_the_same_whole_body(walk):
    """Both back ends solve the same problem (tasks, costs, rows, fallbacks): they give the same
    trajectory but for the QP solvers' round-off (a change to one back end's problem alone, such as
    a trust region or a limit gain, moves the roots by millimetres to centimetres). At the fixed
    base's torso cost: at the floating base's default 0.5 the two take different branches at one
    swing of this clip (a knee 50 deg apart from frame 78), a bifurcation that the QP solvers'
    round-off decides and two iterations per frame do not settle (three do: 0.03 mm apart)."""
    out = walk[2]
    a, b = out["placo"], out["mink"]
    root = np.linalg.norm(a.root_pos - b.root_pos, axis=1)
    assert root.mean() < 0.001, f"roots {root.mean() * 1000:.1f} mm apart on average"
    assert np.abs(a.q - b.q).mean() < 0.002


def test_placo_live_step_walks_on_the_floor():
    """The causal step on a floating base: the root follows, nothing goes below the floor."""
    from retargetkit.evaluation.metrics import evaluate
    from retargetkit.retargeting.ik.config import IKConfig
    from retargetkit_placo.retargeter import PlacoRetargeter

    robot = load_robot("g1")
    motion = shared_clip(WALK, 2.0)
    rt = PlacoRetargeter(robot, motion.skeleton, IKConfig())
    traj = stream_trajectory(rt, motion)
    m = evaluate(robot, traj, rt.targets(motion))
    wb = m["whole_body"]
    assert wb["root_travel_m"] == pytest.approx(wb["root_target_travel_m"], rel=0.15)
    assert wb["penetration_share"] == 0.0 and wb["foot_sliding_share"] <= 0.15
    assert m["joint_limit_violations"] == 0
