"""Dataset exports of a motion library (``retargetkit batch --export NAME``).

Each export is a function ``(out, manifest_rows) -> written paths`` in :data:`EXPORTS`, which is
what ``--export`` offers; a new export format is one more function and entry here.
``npz``: one ``OUT/export/<retargeter>.npz`` per retargeter over the ok clips of a batch
manifest; the layout is docs/batch.md's "The NPZ export".
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Callable

from retargetkit.errors import RetargetkitError
from retargetkit.formats.runfolder import JOINTS_CSV, read_joints_csv


def export_npz(out: Path, rows: list[dict]) -> list[Path]:
    """One ``out/export/<retargeter>.npz`` per retargeter over the ok clips (``rows``: manifest rows)."""
    import numpy as np

    ok = sorted((r for r in rows if r["status"] == "ok"), key=lambda r: r["clip"])
    names = sorted({n for r in ok for n in r["metrics"]})
    written = []
    (out / "export").mkdir(exist_ok=True)
    for name in names:
        qs, ts, clips, fps, offsets, meta, joints = [], [], [], [], [0], [], None
        for r in ok:
            csv_path = out / r["clip"] / name / JOINTS_CSV
            if not csv_path.is_file():
                continue
            traj = read_joints_csv(csv_path)
            header = list(traj.joint_names)
            if joints is None:
                joints = header
            elif header != joints:
                raise RetargetkitError(f"{csv_path}: joints differ from the other clips' ({len(header)} vs {len(joints)})")
            qs.append(traj.q.astype(np.float32))
            ts.append(traj.times.astype(np.float32))
            clips.append(r["clip"])
            fps.append(float(1.0 / np.median(np.diff(traj.times))) if traj.n_frames > 1 else 0.0)
            offsets.append(offsets[-1] + traj.n_frames)
            meta.append({"clip": r["clip"], "path": r["path"], "frames": traj.n_frames, "metrics": r["metrics"][name]})
        if joints is None:
            continue
        path = out / "export" / f"{name}.npz"
        tmp = path.with_suffix(".tmp.npz")
        np.savez_compressed(tmp, q=np.concatenate(qs), time=np.concatenate(ts), offsets=np.array(offsets, np.int64),
                            clips=np.array(clips), fps=np.array(fps), joint_names=np.array(joints),
                            retargeter=np.array(name), metadata_json=np.array(json.dumps(meta)))
        os.replace(tmp, path)
        written.append(path)
    return written


#: ``--export`` name -> the function writing it
EXPORTS: dict[str, Callable[[Path, list[dict]], list[Path]]] = {"npz": export_npz}
