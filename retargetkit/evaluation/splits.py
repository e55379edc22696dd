"""Clip splits by hash and by motion content (leave-content-out).

A split is a JSON file of named lists of clip file names (``human_train``,
``robot_source``, ``eval``, ...). Two rules make them:

* **by hash** (:func:`hash_bucket`): SHA-256 of the file name, first 8 hex
  digits, mod 100. Deterministic, independent of the order or number of
  files; a clip keeps its side when others are added.
* **by content** (:func:`content_split`): the motion content is read from the
  file name (:func:`clip_content`, e.g. ``dataset-2_wave-left-hand_active_001.bvh``
  -> ``wave-left-hand``). Every clip of a held-out content goes to ``unseen``
  and nowhere else, so neither the human side nor the robot data (IK of
  ``robot_source``) ever sees those motions; the other clips are split by
  hash as before. Measuring on ``unseen`` next to the in-distribution
  ``test`` list is the project's generalisation protocol (docs/evaluation.md).

``python -m retargetkit.evaluation.splits DIR [DIR ...] --hold-out a,b --out split.json``
writes a content split.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path
from typing import Iterable, Sequence

_CONTENT = re.compile(r"^dataset-\d+_([^_]+)_")


def hash_bucket(name: str) -> int:
    """0..99 from the SHA-256 of the file name (not the path)."""
    return int(hashlib.sha256(Path(name).name.encode()).hexdigest()[:8], 16) % 100


def hash_side(name: str) -> str:
    """``eval`` [0, 10), ``robot_source`` [10, 40), ``human_train`` [40, 100)."""
    h = hash_bucket(name)
    return "eval" if h < 10 else "robot_source" if h < 40 else "human_train"


def clip_content(name: str) -> str:
    """The motion content of a clip from its file name.

    Bandai Namco names (``dataset-N_<content>_<style>[_<id>].bvh``) give the
    second field; any other name gives its stem without trailing digits and
    separators (``jump_02.bvh`` -> ``jump``)."""
    stem = Path(name).name
    m = _CONTENT.match(stem)
    if m:
        return m.group(1)
    stem = Path(stem).stem
    return re.sub(r"[\s_\-.]*\d+$", "", stem) or stem


def find_clip(name: str, folders: Sequence[Path]) -> Path | None:
    """The first of ``folders`` that holds the clip file ``name`` (its path), or None."""
    for d in folders:
        if (Path(d) / name).is_file():
            return Path(d) / name
    return None


def spread(names: Sequence[str], n: int | None) -> list[str]:
    """``n`` names spread evenly over the sorted list (all when ``n`` is None or too big)."""
    import numpy as np

    names = sorted(names)
    if n is None or n >= len(names):
        return names
    idx = np.linspace(0, len(names) - 1, n).round().astype(int)
    return [names[i] for i in idx]


def content_split(names: Iterable[str], hold_out: Sequence[str], validation_clips: int = 20) -> dict:
    """A leave-content-out split of ``names`` (file names).

    Lists: ``human_train``, ``robot_source``, ``eval`` (by hash, seen contents only),
    ``validation`` (``validation_clips`` of ``eval`` spread evenly: for model selection),
    ``test`` (``eval`` minus ``validation``: in-distribution report) and ``unseen``
    (every clip of a held-out content: the generalisation report)."""
    held = set(hold_out)
    out: dict[str, list[str]] = {"human_train": [], "robot_source": [], "eval": [], "unseen": []}
    contents: dict[str, int] = {}
    for n in sorted({Path(x).name for x in names}):
        c = clip_content(n)
        contents[c] = contents.get(c, 0) + 1
        out["unseen" if c in held else hash_side(n)].append(n)
    missing = sorted(held - set(contents))
    if missing:
        raise ValueError(f"held-out contents not found in the clip names: {', '.join(missing)}")
    val = spread(out["eval"], validation_clips)
    out["validation"] = val
    out["test"] = [n for n in out["eval"] if n not in set(val)]
    seen = sorted(c for c in contents if c not in held)
    return {
        "rule": ("content = the file name's motion field (retargetkit.evaluation.splits.clip_content); every clip of an "
                 "unseen content -> 'unseen'; the rest by sha256(file name)[:8] as hex int mod 100: [0,10) eval, "
                 "[10,40) robot_source, [40,100) human_train; validation = eval spread evenly "
                 f"({validation_clips}), test = eval minus validation"),
        "unseen_contents": sorted(held),
        "seen_contents": seen,
        "counts": {k: len(v) for k, v in out.items()},
        **out,
    }


def main(argv: Sequence[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m retargetkit.evaluation.splits", description=__doc__.split("\n\n")[0])
    ap.add_argument("dirs", nargs="+", help="folders of *.bvh clips")
    ap.add_argument("--hold-out", required=True, help="comma-separated motion contents kept out of training")
    ap.add_argument("--validation", type=int, default=20, help="validation clips taken from eval")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    names: list[str] = []
    for d in a.dirs:
        p = Path(d)
        if not p.is_dir():
            ap.error(f"{d}: not a folder")
        names += [f.name for f in p.glob("*.bvh")]
    try:
        split = content_split(names, [s for s in a.hold_out.split(",") if s], a.validation)
    except ValueError as e:
        ap.error(str(e))
    Path(a.out).write_text(json.dumps(split, indent=1) + "\n", encoding="utf-8")
    print(f"{a.out}: " + ", ".join(f"{k} {v}" for k, v in split["counts"].items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
