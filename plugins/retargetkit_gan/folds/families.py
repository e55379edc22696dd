"""The family table ``plugins/retargetkit_gan/splits/families.json``, read and checked.

``families``: family -> its motion contents (the file names' motion field,
:func:`retargetkit.evaluation.splits.clip_content`); ``folds``: fold -> the families it holds out;
``external``: clip path under the human data root's ``external_dir`` -> its family (``null``: none);
``datasets``: the folders of the human data root whose clips are split.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from retargetkit.errors import ConfigError

FAMILIES_FILE = Path(__file__).resolve().parents[1] / "splits" / "families.json"
SPLITS_DIR = FAMILIES_FILE.parent / "folds"
#: the split of the shipped model: every content trained
ALL = "all"


@dataclass(frozen=True)
class Families:
    """The parsed table (module docstring)."""

    families: dict[str, list[str]]
    folds: dict[str, list[str]]
    external: dict[str, str | None]
    external_dir: str
    datasets: list[str]
    path: str = str(FAMILIES_FILE)

    def family_of(self, content: str) -> str:
        """The family of a motion content; ConfigError when it has none."""
        for f, contents in self.families.items():
            if content in contents:
                return f
        raise ConfigError(f"motion content {content!r} is in no family (add it to one)", self.path, "families")

    def held_contents(self, fold: str) -> list[str]:
        """Every content of the families fold ``fold`` holds out (none for ``all``)."""
        if fold == ALL:
            return []
        if fold not in self.folds:
            raise ConfigError(f"unknown fold {fold!r} (folds: {', '.join([*self.folds, ALL])})", self.path, "folds")
        return sorted(c for f in self.folds[fold] for c in self.families[f])

    def check_contents(self, contents: Iterable[str]) -> None:
        """Every content found in the data is in exactly one family (ConfigError naming the first that is not)."""
        for c in sorted(set(contents)):
            n = sum(c in v for v in self.families.values())
            if n != 1:
                raise ConfigError(f"motion content {c!r} is in {n} families (expected exactly one)", self.path,
                                  "families")


def load_families(path: str | Path = FAMILIES_FILE) -> Families:
    """Read and check the table: known families in every fold and external entry, no content twice."""
    p = str(path)
    try:
        d = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError("family table not found", p) from None
    except (OSError, ValueError) as e:
        raise ConfigError(f"cannot read the family table: {e}", p) from None
    if not isinstance(d, dict):
        raise ConfigError("expected a JSON object", p)
    fams = {str(k): [str(c) for c in v] for k, v in dict(d.get("families") or {}).items()}
    if not fams:
        raise ConfigError("expected a non-empty mapping family -> contents", p, "families")
    seen: dict[str, str] = {}
    for f, contents in fams.items():
        for c in contents:
            if c in seen:
                raise ConfigError(f"content {c!r} is in families {seen[c]} and {f} (expected exactly one)", p,
                                  f"families.{f}")
            seen[c] = f
    folds = {str(k): [str(f) for f in v] for k, v in dict(d.get("folds") or {}).items()}
    if ALL in folds:
        raise ConfigError(f"fold name {ALL!r} is reserved for the split of every content", p, f"folds.{ALL}")
    for k, v in folds.items():
        bad = [f for f in v if f not in fams]
        if not v or bad:
            raise ConfigError(f"expected a non-empty list of families (unknown: {', '.join(bad) or '-'})", p, f"folds.{k}")
    external = {str(k): (None if v is None else str(v)) for k, v in dict(d.get("external") or {}).items()}
    for k, v in external.items():
        if v is not None and v not in fams:
            raise ConfigError(f"unknown family {v!r} (families: {', '.join(fams)})", p, f"external.{k}")
    datasets = [str(x) for x in d.get("datasets") or []]
    if not datasets:
        raise ConfigError("expected a non-empty list of folders of the human data root", p, "datasets")
    return Families(fams, folds, external, str(d.get("external_dir", "external")), datasets, p)
