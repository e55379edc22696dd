"""The sink contract: offline results and live commands are taken, closed cleanly, declared metrics are a mapping."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from retargetkit.kinematics.motion import Motion
from retargetkit.robots.bundle import RobotBundle
from retargetkit.testing.contract import ContractReport, subject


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

    bundle, report, motion, build = subject("sink", sink, robot, config, clip, seconds)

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
