"""The project's benchmarks on this checkout and on an earlier revision, in one run, side by side.

Usage::

    python benchmarks/compare_revisions.py REV [--only ik,eval,stream] [--clips 10] [--repeat N] [--json]

For a restructuring that must not change behaviour: runs ``benchmarks/ik.py`` (IK on the test
clips), ``retargetkit eval examples/gan/eval.yaml`` on ``--clips`` clips (gan, mink and placo) and
``benchmarks/stream_latency.py`` (the gan's streaming step) once on REV (a git worktree in a
temporary folder, its code first on ``PYTHONPATH`` so that the installed environment runs it) and
once on this checkout, back to back, so both see the same machine load; with ``--repeat N`` each
benchmark runs N times on each side, the order swapped every time (whichever runs second is a few
per cent slower here, on the same code), and each timing is the median of its N runs. Prints every
number of the two JSON documents that differs: quality figures should be identical, timings within
noise (their ratio is printed). Needs ``../shared`` (the benchmarks skip without it).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"

BENCHMARKS: dict[str, list[str]] = {
    "ik": ["benchmarks/ik.py", "--repeat", "1", "--json"],
    "eval": ["-m", "retargetkit.cli", "eval", "examples/gan/eval.yaml", "--json"],
    "stream": ["benchmarks/stream_latency.py", "--json"],
}
TIMING_WORDS = {"ms", "fps", "s", "seconds", "time", "wall", "cpu"}  # words of a timing's key (cpu_ms_p50)


def checkout(rev: str, parent: Path) -> Path:
    """A worktree of ``rev`` at ``parent/repo`` with ``parent/shared`` pointing at the shared data."""
    repo = parent / "repo"
    r = subprocess.run(["git", "worktree", "add", "--detach", "-f", str(repo), rev], cwd=ROOT, capture_output=True,
                       text=True)
    if r.returncode != 0:
        raise SystemExit(f"error: cannot check out {rev!r}: {' '.join(r.stderr.split()) or 'git worktree add failed'}")
    (parent / "shared").symlink_to(SHARED.resolve())
    return repo


def base_env(repo: Path) -> dict[str, str]:
    """The environment that makes this interpreter import ``repo``'s core, plugins and robot bundles."""
    paths = [repo, repo / "plugins", *sorted(p for p in (repo / "robots").iterdir() if p.is_dir())]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(map(str, paths))
    return env


def run(name: str, cwd: Path, env: dict[str, str], clips: int) -> Any:
    cmd = [sys.executable, *BENCHMARKS[name]]
    if name == "eval":
        cmd += ["--set", f"human.clips={clips}"]
    r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"{name} failed in {cwd} (exit {r.returncode}): {r.stderr.strip().splitlines()[-1:]}")
    return json.loads(r.stdout)


def flatten(doc: Any, prefix: str = "") -> dict[str, Any]:
    """``{"a.b[0].c": leaf}`` for every number, string or null in ``doc``."""
    if isinstance(doc, dict):
        out: dict[str, Any] = {}
        for k, v in doc.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
        return out
    if isinstance(doc, list):
        out = {}
        for i, v in enumerate(doc):
            out.update(flatten(v, f"{prefix}[{i}]"))
        return out
    return {prefix: doc}


def is_timing(key: str) -> bool:
    leaf = key.rsplit(".", 1)[-1].lower()
    return bool(TIMING_WORDS & set(leaf.split("_")))


def _in_repo(value: Any, repo: Path) -> Any:
    """A path inside ``repo`` as ``<repo>/...`` (the two checkouts have different roots)."""
    return value.replace(str(repo), "<repo>") if isinstance(value, str) else value


def compare(base: Any, head: Any, base_repo: Path = ROOT) -> tuple[list[tuple[str, Any, Any]], list[tuple[str, float, float]], int]:
    """(quality figures that differ, timings, how many quality figures were compared) between two
    JSON documents; ``meta`` (the machine's load) is neither."""
    fb, fh = flatten(base), flatten(head)
    quality, timing, compared = [], [], 0
    for key in sorted(set(fb) | set(fh)):
        if key.split(".")[0] == "meta":
            continue
        b, h = _in_repo(fb.get(key, "<absent>"), base_repo), _in_repo(fh.get(key, "<absent>"), ROOT)
        numbers = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (b, h))
        if numbers and is_timing(key):
            timing.append((key, float(b), float(h)))
            continue
        compared += 1
        if b != h:
            quality.append((key, b, h))
    return quality, timing, compared


def median_of(pairs: list[tuple[Any, Any]], side: int, key: str) -> float:
    """The median over the runs of one side's figure ``key``."""
    import statistics

    return statistics.median(float(flatten(p[side])[key]) for p in pairs)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", help="the earlier revision (a commit, tag or branch)")
    ap.add_argument("--only", default=",".join(BENCHMARKS), help="comma-separated: " + ", ".join(BENCHMARKS))
    ap.add_argument("--clips", type=int, default=10, help="eval clips (default 10)")
    ap.add_argument("--repeat", type=int, default=1, help="runs per side, order swapped each time (default 1)")
    ap.add_argument("--json", action="store_true", help="print one JSON document")
    args = ap.parse_args()
    if not SHARED.is_dir():
        print(f"skip: {SHARED} is absent (the benchmarks read real clips from it)")
        return 0
    names = [n.strip() for n in args.only.split(",") if n.strip()]
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        ap.error(f"--only: unknown {', '.join(unknown)} (known: {', '.join(BENCHMARKS)})")
    report: dict[str, Any] = {"rev": args.rev, "repeat": args.repeat, "benchmarks": {}}
    with tempfile.TemporaryDirectory(prefix="retargetkit-rev-") as tmp:
        repo = checkout(args.rev, Path(tmp))
        try:
            for name in names:
                pairs = []
                for i in range(max(1, args.repeat)):
                    sides = [("base", repo, base_env(repo)), ("head", ROOT, dict(os.environ))]
                    got = {side: run(name, cwd, env, args.clips) for side, cwd, env in (sides if i % 2 == 0 else sides[::-1])}
                    pairs.append((got["base"], got["head"]))
                quality, timing, compared = compare(pairs[0][0], pairs[0][1], repo)
                if len(pairs) > 1:
                    timing = [(k, median_of(pairs, 0, k), median_of(pairs, 1, k)) for k, _, _ in timing]
                report["benchmarks"][name] = {
                    "quality_compared": compared,
                    "quality_differences": [{"key": k, "base": b, "head": h} for k, b, h in quality],
                    "timings": [{"key": k, "base": b, "head": h, "ratio": (h / b if b else None)} for k, b, h in timing],
                }
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(repo)], cwd=ROOT, capture_output=True)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    for name, res in report["benchmarks"].items():
        diffs = res["quality_differences"]
        print(f"## {name}: {len(diffs)} of {res['quality_compared']} quality figures differ from {args.rev}")
        for d in diffs:
            print(f"  {d['key']}: {d['base']} -> {d['head']}")
        print("  timing (base -> head, ratio):")
        for t in res["timings"]:
            ratio = f"{t['ratio']:.2f}x" if t["ratio"] is not None else "-"
            print(f"    {t['key']}: {t['base']:.4g} -> {t['head']:.4g} ({ratio})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
