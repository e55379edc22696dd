"""``retargetkit gan-folds CONFIG.yaml [--fold NAME ...] [--stage STAGE ...] [--set KEY=VALUE ...]``.

The family k-fold protocol as one resumable command. Per fold (``<run_root>/<fold>/``):

1. ``robot-data``: :func:`retargetkit_gan.robot_data.build_robot_data` of the robot-data recipe with
   the fold's split (IK of its ``robot_source``: no clip of a held-out family) into ``robot_data/``;
2. ``train``: :func:`retargetkit_gan.train.train_from_config` of the training recipe with the fold's
   split, run folder and robot data; resumed from ``checkpoints/last.safetensors`` whenever one is
   there, so a killed run continues;
3. ``eval``: :func:`retargetkit.evaluation.runner.run_evaluation` of the fold's model next to the
   baseline on the fold's lists (``test``, ``unseen``, ``unseen_external``, ``external``) into
   ``eval.json``;

then ``report`` (:mod:`.report`): ``<run_root>/summary.json`` and ``summary.md``. The effective
recipes are written next to the results (``robot_data.yaml``, ``train.yaml``, ``eval.yaml``: each
can also be run by hand, e.g. ``torchrun ... train <run_root>/<fold>/train.yaml --resume``). A stage
is done when ``stages/<stage>.json`` holds the key (hash) of its effective recipe (and, for ``eval``,
of the checkpoint): done stages are skipped, a changed recipe runs its stage again (training then
continues from its checkpoint). A failing stage raises one line naming the fold and the stage.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import yaml

from retargetkit.config import load_yaml
from retargetkit.errors import ConfigError, RetargetkitError
from retargetkit.pipeline.spec import parse_retargeters

from ..robot_data import resolve_config_path
from . import STAGES
from .config import FoldsConfig, load_folds_config
from .families import ALL, load_families
from .splits import write_text


def merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``over`` merged in: mappings recursively, dotted keys (``train.steps``) as nested ones."""
    out = json.loads(json.dumps(base))  # a deep copy of plain data
    for key, value in over.items():
        parts = str(key).split(".")
        node = out
        for p in parts[:-1]:
            if not isinstance(node.get(p), dict):
                node[p] = {}
            node = node[p]
        last = parts[-1]
        if isinstance(value, Mapping) and isinstance(node.get(last), dict):
            node[last] = merge(node[last], value)
        else:
            node[last] = json.loads(json.dumps(value))
    return out


def stage_key(*parts: Any) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


def file_sha(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:16]


def _paths(value: Any, base: Path) -> Any:
    """A path (or list of paths) of a recipe resolved as the recipe's own reader would."""
    if isinstance(value, list):
        return [_paths(v, base) for v in value]
    return None if value is None else str(resolve_config_path(str(value), base))


class FoldRun:
    """One fold's effective recipes, folders and stage markers."""

    def __init__(self, cfg: FoldsConfig, fold: str, split: Path, recipes: Mapping[str, tuple[Path, dict]]):
        self.cfg, self.fold, self.split = cfg, fold, split
        self.folder = Path(cfg.run_root) / fold
        self.recipes = recipes

    def marker(self, stage: str) -> Path:
        return self.folder / "stages" / f"{stage}.json"

    def done(self, stage: str, key: str) -> bool:
        try:
            return json.loads(self.marker(stage).read_text(encoding="utf-8")).get("key") == key
        except (OSError, ValueError):
            return False

    def mark(self, stage: str, key: str, wall_s: float, **info: Any) -> None:
        write_text(self.marker(stage), json.dumps({"fold": self.fold, "stage": stage, "key": key,
                                                   "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
                                                   "wall_s": round(wall_s, 2), **info}, indent=1) + "\n")

    # -- effective recipes ---------------------------------------------------------------
    def robot_data_data(self) -> dict[str, Any]:
        path, d = self.recipes["robot_data"]
        base = path.parent
        d = dict(d)
        d["human_dir"] = _paths(d.get("human_dir", "../shared/data/human/bandai2"), base)
        d["split"] = str(self.split)
        d["out"] = str(self.folder / "robot_data")
        return d

    def train_data(self) -> dict[str, Any]:
        path, d = self.recipes["training"]
        base = path.parent
        d = json.loads(json.dumps(d))
        human = d.setdefault("human", {})
        human["dir"] = _paths(human.get("dir", "../shared/data/human/bandai2"), base)
        human["split"] = str(self.split)
        for e in human.get("extra") or []:
            if isinstance(e, dict) and "path" in e:
                e["path"] = _paths(e["path"], base)
        if isinstance(human.get("skeleton"), dict) and "path" in human["skeleton"]:
            human["skeleton"]["path"] = _paths(human["skeleton"]["path"], base)
        d["cache_dir"] = _paths(d.get("cache_dir", "runs/cache"), base)
        d["name"] = f"{d.get('name', 'gan')}_{self.fold}"
        d["run_dir"] = str(self.folder)
        d["robot_data"] = str(self.folder / "robot_data")
        return d

    def eval_data(self, split: Mapping[str, Any]) -> dict[str, Any]:
        ev = self.cfg.evaluation
        train = self.train_data()
        dirs = train["human"]["dir"]
        dirs = [dirs] if isinstance(dirs, str) else list(dirs)
        dirs.append(_paths(ev.external_dir, self.cfg.base))
        lists = [x for x in ev.lists if split.get(x)]
        ckpt = str(self.folder / ev.checkpoint)
        rts = [dict(r, checkpoint=r.get("checkpoint", ckpt)) if isinstance(r, dict) and r.get("type") == "gan" else r
               for r in ev.retargeters]
        return {"name": f"{self.cfg.name}_{self.fold}", "robot": train.get("robot", "torobo"),
                "human": {"dir": dirs, "profile": None, "split": str(self.split), "subsets": lists, "clips": ev.clips},
                "retargeters": rts}


