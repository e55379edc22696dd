"""Retarget a motion library: ``retargetkit batch PIPELINE.yaml --inputs DIR_OR_GLOB --out DIR``.

Each clip is one task: the pipeline with ``source.path`` set to the clip and
without its sinks; each result is written to ``DIR/<clip stem>/<retargeter>/``
by the run-folder writer (:mod:`retargetkit.formats.runfolder`, the ``files``
sink's layout).

* **Atomic clips.** A clip is written to ``DIR/.partial/<stem>/`` and moved to
  ``DIR/<stem>/`` only when complete, with ``DIR/<stem>/batch.json`` (its
  manifest row and the pipeline hash) written inside before the move. A clip
  counts as done only when that file is there with the current hash, so a
  ``kill -9`` at any moment leaves nothing that counts as done half-written.
* **Resumable.** A rerun skips done clips of the same pipeline hash (the
  pipeline file minus ``source.path``, and retargetkit's version) and redoes
  the rest; a done clip missing from the manifest (killed between the move
  and the append) gets its row back from its ``batch.json``.
* **Manifest.** ``DIR/manifest.jsonl``: one JSON line per finished clip
  (``clip``, ``path``, ``status`` ``ok``/``failed``, ``frames``, per-retargeter
  summary ``metrics``, ``error``, ``seconds``, ``hash``), appended, flushed and
  fsynced by the parent process only.
* **Failures isolated.** A clip that fails (corrupt, no profile) is recorded
  with its one-line error and the batch goes on.
* **Executors.** A local process pool (default; ``--workers N``, one thread
  each), or Ray (``--ray [ADDRESS]``: local when no address is given) with
  one single-CPU actor per worker. A worker builds the robot bundle once and
  each retargeter once per human skeleton, not per clip.
"""

from __future__ import annotations

import copy
import hashlib
import glob
import json
import os
import shutil
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

from retargetkit.errors import ConfigError, RetargetkitError
from retargetkit.formats import runfolder
from retargetkit.formats.exports import export_npz

MANIFEST = "manifest.jsonl"
DONE = "batch.json"
PARTIAL = ".partial"


def find_clips(inputs: str) -> list[Path]:
    """BVH files of a folder (recursively) or a glob pattern, sorted; stems must be unique."""
    p = Path(inputs).expanduser()
    if p.is_dir():
        files = sorted(p.rglob("*.bvh"))
    else:
        files = sorted(Path(f) for f in glob.glob(str(p), recursive=True) if Path(f).is_file())
    if not files:
        raise ConfigError(f"no BVH files in {inputs!r} (a folder or a glob such as 'clips/**/*.bvh')", None, "--inputs")
    stems: dict[str, Path] = {}
    for f in files:
        if f.stem in stems:
            raise ConfigError(f"two clips named {f.stem!r}: {stems[f.stem]} and {f} (outputs are DIR/<stem>/)",
                              None, "--inputs")
        stems[f.stem] = f
    return files


