"""The user's SMPL-H / SMPL-X body model: found where the smplx package looks, read without pickles, and
its rest joints for a subject's betas through the smplx package's own blend-shape and joint regressor."""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from retargetkit.errors import RetargetkitError

NAMES = {"smplh": "SMPL-H", "smplx": "SMPL-X"}
WHERE = {"smplh": "https://mano.is.tue.mpg.de (the extended SMPL+H model, .npz)",
         "smplx": "https://smpl-x.is.tue.mpg.de (SMPL-X, .npz)"}
#: the arrays the rest joints need (the smplx package also reads posedirs, weights, f, ...)
KEYS = ("v_template", "shapedirs", "J_regressor", "kintree_table")
#: smplx's shape space: models with fewer shape directions use at most 10 betas (``smplx.body_models.SMPL``)
SHAPE_SPACE_DIM = 300


class BodyModelError(RetargetkitError):
    """The body model is missing or unreadable (one line: which file, where the files come from)."""


def model_file(model_path: Path, model_type: str, gender: str) -> Path:
    """The model file: ``model_path`` itself when it is a file, else ``<model_path>/<type>/<TYPE>_<GENDER>.npz``
    (the smplx package's layout), else ``<model_path>/<type>/<gender>/model.npz`` (AMASS's)."""
    if model_path.is_file():
        return model_path
    name = f"{model_type.upper()}_{gender.upper()}.npz"
    wanted = model_path / model_type / name
    for candidate in (wanted, model_path / model_type / gender / "model.npz", model_path / name):
        if candidate.is_file():
            return candidate
    pkl = next((c for c in (wanted.with_suffix(".pkl"), (model_path / name).with_suffix(".pkl")) if c.is_file()), None)
    note = f" ({pkl} is there: a pickle, which retargetkit does not load; use the .npz model)" if pkl else ""
    raise BodyModelError(f"the {NAMES[model_type]} body model {wanted} is missing{note}; the body models cannot "
                         f"be shipped: download them from {WHERE[model_type]} and set model_path to their folder")


@dataclass(frozen=True)
class BodyModel:
    """The arrays of one body-model file that the rest joints need."""

    path: Path
    v_template: np.ndarray     # (V, 3)
    shapedirs: np.ndarray      # (V, 3, S)
    J_regressor: np.ndarray    # (J, V)
    parents: tuple[int, ...]   # kintree_table[0], the root -1

    @classmethod
    def load(cls, path: Path) -> "BodyModel":
        try:
            data = np.load(path, allow_pickle=False)
        except (ValueError, OSError, zipfile.BadZipFile) as e:
            raise BodyModelError(f"{path}: not a readable body-model .npz ({str(e).splitlines()[0][:120]})") from None
        arrays = {}
        with data:
            for k in KEYS:
                if k not in data.files:
                    raise BodyModelError(f"{path}: no {k!r} array; expected a SMPL-H / SMPL-X body model .npz")
                try:
                    arrays[k] = np.asarray(data[k], dtype=np.float64)
                except (ValueError, TypeError):
                    raise BodyModelError(f"{path} (array {k!r}): a pickled object; expected numbers") from None
        v, sd, jr, kt = (arrays[k] for k in KEYS)
        if v.ndim != 2 or v.shape[1] != 3 or sd.ndim != 3 or sd.shape[:2] != v.shape or jr.ndim != 2 \
                or jr.shape[1] != len(v) or kt.ndim != 2 or kt.shape != (2, len(jr)):
            raise BodyModelError(f"{path}: array shapes v_template {v.shape}, shapedirs {sd.shape}, J_regressor "
                                 f"{jr.shape}, kintree_table {kt.shape} do not fit one another")
        parents = tuple(-1 if j == 0 else int(p) for j, p in enumerate(kt[0]))
        return cls(path, v, sd, jr, parents)

    def n_betas(self, given: int) -> int:
        """How many of ``given`` betas the smplx package uses with this model."""
        return min(given, 10 if self.shapedirs.shape[-1] < SHAPE_SPACE_DIM else SHAPE_SPACE_DIM)

    def rest_joints(self, betas: np.ndarray) -> np.ndarray:
        """``(J, 3)`` rest-pose joints of the subject (``smplx.lbs.blend_shapes`` and ``vertices2joints``)."""
        import torch
        from smplx.lbs import blend_shapes, vertices2joints

        n = self.n_betas(len(betas))
        b = torch.as_tensor(np.asarray(betas[:n], dtype=np.float64))[None]
        dirs = torch.as_tensor(self.shapedirs[:, :, :n])
        v = torch.as_tensor(self.v_template)[None] + blend_shapes(b, dirs)
        return vertices2joints(torch.as_tensor(self.J_regressor), v)[0].numpy()
