"""Configuration of the IK retargeters (shared by ``mink`` and ``placo``).

A retargeter entry of a pipeline file, all keys optional::

    - type: mink              # or placo
      weights:                # task costs (position tasks: per metre; orientation: per radian)
        head: 8.0
        left_wrist: 10.0      # the wrists, where the limb-relative error measures the hands
        right_wrist: 10.0
        left_hand: 2.0        # the palms (from the human hand's orientation where the profile has a T-pose)
        right_hand: 2.0
        left_elbow: 1.0       # any TargetBuilder frame; 0 disables its task
        right_elbow: 1.0
        torso: 2.0            # torso orientation task
        hand_orientation: 1.0 # orientation of the hand frames' bodies from the human hands (off, with a
                              # note in the trajectory's info, where the human profile has no T-pose)
        posture: 0.1          # regularisation toward the robot's home pose (per radian)
        velocity: 0.0         # cost of q - q_prev (per radian): smoothing against the previous frame
        acceleration: 0.0     # cost of q - (2 q_prev - q_prev2) (per radian): penalises velocity changes
      gains: {position: 1.0, orientation: 1.0, posture: 1.0}
      iterations: 4           # IK iterations per frame (warm-started from the previous frame)
      first_frame_iterations: 50  # the first frame after reset: converged from the start pose, no velocity limit
      first_frame_damping: null  # damping of the first frame (null: the same as damping)
      tolerance: 1.0e-4       # stop iterating once the largest joint step (rad) is below this
      damping: 5.0            # Levenberg-Marquardt damping of every iteration's step (per rad^2)
      solver: daqp            # mink only: a qpsolvers backend
      self_collision: true    # keep robot bodies apart (hard constraint on geom distances)
      collision_margin: 0.01  # m: the distance the constraint keeps between two geoms
      collision_distance: 0.05  # m: pairs closer than this are constrained
      velocity_scale: 1.0     # fraction of the bundle's velocity limits to use
      offline_velocity: nearest  # whole clips: the velocity-feasible trajectory nearest to the unlimited
                              # solution (no lag); causal: the live loop's per-frame limit (step() is always causal)
      limit_margin: 0.0       # rad kept away from the joint limits
      arm_tasks: shoulder     # elbow/wrist/hand targets relative to the robot's own shoulders; world: world points
      heading: per_frame      # the human heading removed (TargetBuilder): per_frame, low_pass, first_frame or keep
      heading_tau: 1.0        # s: the low_pass time constant (slower turns are removed, faster twists kept)
      head_target: limb       # limb: the whole pelvis-to-head vector scaled; chain: spine and neck directions
      scale: {all: 1.0}       # TargetBuilder scale overrides (spine, neck, shoulder, upper_arm, forearm, all)
      up: null                # the human files' axes; null: the human profile's (mocopi, bandai: Y)
      forward: null           # null: the human profile's (mocopi, bandai: Z)

The costs mean the same for both back ends: a task contributes
``(weight * error)^2`` to the objective.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, Mapping

from retargetkit.config import Checker, PluginConfig
from retargetkit.context import BuildContext
from retargetkit.errors import ConfigError
from retargetkit.retargeting.targets import HANDS, HEADINGS, SCALE_KEYS, SEGMENTS

#: Default task costs. Frames of the TargetBuilder not named here default to 0 (no task).
DEFAULT_WEIGHTS: dict[str, float] = {
    "head": 8.0,
    "left_hand": 2.0,
    "right_hand": 2.0,
    "left_elbow": 1.0,
    "right_elbow": 1.0,
    "left_wrist": 10.0,
    "right_wrist": 10.0,
    "left_shoulder": 0.0,
    "right_shoulder": 0.0,
    "torso": 2.0,
    "hand_orientation": 1.0,
    "posture": 0.1,
    "velocity": 0.0,
    "acceleration": 0.0,
}
#: Weight keys that are not position tasks.
SPECIAL_WEIGHTS = ("torso", "hand_orientation", "posture", "velocity", "acceleration")
#: Frames that can carry a position task (``torso`` is an orientation task instead).
POSITION_FRAMES = tuple(f for f in list(SEGMENTS) + list(HANDS) if f != "torso")

DEFAULT_GAINS = {"position": 1.0, "orientation": 1.0, "posture": 1.0}

COMMON_KEYS = ("weights", "gains", "iterations", "first_frame_iterations", "first_frame_damping", "tolerance", "damping",
               "velocity_scale", "limit_margin", "heading", "heading_tau", "head_target", "arm_tasks", "scale", "up", "forward",
               "self_collision", "collision_margin", "collision_distance", "offline_velocity")

_AXES = ("X", "Y", "Z", "-X", "-Y", "-Z", "+X", "+Y", "+Z")


@dataclass
class IKConfig(PluginConfig):
    """Validated IK retargeter settings (see the module docstring for the meaning); the config
    class both IK back ends register. A back end with a choice of QP solvers subclasses it with
    ``solver`` among ``YAML_KEYS`` and its :meth:`solvers`."""

    YAML_KEYS: ClassVar[tuple[str, ...] | None] = COMMON_KEYS

    weights: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_WEIGHTS))
    gains: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_GAINS))
    iterations: int = 4
    first_frame_iterations: int = 50
    first_frame_damping: float | None = None
    tolerance: float = 1e-4
    damping: float = 5.0
    solver: str = "daqp"
    velocity_scale: float = 1.0
    offline_velocity: str = "nearest"
    self_collision: bool = True
    collision_margin: float = 0.01
    collision_distance: float = 0.05
    limit_margin: float = 0.0
    heading: str = "per_frame"
    heading_tau: float = 1.0
    head_target: str = "limb"
    arm_tasks: str = "shoulder"
    #: set when the config itself asks for hand orientation (then a profile without a T-pose is an error)
    hand_orientation_required: bool = False
    scale: dict[str, float] = field(default_factory=dict)
    up: str | None = None  # None: the human profile's axes
    forward: str | None = None

    def damping_for(self, first: bool) -> float:
        """Damping of a frame's solve (the first frame after reset may use its own)."""
        if first and self.first_frame_damping is not None:
            return self.first_frame_damping
        return self.damping

    @classmethod
    def solvers(cls) -> tuple[str, ...]:
        """The ``solver`` values a back end offers (only where ``solver`` is one of its keys)."""
        return (cls.solver,)

    @classmethod
    def from_checker(cls, c: Checker, context: Any = None) -> "IKConfig":
        return _read_ik_config(c, cls())

    def position_weights(self) -> dict[str, float]:
        """Frame -> cost for the position tasks with a positive cost."""
        return {k: v for k, v in self.weights.items() if k not in SPECIAL_WEIGHTS and v > 0}


