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
  with its one-line error and the batch goes on. A worker that dies mid-clip
  (a segfault, the OOM killer) is replaced and its clip retried once, then
  recorded as failed with the reason.
* **Stops cleanly.** A full disk or a read-only ``DIR`` stops the batch with
  one line (:class:`OutputError`); the manifest gets whole lines or nothing
  (one write per line, cut back on failure; a torn tail from a kill is cut off
  through a temporary file and ``os.replace`` when the next run opens it).
* **One batch per folder.** ``DIR/.lock`` is held (``flock``) while the batch
  runs: a second batch on ``DIR`` is refused in one line. The kernel releases
  it when the process dies, however it dies.
* **Executors.** A local process pool (default; ``--workers N``, one thread
  each; :mod:`retargetkit.pipeline.workers`), or Ray (``--ray [ADDRESS]``:
  :mod:`retargetkit.pipeline.ray_executor`) with one single-CPU actor per
  worker. Workers exit when the batch dies, even by ``kill -9``. A worker
  builds the robot bundle once and each retargeter once per human skeleton,
  not per clip.
"""

from __future__ import annotations

import copy
import errno
import hashlib
import glob
import json
import os
import shutil
import sys
import tempfile
import time
from contextlib import closing, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from retargetkit.errors import ConfigError, RetargetkitError
from retargetkit.formats import runfolder
from retargetkit.formats.exports import export_npz
from retargetkit.pipeline.workers import one_line

MANIFEST = "manifest.jsonl"
DONE = "batch.json"
PARTIAL = ".partial"
LOCK = ".lock"
#: write errors that stop the batch (the folder, not the clip): a full disk or quota, read-only, no permission, I/O
STOP_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EIO})


class OutputError(RetargetkitError):
    """The output folder cannot be written (full, read-only): the batch stops; a rerun resumes."""


def cannot_write(e: OSError, where: Path | str) -> OutputError:
    """The one line for a write error in ``where``."""
    return OutputError(f"{e.filename or where}: cannot write ({e.strerror or e}); the batch stopped, "
                       "rerun it to resume")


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
    out["limb_relative_cm"] = {k: round(float(v), 4) for k, v in (metrics.get("limb_relative_cm") or {}).items()}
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
        """Retarget one clip into ``out/<stem>/``; returns its manifest row (never raises for a bad clip;
        raises :class:`OutputError` when the output folder cannot be written)."""
        t0 = time.perf_counter()
        stem = Path(clip).stem
        row = new_row(clip, self.hash)
        staging = self.out / PARTIAL / f"{stem}.{os.getpid()}"
        results: list = []
        try:
            results = self._retarget(clip)
            row.update(status="ok", frames=results[0].human.n_frames,
                       metrics={r.name: _summary(r.metrics) for r in results})
        except Exception as e:  # a RetargetkitError is the clip's; another a bug, kept with its file
            row["error"] = one_line(e)
        if row["status"] == "ok":
            self._commit(results, staging, row, t0)  # (its seconds, before its batch.json)
        if row["status"] != "ok":
            row["seconds"] = round(time.perf_counter() - t0, 4)
        return row

    def _retarget(self, clip: str) -> list:
        """The clip's results, one per retargeter."""
        from retargetkit import registry
        from retargetkit.context import BuildContext
        from retargetkit.pipeline import BuiltPipeline, parse_pipeline, run_offline

        spec = parse_pipeline(self._with_clip(clip), self.path)
        ctx = BuildContext(robot=self.robot, config_path=spec.path, mode="offline")
        ctx.key = spec.source.key
        source = registry.build("source", spec.source.type, spec.source.config, ctx)
        ctx.human = source.skeleton
        ctx.fps = float(getattr(source.read(), "fps", ctx.fps))
        retargeters = self._retargeters_for(ctx, ctx.human)
        for r in retargeters.values():
            r.reset()
        return run_offline(BuiltPipeline(spec, self.robot, source, retargeters, [], ctx), show_progress=False)

    def _commit(self, results: list, staging: Path, row: dict, t0: float) -> None:
        """Write the clip to its staging folder (this task's own), then move it into place with its
        ``batch.json``. A full or read-only folder raises :class:`OutputError`; another write error
        fails the clip."""
        stem = row["clip"]
        try:
            shutil.rmtree(staging, ignore_errors=True)
            for r in results:
                runfolder.write_result(staging / r.name, r)
            row["seconds"] = round(time.perf_counter() - t0, 4)
            (staging / DONE).write_text(json.dumps(row) + "\n")
            final = self.out / stem
            if final.exists():  # an older hash: replaced
                trash = self.out / PARTIAL / f"{stem}.old.{os.getpid()}"
                os.replace(final, trash)
                shutil.rmtree(trash, ignore_errors=True)
            os.replace(staging, final)
        except OSError as e:
            shutil.rmtree(staging, ignore_errors=True)
            if e.errno in STOP_ERRNOS:
                raise cannot_write(e, self.out) from None
            row.update(status="failed", frames=0, metrics={}, error=one_line(e))
        except Exception as e:  # a writer's bug: the clip fails, the batch goes on
            shutil.rmtree(staging, ignore_errors=True)
            row.update(status="failed", frames=0, metrics={}, error=one_line(e))


