"""A LeRobot v3 dataset (the layout of lerobot >= 0.4, ``codebase_version`` "v3.0") written with
pyarrow alone, from whole episodes of robot states.

The folder holds ``meta/info.json``, ``meta/stats.json``, ``meta/tasks.parquet``,
``meta/episodes/chunk-000/file-000.parquet`` and ``data/chunk-CCC/file-FFF.parquet``; see
docs/lerobot-export.md. It is built in a hidden temporary folder beside the target and moved into
place whole, so the target is either the old dataset or the new one, never half of one.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from retargetkit.errors import RetargetkitError

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000                 # files per chunk folder (LeRobot's default)
DATA_FILE_SIZE_IN_MB = 100         # a data file is closed once it holds this much (LeRobot's default)
VIDEO_FILE_SIZE_IN_MB = 200        # (no videos here; LeRobot's default, for info.json)
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
STATE, ACTION = "observation.state", "action"
INDEX_FEATURES = ("timestamp", "frame_index", "episode_index", "index", "task_index")


@dataclass
class Episode:
    """One episode: ``state`` ``(T, S)`` per frame (the action is the next frame's ``state[:, action_columns]``),
    its ``task`` and free ``metadata`` columns (str, int, float values) for ``meta/episodes``."""

    state: np.ndarray
    task: str
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def length(self) -> int:
        return len(self.state)


@dataclass
class DatasetLayout:
    """What every episode of a dataset shares: the rate, the state's and the action's column names
    (the action's a subset of the state's), and the robot's name."""

    fps: int
    state_names: list[str]
    action_names: list[str]
    robot_type: str | None = None

    @property
    def action_columns(self) -> list[int]:
        return [self.state_names.index(n) for n in self.action_names]

    def features(self) -> dict[str, dict]:
        """LeRobot's feature dictionary of ``info.json``."""
        out = {STATE: {"dtype": "float32", "shape": [len(self.state_names)], "names": list(self.state_names)},
               ACTION: {"dtype": "float32", "shape": [len(self.action_names)], "names": list(self.action_names)}}
        out["timestamp"] = {"dtype": "float32", "shape": [1], "names": None}
        for name in INDEX_FEATURES[1:]:
            out[name] = {"dtype": "int64", "shape": [1], "names": None}
        return out


def frame_columns(layout: DatasetLayout, episode: Episode, episode_index: int, first_index: int,
                  task_index: int) -> dict[str, np.ndarray]:
    """The data columns of one episode: state, action (the next frame's, the last frame's own at the
    end), timestamp ``frame_index / fps`` and the indices."""
    state = np.asarray(episode.state, dtype=np.float32)
    n = len(state)
    nxt = np.concatenate([state[1:], state[-1:]]) if n else state
    frames = np.arange(n, dtype=np.int64)
    return {STATE: state, ACTION: np.ascontiguousarray(nxt[:, layout.action_columns]),
            "timestamp": (frames / layout.fps).astype(np.float32), "frame_index": frames,
            "episode_index": np.full(n, episode_index, np.int64), "index": first_index + frames,
            "task_index": np.full(n, task_index, np.int64)}


def feature_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """min, max, mean, std, count and the quantiles q01 .. q99 over the frames of ``values`` ``(T, D)``
    or ``(T,)`` (then shape ``(1,)`` each, as LeRobot keeps them)."""
    x = np.asarray(values, dtype=np.float64)
    x = x.reshape(len(x), -1)
    out = {"min": x.min(axis=0), "max": x.max(axis=0), "mean": x.mean(axis=0), "std": x.std(axis=0),
           "count": np.array([len(x)], np.int64)}
    for q in QUANTILES:
        out[f"q{int(round(q * 100)):02d}"] = np.quantile(x, q, axis=0)
    return out


def _stats_json(stats: dict[str, dict[str, np.ndarray]]) -> dict:
    return {k: {s: v.tolist() for s, v in d.items()} for k, d in stats.items()}


class _Writer:
    """Writes the files of one dataset into ``root`` (a fresh folder)."""

    def __init__(self, root: Path, layout: DatasetLayout):
        import pyarrow as pa

        self.pa, self.root, self.layout = pa, root, layout
        self.features = layout.features()
        self.schema = self._data_schema()

    def _data_schema(self):
        pa = self.pa
        fields = [pa.field(STATE, pa.list_(pa.float32(), len(self.layout.state_names))),
                  pa.field(ACTION, pa.list_(pa.float32(), len(self.layout.action_names))),
                  pa.field("timestamp", pa.float32())]
        fields += [pa.field(n, pa.int64()) for n in INDEX_FEATURES[1:]]
        hf = json.dumps({"info": {"features": _hf_features(self.features)}})
        return pa.schema(fields, metadata={"huggingface": hf})

    def _table(self, cols: dict[str, np.ndarray]):
        pa = self.pa
        arrays = []
        for f in self.schema:
            v = cols[f.name]
            if pa.types.is_fixed_size_list(f.type):
                flat = pa.array(v.reshape(-1), pa.float32())
                arrays.append(pa.FixedSizeListArray.from_arrays(flat, f.type.list_size))
            else:
                arrays.append(pa.array(v, f.type))
        return pa.Table.from_arrays(arrays, schema=self.schema)

    def write(self, episodes: Sequence[Episode]) -> dict:
        """Every file; returns the ``info.json`` contents."""
        import pyarrow.parquet as pq

        tasks = list(dict.fromkeys(e.task for e in episodes))
        task_index = {t: i for i, t in enumerate(tasks)}
        bytes_per_frame = 4 * (len(self.layout.state_names) + len(self.layout.action_names)) + 4 + 8 * 4
        file_no, in_file, writer = 0, 0, None
        rows, all_stats, total = [], [], 0
        try:
            for i, ep in enumerate(episodes):
                if writer is not None and (in_file + ep.length) * bytes_per_frame > DATA_FILE_SIZE_IN_MB * 2 ** 20:
                    writer.close()
                    writer, file_no, in_file = None, file_no + 1, 0
                chunk, file = divmod(file_no, CHUNKS_SIZE)
                if writer is None:
                    path = self.root / DATA_PATH.format(chunk_index=chunk, file_index=file)
                    path.parent.mkdir(parents=True, exist_ok=True)
                    writer = pq.ParquetWriter(path, self.schema, compression="snappy")
                cols = frame_columns(self.layout, ep, i, total, task_index[ep.task])
                writer.write_table(self._table(cols))
                stats = {k: feature_stats(v) for k, v in cols.items()}
                all_stats.append(stats)
                rows.append(self._episode_row(ep, i, chunk, file, total, stats))
                total += ep.length
                in_file += ep.length
        finally:
            if writer is not None:
                writer.close()
        self._write_episodes(rows)
        self._write_tasks(tasks)
        _write_json(self.root / "meta" / "stats.json", _stats_json(aggregate_stats(all_stats)))
        info = {"codebase_version": CODEBASE_VERSION, "robot_type": self.layout.robot_type,
                "total_episodes": len(episodes), "total_frames": total, "total_tasks": len(tasks),
                "chunks_size": CHUNKS_SIZE, "data_files_size_in_mb": DATA_FILE_SIZE_IN_MB,
                "video_files_size_in_mb": VIDEO_FILE_SIZE_IN_MB, "fps": self.layout.fps,
                "splits": {"train": f"0:{len(episodes)}"}, "data_path": DATA_PATH,
                "video_path": None, "features": self.features}
        _write_json(self.root / "meta" / "info.json", info)
        return info

    @staticmethod
    def _episode_row(ep: Episode, i: int, chunk: int, file: int, first: int, stats: dict) -> dict:
        row: dict[str, Any] = {"episode_index": i, "tasks": [ep.task], "length": ep.length,
                               "data/chunk_index": chunk, "data/file_index": file,
                               "dataset_from_index": first, "dataset_to_index": first + ep.length}
        for key, d in stats.items():
            for s, v in d.items():
                row[f"stats/{key}/{s}"] = v.tolist()
        row.update({"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
        row.update(ep.metadata)
        return row

    def _write_episodes(self, rows: list[dict]) -> None:
        import pyarrow.parquet as pq

        keys = list(dict.fromkeys(k for r in rows for k in r))
        table = self.pa.Table.from_pydict({k: [r.get(k) for r in rows] for k in keys})
        path = self.root / EPISODES_PATH.format(chunk_index=0, file_index=0)
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, path, compression="snappy")

    def _write_tasks(self, tasks: list[str]) -> None:
        """``meta/tasks.parquet`` as pandas writes a frame of ``task_index`` indexed by the task text
        (LeRobot reads it with ``pandas.read_parquet`` and looks tasks up by the index)."""
        import pyarrow.parquet as pq

        pa = self.pa
        pandas_meta = {
            "index_columns": ["__index_level_0__"],
            "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object",
                                "metadata": {"encoding": "UTF-8"}}],
            "columns": [{"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
                         "numpy_type": "int64", "metadata": None},
                        {"name": None, "field_name": "__index_level_0__", "pandas_type": "unicode",
                         "numpy_type": "object", "metadata": None}],
            "creator": {"library": "pyarrow", "version": pa.__version__}, "pandas_version": "2.2.3"}
        schema = pa.schema([pa.field("task_index", pa.int64()), pa.field("__index_level_0__", pa.string())],
                           metadata={"pandas": json.dumps(pandas_meta)})
        table = pa.Table.from_arrays([pa.array(range(len(tasks)), pa.int64()), pa.array(tasks, pa.string())],
                                     schema=schema)
        pq.write_table(table, self.root / "meta" / "tasks.parquet")


