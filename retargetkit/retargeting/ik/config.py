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
        torso: 2.0            # torso orientation task (a floating base: 0.5 unless set here; see FLOATING_TORSO)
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
      whole_body:             # a floating-base robot only (robot.yaml base: floating)
        pelvis: 50.0          # pelvis position task (per metre)
        pelvis_orientation: 30.0  # pelvis yaw (upright) task (per radian)
        foot: 100.0           # a swinging sole's position task; a planted sole is held (a constraint)
        foot_orientation: 5.0 # a swinging sole's orientation (flat, at the human foot's yaw)
        knee: 1.0             # knee position tasks
        scale: null           # the human-to-robot scale of the root and the legs; null: from the leg lengths
        planted_flat: 2.0     # a planted sole's pull towards lying flat (its toe edge is held, the heel may rise)
        planted_turn_rate: 6.0  # rad/s: the most a planted sole turns (rolls about its toe edge); 0: no limit
        swing_cap_speed: 0.45 # m/s: a swinging sole whose human toe is slower moves no faster than it; 0: off
        damping: 0.2          # the damping of a floating base's frames (a travelling root needs long steps)
        iterations: 2         # IK iterations per frame on a floating base (then the settling steps: docs/whole-body.md)
        plant_feet: true      # hold a sole where it landed while the human foot is in contact
        floor: true           # no collision geom below the floor (a constraint)
        land_height: 0.04     # m: a human foot lands below this height above the clip's ground ...
        land_speed: 0.25      # m/s: ... and slower than this; it lifts off above
        lift_height: 0.06     # m, or
        lift_speed: 0.45      # m/s

The costs mean the same for both back ends: a task contributes
``(weight * error)^2`` to the objective.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from retargetkit.config import Checker, Config, PluginConfig, bounds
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
#: The torso orientation cost of a floating base unless ``weights.torso`` is given: its trunk is carried
#: by a pelvis that already turns with the human, and the fixed base's stiffer torso target pulled the
#: head and the hands off their limb-relative targets (30 arm clips kept for tuning, mink = placo: hands
#: 4.21 / 4.31 cm at 2.0, 4.07 / 4.10 at 0.5 against the fixed base's 4.10 / 4.16; the head 1.89 -> 1.51;
#: the torso's own angle 4.5 -> 6.8 deg). 1.0 did about as well on the hands but put a sole under the
#: floor on one hard first step (docs/benchmarks.md, "Hands, whole body against the upper-body G1").
FLOATING_TORSO = 0.5
#: Weight keys that are not position tasks.
SPECIAL_WEIGHTS = ("torso", "hand_orientation", "posture", "velocity", "acceleration")
#: Frames that can carry a position task (``torso`` is an orientation task instead).
POSITION_FRAMES = tuple(f for f in list(SEGMENTS) + list(HANDS) if f != "torso")
#: The weight keys a config may set.
WEIGHT_KEYS = tuple(DEFAULT_WEIGHTS) + tuple(f for f in POSITION_FRAMES if f not in DEFAULT_WEIGHTS)

DEFAULT_GAINS = {"position": 1.0, "orientation": 1.0, "posture": 1.0}

_AXES = ("X", "Y", "Z", "-X", "-Y", "-Z", "+X", "+Y", "+Z")


@dataclass
class WholeBodyConfig(Config):
    """``whole_body``: the tasks and constraints of a floating-base robot (module docstring)."""

    pelvis: float = field(default=50.0, metadata=bounds(0.0))
    pelvis_orientation: float = field(default=30.0, metadata=bounds(0.0))
    foot: float = field(default=100.0, metadata=bounds(0.0))
    foot_orientation: float = field(default=5.0, metadata=bounds(0.0))
    knee: float = field(default=1.0, metadata=bounds(0.0))
    scale: float | None = field(default=None, metadata=bounds(0.01, 100.0))
    planted_flat: float = field(default=2.0, metadata=bounds(0.0))
    planted_turn_rate: float = field(default=6.0, metadata=bounds(0.0, 1000.0))
    swing_cap_speed: float = field(default=0.45, metadata=bounds(0.0, 100.0))
    damping: float = field(default=0.2, metadata=bounds(0.0))
    iterations: int = field(default=2, metadata=bounds(1, 1000))
    plant_feet: bool = True
    floor: bool = True
    land_height: float = field(default=0.04, metadata=bounds(0.0, 1.0))
    land_speed: float = field(default=0.25, metadata=bounds(0.0, 10.0))
    lift_height: float = field(default=0.06, metadata=bounds(0.0, 1.0))
    lift_speed: float = field(default=0.45, metadata=bounds(0.0, 10.0))

    def check(self, c: Checker, context: Any = None) -> None:
        if self.lift_height < self.land_height:
            raise c.error(f"lift_height ({self.lift_height}) must be at least land_height ({self.land_height})",
                          c.key_of("lift_height"))
        if self.lift_speed < self.land_speed:
            raise c.error(f"lift_speed ({self.lift_speed}) must be at least land_speed ({self.land_speed})",
                          c.key_of("lift_speed"))

    def thresholds(self):
        from retargetkit.retargeting.contacts import ContactThresholds

        return ContactThresholds(self.land_height, self.lift_height, self.land_speed, self.lift_speed)


