"""The paper's losses (Yagi et al., eq. 1-6) plus the limb-relative end-effector term.

Every term is a mean over its elements (as torch's ``MSELoss``/``L1Loss``);
the YAML weights are the final multipliers, with none of SAN's hidden
factors. Positions are metres, root at the origin.

=========  ======================================================================
rec1       MSE of normalised features, x_hh vs x_h and x_rr vs x_r
rec2       MSE of FK positions / height, same pairs (height: root->head chain)
rec3       MSE of (f_r(x_rr) - f(x_rr)) / height, robot only (``rec3_on_retargeted``
           adds x_hr)
ltc        L1 of E_r(x_hr) vs E_h(x_h) and E_h(x_rh) vs E_r(x_r)
adv        LSGAN: MSE of D_r(x_hr) to 1 and D_h(x_rh) to 1 (D: 0.5 (real-1)^2 + 0.5 fake^2)
ee         MSE of end-effector velocities, x_hr vs x_h and x_rh vs x_r; ``ee_velocity``
           ``per_frame`` (displacement per frame) or ``per_second`` (/ dt, the
           paper's literal form); ``ee_normalise`` ``chain`` (each end effector
           by its own limb length) or ``height`` (one height per domain)
limb       MSE of each end effector relative to its limb base, divided by the limb
           length, x_hr vs x_h and x_rh vs x_r (the feasibility probe's "Run B" term)
cycle      MSE of FK positions / height, h -> r -> h vs h, with the robot motion made
           executable in between (twist angles clamped to the limits): the cycle
           reconstruction the paper evaluates, trained directly (not in the paper)
limits     mean squared excess (rad) of the twist angles of x_hr and x_rr beyond the
           joint ranges (not in the paper: keeps the retargeted motion executable)
orient     hand orientation: ``1 - <q_r, q_h>^2`` between each robot hand's rotation from its
           T-pose and the human hand's from the profile's T-pose (:class:`.hands.TorchHands`),
           the executable x_hr vs x_h and x_r vs x_rh (not in the paper: the IK's orientation
           task, the paper's named limit)
root       the whole body's root motion (``model.root: velocity``): MSE of each domain's pelvis
           velocity / its leg length and its turn rate, x_hr vs x_h and x_rh vs x_r (a gait
           keeps its stride per leg length; not in the paper)
collision  self-collision of the executable x_hr: squared shortfall (m) of every near geom
           pair's distance below 1 cm, summed over pairs, per frame (every 4th frame of each
           window; :mod:`.collision`, MuJoCo distances through pytorch-kinematics FK; not in
           the paper)
=========  ======================================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from retargetkit.config import Config

PAPER_WEIGHTS = {"rec1": 5.0, "rec2": 2000.0, "rec3": 1000.0, "ltc": 5.0, "adv": 3.5, "ee": 225.0}


@dataclass
class LossConfig(Config):
    """``loss:`` the weight of every term (the table above) and the end-effector velocity form."""

    rec1: float = 5.0
    rec2: float = 2000.0
    rec3: float = 1000.0
    ltc: float = 5.0
    adv: float = 3.5
    ee: float = 225.0
    limb: float = 200.0
    limits: float = 0.0
    cycle: float = 0.0
    collision: float = 0.0
    orient: float = 0.0
    root: float = 0.0
    ee_velocity: str = "per_frame"
    ee_normalise: str = "chain"
    rec3_on_retargeted: bool = False

    def weight_terms(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in ("rec1", "rec2", "rec3", "ltc", "adv", "ee", "limb", "limits", "cycle",
                                              "collision", "orient", "root")}


class EndEffectorTable:
    """Index tensors of a domain's end effectors, bases and lengths."""

    def __init__(self, domain, device):
        self.joint = torch.tensor([e.joint for e in domain.end_effectors], device=device)
        self.base = torch.tensor([e.base for e in domain.end_effectors], device=device)
        self.length = torch.tensor([e.length for e in domain.end_effectors], device=device, dtype=torch.float32)
        self.height = float(domain.height)

    def limb_relative(self, pos):
        """``(B, T, 3 ee, 3)`` end effector minus limb base, / limb length."""
        return (pos[:, :, self.joint] - pos[:, :, self.base]) / self.length[:, None]

    def velocity(self, pos, cfg: LossConfig, fps: float):
        p = pos[:, :, self.joint]
        v = p[:, 1:] - p[:, :-1]
        if cfg.ee_velocity == "per_second":
            v = v * fps
        if cfg.ee_normalise == "chain":
            return v / self.length[:, None]
        return v / self.height