def _hf_features(features: dict[str, dict]) -> dict:
    """The ``datasets`` (>= 4) feature types of the data columns, for the parquet schema's metadata."""
    out = {}
    for name, ft in features.items():
        value = {"dtype": ft["dtype"], "_type": "Value"}
        out[name] = value if ft["shape"] == [1] else {"feature": value, "length": ft["shape"][0], "_type": "List"}
    return out


def aggregate_stats(per_episode: list[dict[str, dict[str, np.ndarray]]]) -> dict[str, dict[str, np.ndarray]]:
    """The dataset's stats from the episodes': min/max over all, frame-weighted mean, pooled std,
    frame-weighted quantiles (as LeRobot aggregates them: an approximation for the quantiles)."""
    out = {}
    for key in per_episode[0]:
        eps = [s[key] for s in per_episode]
        counts = np.array([e["count"][0] for e in eps], np.float64)
        w = counts[:, None] / counts.sum()
        means = np.stack([e["mean"] for e in eps])
        mean = (w * means).sum(axis=0)
        var = (w * (np.stack([e["std"] for e in eps]) ** 2 + (means - mean) ** 2)).sum(axis=0)
        agg = {"min": np.min([e["min"] for e in eps], axis=0), "max": np.max([e["max"] for e in eps], axis=0),
               "mean": mean, "std": np.sqrt(var), "count": np.array([int(counts.sum())], np.int64)}
        for q in eps[0]:
            if q.startswith("q"):
                agg[q] = (w * np.stack([e[q] for e in eps])).sum(axis=0)
        out[key] = agg
    return out


