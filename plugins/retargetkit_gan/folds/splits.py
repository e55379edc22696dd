"""One split file per fold of the family table, and the ``all`` split.

``python -m retargetkit_gan.folds.splits [--human-root ../shared/data/human] [--out DIR] [--check]``
writes ``plugins/retargetkit_gan/splits/folds/<fold>.json`` and ``all.json`` (``--check``: compares
instead, exit 1 on a difference). A fold's split is
:func:`retargetkit.evaluation.splits.content_split` of every clip of the table's ``datasets`` with the
contents of the fold's families held out (same lists and format as ``bandai_content.json``), plus:

* ``fold``, ``held_out_families``, ``seen_families``;
* ``unseen_external``: the external clips of the held-out families; ``external``: the others
  (a family that was trained on, or none). External clips are never in a training list.

``all``: nothing held out (``unseen`` empty), every external clip in ``external``: the split of the
model trained on every shared content. Deterministic: the clip names (not their order, nor the
machine) decide.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Sequence

from retargetkit.errors import ConfigError
from retargetkit.evaluation.splits import clip_content, content_split

from .families import ALL, FAMILIES_FILE, SPLITS_DIR, Families, load_families

DEFAULT_HUMAN_ROOT = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "human"
VALIDATION_CLIPS = 20


def dataset_names(fam: Families, human_root: str | Path) -> list[str]:
    """The BVH file names of the table's datasets under ``human_root`` (sorted, unique)."""
    names: set[str] = set()
    for d in fam.datasets:
        folder = Path(human_root) / d
        if not folder.is_dir():
            raise ConfigError(f"clip folder {folder} not found", fam.path, "datasets")
        names |= {p.name for p in folder.glob("*.bvh")}
    if not names:
        raise ConfigError(f"no *.bvh clips in {', '.join(fam.datasets)} under {human_root}", fam.path, "datasets")
    return sorted(names)


def fold_split(fam: Families, fold: str, names: Sequence[str], validation_clips: int = VALIDATION_CLIPS) -> dict:
    """The split of ``fold`` (or :data:`ALL`) over the clip ``names`` (module docstring)."""
    fam.check_contents(clip_content(n) for n in names)
    held_families = [] if fold == ALL else list(fam.folds[fold]) if fold in fam.folds else None
    if held_families is None:
        fam.held_contents(fold)  # raises: unknown fold
    s = content_split(names, fam.held_contents(fold), validation_clips)
    held = set(held_families)
    unseen_ext = sorted(k for k, f in fam.external.items() if f in held)
    other_ext = sorted(k for k in fam.external if k not in set(unseen_ext))
    counts = dict(s["counts"], unseen_external=len(unseen_ext), external=len(other_ext))
    rule = (s["rule"] + f"; contents held out: every content of the held-out families ({fam.path and Path(fam.path).name});"
            " external clips (never trained on): of a held-out family -> 'unseen_external', else -> 'external'")
    out = {"fold": fold, "held_out_families": held_families,
           "seen_families": [f for f in fam.families if f not in held],
           "rule": rule, "unseen_contents": s["unseen_contents"], "seen_contents": s["seen_contents"],
           "external_dir": fam.external_dir, "counts": counts}
    for k in ("human_train", "robot_source", "eval", "validation", "test", "unseen"):
        out[k] = s[k]
    out["unseen_external"] = unseen_ext
    out["external"] = other_ext
    return out


def all_folds(fam: Families) -> list[str]:
    """The table's folds and then :data:`ALL`."""
    return [*fam.folds, ALL]


def split_text(split: dict) -> str:
    return json.dumps(split, indent=1) + "\n"


def write_text(path: Path, text: str) -> None:
    """Write through a temporary file and ``os.replace`` (nothing half-written)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")  # one per process (torchrun ranks write the same files)
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def make_splits(human_root: str | Path = DEFAULT_HUMAN_ROOT, families: str | Path = FAMILIES_FILE,
                validation_clips: int = VALIDATION_CLIPS) -> dict[str, dict]:
    """fold name -> its split (every fold of the table, then ``all``)."""
    fam = load_families(families)
    names = dataset_names(fam, human_root)
    return {f: fold_split(fam, f, names, validation_clips) for f in all_folds(fam)}


def write_splits(out: str | Path = SPLITS_DIR, **kw) -> dict[str, dict]:
    """:func:`make_splits` written to ``out/<fold>.json``."""
    splits = make_splits(**kw)
    for f, s in splits.items():
        write_text(Path(out) / f"{f}.json", split_text(s))
    return splits


def main(argv: Sequence[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m retargetkit_gan.folds.splits", description=__doc__.split("\n\n")[0])
    ap.add_argument("--human-root", default=str(DEFAULT_HUMAN_ROOT), help="folder of the table's datasets")
    ap.add_argument("--families", default=str(FAMILIES_FILE), help="the family table")
    ap.add_argument("--out", default=str(SPLITS_DIR), help="folder of the split files")
    ap.add_argument("--validation", type=int, default=VALIDATION_CLIPS, help="validation clips taken from eval")
    ap.add_argument("--check", action="store_true", help="compare with the files in --out instead of writing")
    a = ap.parse_args(argv)
    try:
        splits = make_splits(a.human_root, a.families, a.validation)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    differ = []
    for f, s in splits.items():
        p = Path(a.out) / f"{f}.json"
        if a.check:
            if not p.is_file() or p.read_text(encoding="utf-8") != split_text(s):
                differ.append(str(p))
        else:
            write_text(p, split_text(s))
        c = s["counts"]
        print(f"{p}: held out {', '.join(s['held_out_families']) or 'nothing'}; " + ", ".join(f"{k} {v}" for k, v in c.items()))
    if differ:
        print(f"differ from a regeneration: {', '.join(differ)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
