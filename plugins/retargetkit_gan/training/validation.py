"""Validation on held-out clips (``val.csv``).

``cycle_mm``: the cycle error h -> r -> h in mm at the human's scale (mean over
the human's real non-root joints, root at the origin) with the robot motion made
feasible in between (twist angles, clamped to the limits); ``cycle_raw_mm`` the
same without; ``ae_mm`` the human autoencoding error; ``limb_cm`` the
limb-relative end-effector disagreement between the human and its robot motion
(cm at the human's scale); ``beyond`` the fraction of joint-frames beyond the
limits before clamping. Means over the clips' real frames.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

from ..model import GANSetup

METRICS = ("cycle_mm", "cycle_raw_mm", "ae_mm", "limb_cm", "beyond")


@torch.no_grad()
def validation_errors(setup: GANSetup, clips: Sequence[np.ndarray], net: torch.nn.Module) -> dict[str, float]:
    """:data:`METRICS` of raw human feature clips ``(T, C)``; ``net`` (G, possibly wrapped) is in eval
    mode meanwhile."""
    s = setup
    net.eval()
    x, mask = s.clip_windows(list(clips))
    real = torch.tensor([j for j in s.dom_h.real_joints if j != 0], device=s.device)
    to_mm = 1000.0
    tot = {k: 0.0 for k in METRICS}
    nfr = 0.0
    for b in range(0, x.shape[0], 64):
        xb, mb = x[b:b + 64], mask[b:b + 64]
        p_h = s.positions("h", xb)
        xhr = s.human_to_robot(xb)
        xhr_f, _, beyond = s.feasible_robot(xhr)
        p_hrh = s.positions("h", s.robot_to_human(xhr_f))
        p_hrh_raw = s.positions("h", s.robot_to_human(xhr))
        B = xb.shape[0]
        z = s.G.human.encoder(xb, s.statics("h", B))
        p_hh = s.positions("h", s.G.human.decoder(z, s.statics("h", B)))
        err = lambda p: ((p[:, :, real] - p_h[:, :, real]).norm(dim=-1).mean(-1) * mb).sum()
        tot["cycle_mm"] += float(err(p_hrh)) * to_mm
        tot["cycle_raw_mm"] += float(err(p_hrh_raw)) * to_mm
        tot["ae_mm"] += float(err(p_hh)) * to_mm
        p_hr = s.kin["r"](s.denormalise("r", xhr_f))
        lr_h = s.ee["h"].limb_relative(p_h)
        lr_r = s.ee["r"].limb_relative(p_hr)
        d = (lr_r - lr_h).norm(dim=-1) * s.ee["h"].length  # metres at the human's scale
        tot["limb_cm"] += float((d.mean(-1) * mb).sum()) * 100.0
        tot["beyond"] += float(beyond) * float(mb.sum())
        nfr += float(mb.sum())
    net.train()
    return {k: v / max(nfr, 1.0) for k, v in tot.items()}