def lsgan(pred, target: float):
    return F.mse_loss(pred, torch.full_like(pred, target))


def root_motion(ch_a, leg_a: float, ch_b, leg_b: float):
    """The ``root`` term between two domains' root channels ``(B, T, 4)`` (:mod:`.root`): velocities per leg
    length, turn rates as they are."""
    scale_a = ch_a.new_tensor([1.0 / leg_a] * 3 + [1.0])
    scale_b = ch_b.new_tensor([1.0 / leg_b] * 3 + [1.0])
    return F.mse_loss(ch_a * scale_a, ch_b * scale_b)


def generator_losses(cfg: LossConfig, x, out, pos, ee, d_scores, fps: float, limit_excess=None,
                     collision=None, orient=None, root=None) -> dict[str, torch.Tensor]:
    """Every weighted G term and the total.

    ``x``: normalised inputs ``{"h", "r"}``; ``out``: the generators' outputs;
    ``pos``: FK positions ``{"h", "r", "hh", "rr", "hr", "rh", "rr_proj", "hr_proj", "hrh"}``;
    ``ee``: :class:`EndEffectorTable` per domain ``{"h", "r"}``; ``d_scores``:
    discriminator outputs on the fakes ``{"hr", "rh"}``.
    """
    H = {"h": ee["h"].height, "r": ee["r"].height}
    t: dict[str, torch.Tensor] = {}
    t["rec1"] = F.mse_loss(out["hh"], x["h"]) + F.mse_loss(out["rr"], x["r"])
    t["rec2"] = F.mse_loss(pos["hh"] / H["h"], pos["h"] / H["h"]) + F.mse_loss(pos["rr"] / H["r"], pos["r"] / H["r"])
    rec3 = F.mse_loss(pos["rr_proj"] / H["r"], pos["rr"] / H["r"])
    if cfg.rec3_on_retargeted and "hr_proj" in pos:
        rec3 = rec3 + F.mse_loss(pos["hr_proj"] / H["r"], pos["hr"] / H["r"])
    t["rec3"] = rec3
    t["ltc"] = F.l1_loss(out["z_hr"], out["z_h"]) + F.l1_loss(out["z_rh"], out["z_r"])
    t["adv"] = lsgan(d_scores["hr"], 1.0) + lsgan(d_scores["rh"], 1.0)
    t["ee"] = (F.mse_loss(ee["r"].velocity(pos["hr"], cfg, fps), ee["h"].velocity(pos["h"], cfg, fps))
               + F.mse_loss(ee["h"].velocity(pos["rh"], cfg, fps), ee["r"].velocity(pos["r"], cfg, fps)))
    if cfg.limb > 0:
        t["limb"] = (F.mse_loss(ee["r"].limb_relative(pos["hr"]), ee["h"].limb_relative(pos["h"]))
                     + F.mse_loss(ee["h"].limb_relative(pos["rh"]), ee["r"].limb_relative(pos["r"])))
    else:
        t["limb"] = torch.zeros((), device=t["rec1"].device)
    if cfg.cycle > 0 and "hrh" in pos:
        t["cycle"] = F.mse_loss(pos["hrh"] / H["h"], pos["h"] / H["h"])
    else:
        t["cycle"] = torch.zeros((), device=t["rec1"].device)
    t["limits"] = limit_excess if limit_excess is not None else torch.zeros((), device=t["rec1"].device)
    t["collision"] = collision if collision is not None else torch.zeros((), device=t["rec1"].device)
    t["orient"] = orient if orient is not None else torch.zeros((), device=t["rec1"].device)
    t["root"] = root if root is not None else torch.zeros((), device=t["rec1"].device)
    w = cfg.weight_terms()
    t["total"] = sum(w[k] * t[k] for k in w)
    return t


def discriminator_loss(real, fake):
    return 0.5 * (lsgan(real, 1.0) + lsgan(fake, 0.0))