def _int(c: Checker, key: str, default: int, minimum: int, maximum: int) -> int:
    v = c.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or not minimum <= v <= maximum:
        raise c.error(f"expected an integer in [{minimum}, {maximum}], got {v!r}", f"{c.key}.{key}" if c.key else key)
    return v


def parse_ik_config(config: Mapping[str, Any] | None, context: BuildContext | None = None,
                    cls: type[IKConfig] = IKConfig) -> IKConfig:
    """Validate a retargeter config mapping (as the registry does); errors name the key path
    (``retargeters[0].weights.hed``) in ``context.config_path``."""
    context = context or BuildContext()
    path = str(context.config_path) if context.config_path else None
    return cls.parse(Checker({} if config is None else config, path, context.key), context)


def _read_ik_config(c: Checker, out: IKConfig) -> IKConfig:
    w = c.sub("weights", {})
    w.mapping()
    w.only(list(DEFAULT_WEIGHTS) + [f for f in POSITION_FRAMES if f not in DEFAULT_WEIGHTS])
    for k in w.mapping():
        out.weights[k] = w.number(k, minimum=0.0)
    out.hand_orientation_required = out.weights["hand_orientation"] > 0 and "hand_orientation" in w.mapping()

    g = c.sub("gains", {})
    g.mapping()
    g.only(DEFAULT_GAINS)
    for k in g.mapping():
        out.gains[k] = g.number(k, minimum=0.0, maximum=1.0)

    out.iterations = _int(c, "iterations", out.iterations, 1, 1000)
    out.first_frame_iterations = _int(c, "first_frame_iterations", out.first_frame_iterations, 1, 10000)
    out.tolerance = c.number("tolerance", out.tolerance, minimum=0.0)
    out.damping = c.number("damping", out.damping, minimum=0.0)
    out.first_frame_damping = c.number("first_frame_damping", None, minimum=0.0)
    out.velocity_scale = c.number("velocity_scale", out.velocity_scale, minimum=1e-6, maximum=1.0)
    out.offline_velocity = c.choice("offline_velocity", ("nearest", "causal"), out.offline_velocity)
    out.limit_margin = c.number("limit_margin", out.limit_margin, minimum=0.0, maximum=0.5)
    out.self_collision = c.get("self_collision", out.self_collision, types=bool)
    out.collision_margin = c.number("collision_margin", out.collision_margin, minimum=-0.05, maximum=0.2)
    out.collision_distance = c.number("collision_distance", out.collision_distance, minimum=0.0, maximum=0.5)
    if out.collision_distance <= out.collision_margin:
        raise c.error(f"collision_distance ({out.collision_distance}) must be larger than collision_margin "
                      f"({out.collision_margin})", f"{c.key}.collision_distance" if c.key else "collision_distance")
    out.heading = c.choice("heading", HEADINGS, out.heading)
    out.heading_tau = c.number("heading_tau", out.heading_tau, minimum=1e-3, maximum=3600.0)
    out.arm_tasks = c.choice("arm_tasks", ("shoulder", "world"), out.arm_tasks)
    out.head_target = c.choice("head_target", ("limb", "chain"), out.head_target)
    out.up = c.choice("up", _AXES) if c.mapping().get("up") is not None else out.up
    out.forward = c.choice("forward", _AXES) if c.mapping().get("forward") is not None else out.forward
    if out.up and out.forward and out.up.lstrip("+-") == out.forward.lstrip("+-"):
        raise c.error(f"up {out.up!r} and forward {out.forward!r} must be different axes",
                      f"{c.key}.forward" if c.key else "forward")
    s = c.sub("scale", {})
    s.mapping()
    s.only(SCALE_KEYS + ("all",))
    out.scale = {k: s.number(k, minimum=1e-3, maximum=100.0) for k in s.mapping()}
    if "solver" in out.keys():
        out.solver = c.choice("solver", out.solvers(), out.solver)
    return out


def build_with_key(make, context: BuildContext):
    """``make()``; a ConfigError raised by a retargeter about one of its keys gets the file and key path."""
    try:
        return make()
    except ConfigError as e:
        sub = getattr(e, "config_key", None)
        if sub is None or e.key:
            raise
        path = str(context.config_path) if context.config_path else None
        key = f"{context.key}.{sub}" if context.key else sub
        raise ConfigError(e.reason, path, key) from None


def require_context(context: BuildContext, name: str):
    """The robot and human of the context, or a ConfigError saying what is missing."""
    path = str(context.config_path) if context.config_path else None
    if context.robot is None:
        raise ConfigError(f"the {name} retargeter needs a robot", path, context.key or None)
    if context.human is None:
        raise ConfigError(f"the {name} retargeter needs the human skeleton of the source", path, context.key or None)
    return context.robot, context.human
