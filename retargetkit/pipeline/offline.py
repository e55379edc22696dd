"""The offline runner: the whole source motion through every retargeter, then to the sinks.

Per result: the evaluation's metrics, then every sink's declared ``metrics()`` merged in
(:func:`retargetkit.sink.sink_metrics`), then every sink's ``write_result``.
"""

from __future__ import annotations

import warnings
from typing import Callable

from retargetkit.evaluation.metrics import evaluate
from retargetkit.kinematics.motion import Motion
from retargetkit.pipeline.spec import BuiltPipeline
from retargetkit.retargeter import Retargeter
from retargetkit.retargeting.targets import TargetBuilder
from retargetkit.sink import RetargetResult, RobotSink, sink_metrics


def _retarget(retargeter: Retargeter, motion: Motion, progress: Callable[[int], None] | None):
    return retargeter.retarget(motion, progress=progress)


def _warn_undeclared(sink: RobotSink, known: set, result: RetargetResult) -> None:
    """A sink written before ``RobotSink.metrics`` existed may still add figures in ``write_result``: they stay
    in the returned results, but a sink that wrote earlier (``metrics.json``) did not see them."""
    added = sorted(set(result.metrics) - known)
    if added:
        warnings.warn(f"{type(sink).__name__}.write_result added metrics {added}: return them from "
                      "metrics(result) so that every sink gets them", DeprecationWarning, stacklevel=3)


def run_offline(built: BuiltPipeline, show_progress: bool = True) -> list[RetargetResult]:
    """Run every retargeter on the whole source motion and hand results to the sinks."""
    from tqdm import tqdm

    motion = built.source.read()
    human = motion.skeleton
    default_targets = None
    results: list[RetargetResult] = []
    error: BaseException | None = None
    opened: list[RobotSink] = []
    try:
        for sink in built.sinks:
            sink.open(built.robot, list(built.retargeters))
            opened.append(sink)
        total = motion.n_frames * len(built.retargeters)
        with tqdm(total=total, disable=not show_progress, unit="frame", dynamic_ncols=True,
                  desc="retargeting") as bar:
            for name, retargeter in built.retargeters.items():
                bar.set_postfix_str(name)
                traj = _retarget(retargeter, motion, bar.update)
                targets = retargeter.targets(motion)  # its own heading and scales, where it has targets
                if targets is None:
                    if default_targets is None:
                        default_targets = TargetBuilder(built.robot, human).build(motion)
                    targets = default_targets
                metrics = evaluate(built.robot, traj, targets, motion)
                result = RetargetResult(name, traj, motion, built.robot, metrics, targets)
                result.metrics.update(sink_metrics(built.sinks, result))
                for sink in built.sinks:
                    known = set(result.metrics)
                    sink.write_result(result)
                    _warn_undeclared(sink, known, result)
                results.append(result)
    except BaseException as e:
        error = e
        raise
    finally:
        for sink in opened:
            try:
                sink.close(error)
            except Exception:
                if error is None:
                    raise
        built.source.close()
    return results