def check_retargeters(items: list[Any], where: str | None) -> None:
    """Each retargeter's keys read by its plugin's config class now, not after hours of training (checks that
    need the robot and the clip wait for the build: they see no context here)."""
    from retargetkit import registry
    from retargetkit.config import Checker

    for s in parse_retargeters(items, where, "evaluation.retargeters"):
        reg = registry.lookup("retargeter", s.type)
        if reg.config is not None:
            reg.config.parse(Checker(dict(s.config), where, s.key))


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split())


class Protocol:
    """The protocol of one config: its folds, and each stage run or skipped."""

    def __init__(self, cfg: FoldsConfig, folds: Sequence[str] = (), progress: bool = True,
                 say: Callable[[str], None] = print):
        self.cfg, self.progress, self.say = cfg, progress, say
        fam = load_families()
        names = list(folds) or list(cfg.folds or fam.folds)
        known = [*fam.folds, ALL]
        for f in names:
            if f not in known:
                raise ConfigError(f"unknown fold {f!r} (folds: {', '.join(known)})", cfg.source,
                                  "folds" if not folds else None)
        self.fold_names = list(dict.fromkeys(names))
        splits = resolve_config_path(cfg.splits, cfg.base)
        self.recipes = {k: self._recipe(k) for k in ("training", "robot_data")}
        self.runs = {f: FoldRun(cfg, f, splits / f"{f}.json", self.recipes) for f in self.fold_names}
        for f, r in self.runs.items():
            if not r.split.is_file():
                raise ConfigError(f"split file {r.split} of fold {f} not found (python -m retargetkit_gan.folds.splits "
                                  "writes them)", cfg.source, "splits")
        self.check()

    def _recipe(self, which: str) -> tuple[Path, dict]:
        r = getattr(self.cfg, which)
        path = resolve_config_path(r.recipe, self.cfg.base)
        if not path.is_file():
            raise ConfigError(f"recipe {path} not found", self.cfg.source, f"{which}.recipe")
        data = load_yaml(path)
        if not isinstance(data, dict):
            raise ConfigError("expected a mapping", str(path))
        return path, merge(data, r.overrides)

    def check(self) -> None:
        """Every effective recipe read by its own reader before anything runs (a bad key: one line)."""
        from retargetkit.evaluation.eval_config import EvalConfig

        from ..robot_data import RobotDataConfig
        from ..training.config import TrainConfig

        run = next(iter(self.runs.values()))
        src = self.cfg.source or "gan-folds"
        for which, cls, data in (("robot_data", RobotDataConfig, run.robot_data_data()),
                                 ("training", TrainConfig, run.train_data())):
            where = f"{src}: {which} (recipe {self.recipes[which][0]} + {which}.overrides)"
            cls.from_data(data, where)
        EvalConfig.from_data(run.eval_data({"test": [1]}), f"{src}: evaluation")
        check_retargeters(self.cfg.evaluation.retargeters, src)
        names = [s.name for s in parse_retargeters(self.cfg.evaluation.retargeters, src, "evaluation.retargeters")]
        types = [r.get("type") if isinstance(r, dict) else r for r in self.cfg.evaluation.retargeters]
        if "gan" not in types or self.cfg.evaluation.baseline not in names:
            raise ConfigError(f"expected a gan retargeter and the baseline {self.cfg.evaluation.baseline!r} among "
                              f"{', '.join(names)}", src, "evaluation.baseline")

    # -- stages --------------------------------------------------------------------------
    def run(self, stages: Sequence[str] = STAGES) -> dict | None:
        """Run (or skip) ``stages`` for every fold, in order; the report last. Returns the report, if made."""
        from ..distributed import env_world

        wanted = [s for s in STAGES if s in set(stages)]
        if env_world() is not None and wanted != ["train"]:
            raise RetargetkitError("gan-folds under torchrun: give --stage train only (make the robot data first, "
                                   "evaluate after)")
        for fold, r in self.runs.items():
            for stage in wanted:
                if stage == "report":
                    continue
                try:
                    getattr(self, "stage_" + stage.replace("-", "_"))(r)
                except KeyboardInterrupt:
                    raise
                except RetargetkitError as e:
                    raise RetargetkitError(f"gan-folds: fold {fold}, stage {stage}: {_one_line(e)}") from e
                except Exception as e:  # a bug: the CLI logs the traceback with this as its cause
                    raise RuntimeError(f"gan-folds: fold {fold}, stage {stage}: {type(e).__name__}: {_one_line(e)}") from e
        if "report" in wanted:
            from .report import write_report

            try:
                return write_report(self.cfg, say=self.say)
            except RetargetkitError as e:
                raise RetargetkitError(f"gan-folds: stage report: {_one_line(e)}") from e
        return None

    def _write_recipe(self, r: FoldRun, name: str, data: dict) -> Path:
        p = r.folder / name
        write_text(p, yaml.safe_dump(data, sort_keys=False))
        return p

    def _skip(self, r: FoldRun, stage: str) -> None:
        m = json.loads(r.marker(stage).read_text(encoding="utf-8"))
        self.say(f"gan-folds: fold {r.fold}: {stage} already done ({m.get('finished')}), skipped")

    def stage_robot_data(self, r: FoldRun) -> None:
        from ..robot_data import build_robot_data, parse_config

        data = r.robot_data_data()
        key = stage_key(data)
        if r.done("robot-data", key):
            return self._skip(r, "robot-data")
        t0 = time.perf_counter()
        s = build_robot_data(parse_config(self._write_recipe(r, "robot_data.yaml", data)), progress=self.progress)
        ik = s.get("ik", {})
        r.mark("robot-data", key, time.perf_counter() - t0, random_clips=s["random"]["clips"], ik_clips=ik.get("clips", 0))
        self.say(f"gan-folds: fold {r.fold}: robot data in {data['out']}: {s['random']['clips']} random clips, "
                 f"{ik.get('clips', 0)} IK clips ({time.perf_counter() - t0:.1f} s)")

    def stage_train(self, r: FoldRun) -> None:
        from ..train import train_from_config

        data = r.train_data()
        key = stage_key(data)
        model = r.folder / self.cfg.evaluation.checkpoint
        if r.done("train", key) and model.is_file():
            return self._skip(r, "train")
        resume = (r.folder / "checkpoints" / "last.safetensors").is_file()
        t0 = time.perf_counter()
        v = train_from_config(self._write_recipe(r, "train.yaml", data), resume=resume, progress=self.progress)
        from ..training.config import TrainConfig

        steps = int(TrainConfig.from_data(data).train.steps)
        try:
            step = int(json.loads((r.folder / "checkpoints" / "last.json").read_text(encoding="utf-8"))["step"])
        except (OSError, ValueError, KeyError):
            step = -1
        if step < steps:  # stopped early (train.max_minutes): not done, the next run continues
            self.say(f"gan-folds: fold {r.fold}: training stopped at step {step} of {steps}; run again to continue")
            return
        r.mark("train", key, time.perf_counter() - t0, resumed=resume, step=step,
               validation={k: v[k] for k in ("cycle_mm", "ae_mm", "limb_cm") if k in (v or {})})

    def stage_eval(self, r: FoldRun) -> None:
        from retargetkit.evaluation.runner import format_table, load_eval, run_evaluation, to_json

        split = json.loads(r.split.read_text(encoding="utf-8"))
        data = r.eval_data(split)
        ckpts = [Path(x["checkpoint"]) for x in data["retargeters"] if isinstance(x, dict) and "checkpoint" in x]
        for c in ckpts:
            if not c.is_file():
                raise RetargetkitError(f"{c}: no model to evaluate (run the train stage first)")
        if r.folder / self.cfg.evaluation.checkpoint in ckpts and not r.marker("train").is_file():
            raise RetargetkitError(f"{r.marker('train')}: the training has not finished (run the train stage first)")
        key = stage_key(data, [file_sha(c) for c in ckpts])
        out = r.folder / "eval.json"
        if r.done("eval", key) and out.is_file():
            return self._skip(r, "eval")
        t0 = time.perf_counter()
        result = run_evaluation(load_eval(self._write_recipe(r, "eval.yaml", data)))
        write_text(out, to_json(result) + "\n")
        r.mark("eval", key, time.perf_counter() - t0, lists={k: len(v) for k, v in result["human"]["subsets"].items()})
        self.say(format_table(result))
        self.say(f"gan-folds: fold {r.fold}: evaluation in {out} ({time.perf_counter() - t0:.1f} s)")


def run_protocol(path: str | Path, folds: Sequence[str] = (), stages: Sequence[str] = STAGES,
                 overrides: Sequence[str] = (), progress: bool = True) -> dict | None:
    """``retargetkit gan-folds``: read the protocol file (after ``--set`` ``overrides``) and run it."""
    cfg = load_folds_config(path, overrides)
    return Protocol(cfg, folds, progress).run(stages or STAGES)