@dataclass
class IKConfig(PluginConfig):
    """Validated IK retargeter settings (see the module docstring for the meaning); the config
    class both IK back ends register. A back end with a choice of QP solvers subclasses it and
    makes ``solver`` a key (:class:`retargetkit_mink.MinkConfig`)."""

    weights: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_WEIGHTS),
                                      metadata=bounds(0.0, keys=WEIGHT_KEYS, merge=True))
    gains: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_GAINS),
                                    metadata=bounds(0.0, 1.0, keys=tuple(DEFAULT_GAINS), merge=True))
    iterations: int = field(default=4, metadata=bounds(1, 1000))
    first_frame_iterations: int = field(default=50, metadata=bounds(1, 10000))
    first_frame_damping: float | None = field(default=None, metadata=bounds(0.0))
    tolerance: float = field(default=1e-4, metadata=bounds(0.0))
    damping: float = field(default=5.0, metadata=bounds(0.0))
    #: the QP solver (a key only where the back end offers a choice)
    solver: str = field(default="daqp", init=False)
    velocity_scale: float = field(default=1.0, metadata=bounds(1e-6, 1.0))
    offline_velocity: str = field(default="nearest", metadata={"choices": ("nearest", "causal")})
    self_collision: bool = True
    collision_margin: float = field(default=0.01, metadata=bounds(-0.05, 0.2))
    collision_distance: float = field(default=0.05, metadata=bounds(0.0, 0.5))
    limit_margin: float = field(default=0.0, metadata=bounds(0.0, 0.5))
    heading: str = field(default="per_frame", metadata={"choices": HEADINGS})
    heading_tau: float = field(default=1.0, metadata=bounds(1e-3, 3600.0))
    head_target: str = field(default="limb", metadata={"choices": ("limb", "chain")})
    arm_tasks: str = field(default="shoulder", metadata={"choices": ("shoulder", "world")})
    scale: dict[str, float] = field(default_factory=dict, metadata=bounds(1e-3, 100.0, keys=SCALE_KEYS + ("all",)))
    up: str | None = field(default=None, metadata={"choices": _AXES})  # None: the human profile's axes
    forward: str | None = field(default=None, metadata={"choices": _AXES})
    whole_body: WholeBodyConfig = field(default_factory=WholeBodyConfig)
    #: set when the config itself asks for hand orientation (then a profile without a T-pose is an error)
    hand_orientation_required: bool = field(default=False, init=False)
    #: set when the config itself gives ``weights.torso`` (else a floating base takes :data:`FLOATING_TORSO`)
    torso_given: bool = field(default=False, init=False)

    def check(self, c: Checker, context: Any = None) -> None:
        if self.collision_distance <= self.collision_margin:
            raise c.error(f"collision_distance ({self.collision_distance}) must be larger than collision_margin "
                          f"({self.collision_margin})", c.key_of("collision_distance"))
        if self.up and self.forward and self.up.lstrip("+-") == self.forward.lstrip("+-"):
            raise c.error(f"up {self.up!r} and forward {self.forward!r} must be different axes", c.key_of("forward"))
        given = c.mapping().get("weights") or {}
        self.hand_orientation_required = self.weights["hand_orientation"] > 0 and "hand_orientation" in given
        self.torso_given = "torso" in given

    def for_base(self, floating: bool) -> "IKConfig":
        """This config as a robot with a ``floating`` base uses it: a copy whose torso cost is
        :data:`FLOATING_TORSO` where the config did not set one (self, unchanged, otherwise)."""
        if not floating or self.torso_given:
            return self
        out = copy.copy(self)
        out.weights = {**self.weights, "torso": FLOATING_TORSO}
        return out

    def damping_for(self, first: bool) -> float:
        """Damping of a frame's solve (the first frame after reset may use its own)."""
        if first and self.first_frame_damping is not None:
            return self.first_frame_damping
        return self.damping

    def damping_of(self, first: bool, whole_body: bool) -> float:
        """:meth:`damping_for` a fixed base; a floating base's frames take ``whole_body.damping``."""
        return self.whole_body.damping if whole_body and not first else self.damping_for(first)

    def position_weights(self) -> dict[str, float]:
        """Frame -> cost for the position tasks with a positive cost."""
        return {k: v for k, v in self.weights.items() if k not in SPECIAL_WEIGHTS and v > 0}


def parse_ik_config(config: Mapping[str, Any] | None, context: BuildContext | None = None,
                    cls: type[IKConfig] = IKConfig) -> IKConfig:
    """Validate a retargeter config mapping (as the registry does); errors name the key path
    (``retargeters[0].weights.hed``) in ``context.config_path``."""
    context = context or BuildContext()
    return cls.from_data(config, context.config_path, context.key, context)


def build_ik_retargeter(name: str, retargeter_class: Callable[[], type], cfg: IKConfig, context: BuildContext):
    """The factory both IK back ends register: ``retargeter_class()`` (imported only once the
    context has a robot and a human) built from ``cfg``; its config errors get the key path."""
    robot, human = require_context(context, name)
    positions_only = context.extra.get("positions_only")  # a source whose motion has no bone rotations
    if positions_only and cfg.weights["hand_orientation"] > 0:
        if cfg.hand_orientation_required:
            path = str(context.config_path) if context.config_path else None
            key = f"{context.key}.weights.hand_orientation" if context.key else "weights.hand_orientation"
            raise ConfigError(f"hand orientation needs bone rotations; {positions_only}: set it to 0", path, key)
        import logging

        logging.getLogger(__name__).info("%s: hand orientation task off: %s", name, positions_only)
        cfg = copy.copy(cfg)
        cfg.weights = {**cfg.weights, "hand_orientation": 0.0}
    cls = retargeter_class()
    return build_with_key(lambda: cls(robot, human, cfg, fps=context.fps), context)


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