def _write_json(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=4, ensure_ascii=False) + "\n")


def write_dataset(target: Path, layout: DatasetLayout, episodes: Sequence[Episode]) -> Path:
    """The dataset of ``episodes`` at ``target`` (a folder, replaced whole if it exists). An
    unwritable place is one line naming it; nothing is left half-written there."""
    if not episodes:
        raise RetargetkitError(f"{target}: no episodes to write")
    for ep in episodes:
        if ep.state.ndim != 2 or ep.state.shape[1] != len(layout.state_names) or ep.length < 1:
            raise RetargetkitError(f"{target}: episode {ep.task!r} has state {ep.state.shape}, "
                                   f"expected (frames >= 1, {len(layout.state_names)})")
    target = Path(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=target.parent))
    except OSError as e:
        raise RetargetkitError(f"{target}: cannot write the LeRobot dataset there ({os_error_reason(e)})") from None
    try:
        _Writer(staging, layout).write(episodes)
        _move_into_place(staging, target)
    except OSError as e:
        raise RetargetkitError(f"{target}: cannot write the LeRobot dataset there ({os_error_reason(e)})") from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return target


def os_error_reason(e: OSError) -> str:
    """An OS error's reason and the path it was about: ``File exists: /out/export``."""
    return f"{e.strerror or e}: {e.filename}" if e.filename else str(e.strerror or e)


def _move_into_place(staging: Path, target: Path) -> None:
    """``staging`` becomes ``target``; an old ``target`` is moved aside first and removed after."""
    old = None
    if target.exists() or target.is_symlink():
        if not target.is_dir():
            raise RetargetkitError(f"{target}: exists and is not a folder; expected the LeRobot dataset's folder")
        old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
        os.replace(target, old / target.name)
    try:
        os.replace(staging, target)
    except OSError:
        if old is not None:
            os.replace(old / target.name, target)
        raise
    finally:
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