def new_row(clip: str, digest: str) -> dict[str, Any]:
    """A clip's manifest row before it has run: failed, no frames."""
    return {"clip": Path(clip).stem, "path": str(clip), "status": "failed", "frames": 0, "metrics": {},
            "error": None, "seconds": 0.0, "hash": digest}


# -- executors ------------------------------------------------------------------------------
_runner: ClipRunner | None = None


def _init_worker(pipeline: dict, path: str | None, out: str, digest: str) -> None:
    import threading

    from tqdm import tqdm

    os.environ["OMP_NUM_THREADS"] = "1"  # one thread: torch takes it from here when a retargeter imports it
    if "torch" in sys.modules:  # (not imported for that alone: 2 s of every worker's start)
        sys.modules["torch"].set_num_threads(1)
    tqdm.set_lock(threading.RLock())  # not its multiprocessing lock: a worker killed mid-clip leaks no semaphore
    global _runner
    _runner = ClipRunner(pipeline, path, out, digest)


def _run_in_worker(clip: str) -> dict:
    assert _runner is not None
    return _runner.run(clip)


def _crash_row(digest: str) -> Callable[[str, str], dict]:
    """The row of a clip whose worker died on every try."""
    def row(clip: str, reason: str) -> dict:
        return {**new_row(clip, digest), "error": reason}
    return row


def run_local(clips: Sequence[str], workers: int, init_args: tuple) -> Iterator[dict]:
    """Rows as clips finish, on a pool of ``workers`` processes (spawned: one thread each; a dead one replaced)."""
    from retargetkit.pipeline.workers import run_pool

    return run_pool(clips, workers, _init_worker, init_args, _run_in_worker, _crash_row(init_args[3]))


def run_ray(clips: Sequence[str], workers: int, init_args: tuple, address: str | None) -> Iterator[dict]:
    """Rows as clips finish, on ``workers`` single-CPU Ray actors: on the cluster at ``address``, else on
    the one ``RAY_ADDRESS`` names, else on a local Ray of its own (see :mod:`~retargetkit.pipeline.ray_executor`)."""
    from retargetkit.pipeline import ray_executor

    target, what = ray_executor.resolve_address(address)
    if target is not None:  # a cluster's workers do not run in this working folder: absolute paths
        pipeline, path, out, digest = init_args
        clips = [os.path.abspath(c) for c in clips]
        init_args = (pipeline, path and os.path.abspath(path), os.path.abspath(out), digest)
    started = ray_executor.start(target, what, workers)
    try:
        yield from ray_executor.run_actors(clips, workers, _init_worker, init_args, _run_in_worker,
                                           _crash_row(init_args[3]), local=started and target is None)
    finally:
        if started:
            import ray

            ray.shutdown()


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


