"""Pipelines: the pipeline file (``spec``), the offline runner (``offline``) and motion libraries (``batch``).

source -> targets -> retargeter -> (safety, live only) -> sinks; the live loop is :mod:`retargetkit.live.teleop`.
"""

from retargetkit.pipeline.offline import run_offline
from retargetkit.pipeline.spec import BuiltPipeline, PipelineSpec, StageSpec, build_pipeline, load_pipeline, parse_pipeline

__all__ = ["BuiltPipeline", "PipelineSpec", "StageSpec", "build_pipeline", "load_pipeline", "parse_pipeline",
           "run_offline"]
