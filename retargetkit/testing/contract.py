"""What every contract check shares: the report, its error, the demo clip and the subject under test."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from retargetkit.kinematics.motion import Motion
from retargetkit.robots.bundle import RobotBundle, get_robot

DEMO_CLIP = Path(__file__).resolve().parents[1] / "data" / "demo.bvh"
FK_TOLERANCE_M = 1e-3   # the intermediate skeleton vs the robot's own FK
AXIS_TOLERANCE = 1e-4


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


def load_bundle(robot: RobotBundle | str | Path) -> RobotBundle:
    if isinstance(robot, RobotBundle):
        return robot
    return get_robot(str(robot))


def subject(kind: str, plugin: str | Callable[..., Any], robot: RobotBundle | str | Path, config: Mapping[str, Any] | None,
             clip: Motion | None, seconds: float):
    """The bundle, an empty report, the clip and a maker of the plugin under test: through its
    registered factory (and config class) for a name, else ``plugin(config, context)``."""
    from retargetkit import registry
    from retargetkit.context import BuildContext

    bundle = load_bundle(robot)
    name = plugin if isinstance(plugin, str) else getattr(plugin, "__name__", kind)
    motion = clip if clip is not None else demo_motion(seconds)
    cfg = dict(config or {"type": name})
    ctx = BuildContext(robot=bundle, human=motion.skeleton, fps=motion.fps, key=kind)
    make = (lambda: registry.build(kind, name, cfg, ctx)) if isinstance(plugin, str) else (lambda: plugin(cfg, ctx))
    return bundle, ContractReport(f"{kind} {name} on {bundle.name}"), motion, make