def pipeline_hash(data: dict) -> str:
    """Hash of what makes a clip's outputs: the pipeline minus ``source.path`` and the sinks, and the version."""
    from retargetkit import __version__

    d = copy.deepcopy(data)
    d.pop("sinks", None)
    if isinstance(d.get("source"), dict):
        d["source"].pop("path", None)
    text = json.dumps({"pipeline": d, "retargetkit": __version__}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _summary(metrics: dict) -> dict:
    out = {k: metrics.get(k) for k in ("joint_limit_violations", "velocity_limit_violations", "self_collision_frames")}
    out["ee_error_cm"] = {k: round(float(v["mean"]), 4) for k, v in (metrics.get("ee_error_cm") or {}).items()}
    if "compute_fps" in metrics:
        out["compute_fps"] = round(float(metrics["compute_fps"]), 2)
    wb = metrics.get("whole_body")
    if wb:  # a floating base: the feet, the floor and the root
        out["whole_body"] = {k: round(float(wb[k]), 4) for k in WHOLE_BODY_SUMMARY}
        out["whole_body"]["contact_frames"] = int(sum(f["contact_frames"] for f in wb["feet"].values()))
    return out


#: the whole-body figures a manifest row keeps (retargetkit.evaluation.whole_body)
WHOLE_BODY_SUMMARY = ("foot_sliding_share", "floating_share", "penetration_share", "penetration_max_m",
                      "root_travel_m", "root_target_travel_m")


class ClipRunner:
    """Runs clips of one pipeline in one process, with the robot and retargeters built once."""

    def __init__(self, pipeline: dict, pipeline_path: str | None, out_dir: str, digest: str):
        from retargetkit.pipeline import parse_pipeline
        from retargetkit.robots.bundle import get_robot

        self.data = pipeline
        self.path = pipeline_path
        self.out = Path(out_dir)
        self.hash = digest
        self.spec = parse_pipeline(self._with_clip("<clip>"), pipeline_path)
        self.robot = get_robot(self.spec.robot)
        self._retargeters: dict[tuple, Any] = {}

    def _with_clip(self, clip: str) -> dict:
        d = copy.deepcopy(self.data)
        d.setdefault("source", {})
        if isinstance(d["source"], str):
            d["source"] = {"type": d["source"]}
        d["source"]["path"] = str(clip)
        d["sinks"] = []
        return d

    def _retargeters_for(self, ctx, skeleton) -> dict[str, Any]:
        from retargetkit import registry

        key = (skeleton.names, skeleton.parents, skeleton.offsets.round(6).tobytes(), skeleton.profile, skeleton.units)
        if key not in self._retargeters:
            built = {}
            for r in self.spec.retargeters:
                ctx.key = r.key
                built[r.name] = registry.build("retargeter", r.type, r.config, ctx)
            if len(self._retargeters) >= 16:  # many performers: keep the memory bounded
                self._retargeters.clear()
            self._retargeters[key] = built
        return self._retargeters[key]

    def run(self, clip: str) -> dict:
        """Retarget one clip into ``out/<stem>/``; returns its manifest row (never raises for a bad clip)."""
        from retargetkit import registry
        from retargetkit.context import BuildContext
        from retargetkit.pipeline import BuiltPipeline, parse_pipeline, run_offline

        t0 = time.perf_counter()
        stem = Path(clip).stem
        row: dict[str, Any] = {"clip": stem, "path": str(clip), "status": "failed", "frames": 0, "metrics": {},
                               "error": None, "seconds": 0.0, "hash": self.hash}
        staging = self.out / PARTIAL / f"{stem}.{os.getpid()}"
        try:
            shutil.rmtree(staging, ignore_errors=True)
            spec = parse_pipeline(self._with_clip(clip), self.path)
            ctx = BuildContext(robot=self.robot, config_path=spec.path, mode="offline")
            ctx.key = spec.source.key
            source = registry.build("source", spec.source.type, spec.source.config, ctx)
            ctx.human = source.skeleton
            ctx.fps = float(getattr(source.read(), "fps", ctx.fps))
            retargeters = self._retargeters_for(ctx, ctx.human)
            for r in retargeters.values():
                r.reset()
            results = run_offline(BuiltPipeline(spec, self.robot, source, retargeters, [], ctx), show_progress=False)
            for r in results:  # the clip's staging folder is this task's own: moved into place below when done
                runfolder.write_result(staging / r.name, r)
            row.update(status="ok", frames=results[0].human.n_frames,
                       metrics={r.name: _summary(r.metrics) for r in results})
        except RetargetkitError as e:
            row["error"] = " ".join(str(e).split())
        except Exception as e:  # a bug, not the clip: kept with its traceback's last line
            row["error"] = f"{type(e).__name__}: {' '.join(str(e).split())} ({traceback.extract_tb(e.__traceback__)[-1].filename.split('/')[-1]})"
        row["seconds"] = round(time.perf_counter() - t0, 4)
        if row["status"] == "ok":
            (staging / DONE).write_text(json.dumps(row) + "\n")
            final = self.out / stem
            if final.exists():  # an older hash: replaced
                trash = self.out / PARTIAL / f"{stem}.old.{os.getpid()}"
                os.replace(final, trash)
                shutil.rmtree(trash, ignore_errors=True)
            os.replace(staging, final)
        else:
            shutil.rmtree(staging, ignore_errors=True)
        return row


# -- executors ------------------------------------------------------------------------------
_runner: ClipRunner | None = None


def _init_worker(pipeline: dict, path: str | None, out: str, digest: str) -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # torch is a dependency; a worker without it only loses the thread setting
        pass
    global _runner
    _runner = ClipRunner(pipeline, path, out, digest)


def _run_in_worker(clip: str) -> dict:
    assert _runner is not None
    return _runner.run(clip)


def run_local(clips: Sequence[str], workers: int, init_args: tuple) -> Iterator[dict]:
    """Rows as clips finish, on a pool of ``workers`` processes (spawned: one thread each)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"), initializer=_init_worker,
                             initargs=init_args) as pool:
        futures = [pool.submit(_run_in_worker, c) for c in clips]
        for f in as_completed(futures):
            yield f.result()


def run_ray(clips: Sequence[str], workers: int, init_args: tuple, address: str | None) -> Iterator[dict]:
    """Rows as clips finish, on ``workers`` single-CPU Ray actors (a local Ray when ``address`` is None)."""
    try:
        import ray
    except ImportError:
        raise RetargetkitError("--ray needs Ray: pip install 'retargetkit[ray]'") from None
    from ray.util import ActorPool

    started = not ray.is_initialized()
    if started:
        kw: dict[str, Any] = {"address": address} if address else {"num_cpus": workers, "include_dashboard": False}
        ray.init(log_to_driver=False, **kw)
    try:
        Worker = ray.remote(num_cpus=1)(_RayWorker)
        pool = ActorPool([Worker.remote(*init_args) for _ in range(workers)])
        yield from pool.map_unordered(lambda actor, clip: actor.run.remote(clip), list(clips))
    finally:
        if started:
            ray.shutdown()


class _RayWorker:
    def __init__(self, *init_args):
        _init_worker(*init_args)

    def run(self, clip: str) -> dict:
        return _run_in_worker(clip)


# -- the batch ------------------------------------------------------------------------------
@dataclass
class BatchResult:
    done: list[dict] = field(default_factory=list)  # rows of this run (ok and failed)
    skipped: int = 0
    seconds: float = 0.0

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.done if r["status"] != "ok"]


def _read_manifest(path: Path) -> list[dict]:
    rows = []
    if path.is_file():
        for line in path.read_text(encoding="utf-8").splitlines():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:  # a torn last line from a kill: the clip is redone or restored
                continue
    return rows


def _append(f, row: dict) -> None:
    f.write(json.dumps(row) + "\n")
    f.flush()
    os.fsync(f.fileno())


def run_batch(pipeline: dict, pipeline_path: str | None, clips: Sequence[Path], out: Path, workers: int = 1,
              ray_address: str | None | bool = False, progress: Callable[[dict, int, int], None] | None = None
              ) -> BatchResult:
    """Retarget every clip not already done (see the module docstring)."""
    out.mkdir(parents=True, exist_ok=True)
    digest = pipeline_hash(pipeline)
    manifest = out / MANIFEST
    logged = {(r.get("clip"), r.get("hash")) for r in _read_manifest(manifest) if r.get("status") == "ok"}
    todo: list[str] = []
    result = BatchResult()
    t0 = time.perf_counter()
    with open(manifest, "a", encoding="utf-8") as mf:
        for c in clips:
            done = out / c.stem / DONE
            row = None
            if done.is_file():
                try:
                    row = json.loads(done.read_text(encoding="utf-8"))
                except json.JSONDecodeError:
                    row = None
            if row is not None and row.get("hash") == digest and row.get("status") == "ok":
                result.skipped += 1
                if (c.stem, digest) not in logged:
                    _append(mf, row)  # finished, but killed before its manifest line
                continue
            todo.append(str(c))
        shutil.rmtree(out / PARTIAL, ignore_errors=True)
        (out / PARTIAL).mkdir(exist_ok=True)
        init_args = (pipeline, pipeline_path, str(out), digest)
        rows: Iterable[dict]
        if not todo:
            rows = []
        elif ray_address is not False:
            rows = run_ray(todo, workers, init_args, ray_address or None)
        else:
            rows = run_local(todo, workers, init_args)
        for i, row in enumerate(rows, 1):
            _append(mf, row)
            result.done.append(row)
            if progress:
                progress(row, i, len(todo))
    shutil.rmtree(out / PARTIAL, ignore_errors=True)
    result.seconds = time.perf_counter() - t0
    return result


def summary_table(rows: list[dict]) -> dict[str, dict]:
    """Per retargeter over the ok rows: clips, frames, mean ee error per role, violations, self-collision frames."""
    import numpy as np

    by: dict[str, list[tuple[int, dict]]] = {}
    for r in rows:
        if r["status"] == "ok":
            for name, m in r["metrics"].items():
                by.setdefault(name, []).append((r["frames"], m))
    out = {}
    for name, items in by.items():
        frames = np.array([f for f, _ in items], float)
        roles = items[0][1]["ee_error_cm"].keys()
        out[name] = {
            "clips": len(items), "frames": int(frames.sum()),
            "ee_error_cm": {k: float(np.sum([f * m["ee_error_cm"][k] for f, m in items]) / frames.sum()) for k in roles},
            **{k: int(sum(m.get(k) or 0 for _, m in items)) for k in
               ("joint_limit_violations", "velocity_limit_violations", "self_collision_frames")},
        }
        wb = [m["whole_body"] for _, m in items if m.get("whole_body")]
        if wb:  # shares weighted by contact frames (sliding, floating) or by clip (below the floor)
            n = sum(w["contact_frames"] for w in wb)
            out[name]["whole_body"] = {
                "foot_sliding_share": sum(w["foot_sliding_share"] * w["contact_frames"] for w in wb) / max(n, 1),
                "floating_share": sum(w["floating_share"] * w["contact_frames"] for w in wb) / max(n, 1),
                "penetration_share": float(np.mean([w["penetration_share"] for w in wb])),
                "penetration_max_m": max(w["penetration_max_m"] for w in wb)}
        timed = [(f, m["compute_fps"]) for f, m in items if m.get("compute_fps")]
        if timed:  # frames over the retargeter's own compute time (one worker's view)
            out[name]["compute_fps"] = float(sum(f for f, _ in timed) / sum(f / v for f, v in timed))
    return out


def all_rows(out: Path) -> list[dict]:
    """The manifest's latest row per clip."""
    latest: dict[str, dict] = {}
    for r in _read_manifest(out / MANIFEST):
        latest[r["clip"]] = r
    return list(latest.values())


__all__ = ["run_batch", "export_npz", "all_rows", "find_clips", "pipeline_hash", "summary_table", "ClipRunner", "BatchResult", "MANIFEST"]