def replace_file(path: Path, data: bytes) -> None:
    """Write ``path`` whole or not at all: a temporary file in its folder, fsynced, then ``os.replace``."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class Manifest:
    """``DIR/manifest.jsonl``, appended by the parent only: each row one whole line, or nothing."""

    def __init__(self, path: Path):
        self.path = path
        self._cut_torn_tail()
        try:
            self.fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        except OSError as e:
            raise cannot_write(e, path) from None

    def _cut_torn_tail(self) -> None:
        """A last line without its newline (a kill mid-write) is cut off, through a temporary file."""
        try:
            data = self.path.read_bytes()
        except FileNotFoundError:
            return
        if data and not data.endswith(b"\n"):
            try:
                replace_file(self.path, data[: data.rfind(b"\n") + 1])
            except OSError as e:
                raise cannot_write(e, self.path) from None

    def append(self, row: dict) -> None:
        """One line, written in one call and fsynced; on a failure (a full disk) the file is cut back
        to where it was and :class:`OutputError` raised."""
        data = (json.dumps(row) + "\n").encode()
        size = os.fstat(self.fd).st_size
        try:
            if os.write(self.fd, data) != len(data):
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self.path))
            os.fsync(self.fd)
        except OSError as e:
            try:
                os.ftruncate(self.fd, size)
            except OSError:  # nothing more to do: a reader skips a torn line and the next run cuts it off
                pass
            raise cannot_write(e, self.path) from None

    def close(self) -> None:
        os.close(self.fd)


@contextmanager
def batch_lock(out: Path) -> Iterator[None]:
    """Hold ``out/.lock`` (``flock``) for the batch; a second batch on ``out`` gets one line. The kernel
    releases the lock when the process dies. (No ``fcntl``, as on Windows: no lock.)"""
    try:
        import fcntl
    except ImportError:
        yield
        return
    try:
        fd = os.open(out / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as e:
        raise OutputError(f"--out {out}: cannot write there ({e.strerror})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            raise ConfigError(f"another batch (pid {holder}) is running on this folder; wait for it to finish "
                              "or give another --out", None, f"--out {out}") from None
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        except OSError:  # the pid is only for the message
            pass
        yield
    finally:
        os.close(fd)  # (the lock goes with it)


def check_writable(out: Path) -> None:
    """Refuse an output folder where no file can be made, before anything is run."""
    try:
        with tempfile.TemporaryFile(dir=out, prefix=".probe"):
            pass
    except OSError as e:
        raise OutputError(f"--out {out}: cannot write there ({e.strerror})") from None


def run_batch(pipeline: dict, pipeline_path: str | None, clips: Sequence[Path], out: Path, workers: int = 1,
              ray_address: str | None | bool = False, progress: Callable[[dict, int, int], None] | None = None
              ) -> BatchResult:
    """Retarget every clip not already done (see the module docstring). ``ray_address``: False for the
    process pool, None for ``--ray`` alone, else the cluster's address."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"--out {out}: cannot make the folder ({e.strerror})") from None
    with batch_lock(out):
        check_writable(out)
        return _run_locked(pipeline, pipeline_path, clips, out, workers, ray_address, progress)


def _todo(clips: Sequence[Path], out: Path, digest: str, manifest: Manifest, result: BatchResult) -> list[str]:
    """The clips not done for ``digest``; a done clip missing from the manifest gets its row back."""
    logged = {(r.get("clip"), r.get("hash")) for r in _read_manifest(manifest.path) if r.get("status") == "ok"}
    todo: list[str] = []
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
                manifest.append(row)  # finished, but killed before its manifest line
            continue
        todo.append(str(c))
    return todo


def _run_locked(pipeline: dict, pipeline_path: str | None, clips: Sequence[Path], out: Path, workers: int,
                ray_address: str | None | bool, progress: Callable[[dict, int, int], None] | None) -> BatchResult:
    digest = pipeline_hash(pipeline)
    result = BatchResult()
    t0 = time.perf_counter()
    with closing(Manifest(out / MANIFEST)) as manifest:
        todo = _todo(clips, out, digest, manifest, result)
        shutil.rmtree(out / PARTIAL, ignore_errors=True)  # a killed run's (this batch holds the folder's lock)
        try:
            (out / PARTIAL).mkdir(exist_ok=True)
        except OSError as e:
            raise cannot_write(e, out) from None
        try:
            _run_clips(todo, workers, (pipeline, pipeline_path, str(out), digest), ray_address, manifest, result,
                       progress)
        finally:
            shutil.rmtree(out / PARTIAL, ignore_errors=True)
    result.seconds = time.perf_counter() - t0
    return result


def _run_clips(todo: list[str], workers: int, init_args: tuple, ray_address: str | None | bool, manifest: Manifest,
               result: BatchResult, progress: Callable[[dict, int, int], None] | None) -> None:
    """Run the clips on the pool or Ray, each row into the manifest as it comes."""
    if not todo:
        return
    rows = (run_ray(todo, workers, init_args, ray_address or None) if ray_address is not False else
            run_local(todo, workers, init_args))
    with closing(rows):  # workers stopped (and a Ray of its own shut down) however the loop ends
        for i, row in enumerate(rows, 1):
            manifest.append(row)
            result.done.append(row)
            if progress:
                progress(row, i, len(todo))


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
        # (rows of a manifest written before limb_relative_cm existed have none)
        limb = [k for k in items[0][1].get("limb_relative_cm", {}) if all(k in m.get("limb_relative_cm", {}) for _, m in items)]
        out[name] = {
            "clips": len(items), "frames": int(frames.sum()),
            "ee_error_cm": {k: float(np.sum([f * m["ee_error_cm"][k] for f, m in items]) / frames.sum()) for k in roles},
            "limb_relative_cm": {k: float(np.sum([f * m["limb_relative_cm"][k] for f, m in items]) / frames.sum())
                                 for k in limb},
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


__all__ = ["run_batch", "export_npz", "all_rows", "find_clips", "pipeline_hash", "summary_table", "ClipRunner", "BatchResult",
           "MANIFEST", "OutputError", "batch_lock"]
