"""Inference-only fast path of the streaming step: one new frame in, the latest frame's joint angles out.

Same mathematics as the reference path of :class:`~retargetkit_gan.retargeter.GANRetargeter`
(``HumanUpperBody.convert`` + ``Domain.features`` per frame, ``GANSetup.human_to_robot``
on the 64-frame window, ``Kinematics.quats``, ``JointMap.angles``), rearranged so
that a step costs about half a millisecond on one CPU thread (warm caches; the
reference path about 5 ms):

* :class:`FrameFeatures`: the human features of one frame without a whole-skeleton
  FK: each upper-body joint's new local rotation is ``C_parent * rel * C_j^-1``
  with ``rel`` the product of the source local rotations on its chain (a
  constant 4x4 matrix per joint), all joints at once.
* :class:`StreamNet`: human encoder + robot decoder with everything constant
  precomputed from the loaded weights: masked weights, the static encoder's
  output (constant per skeleton) added to the biases, the encoder's mean pooling
  folded into its convolutions, the decoder's unpooling (a copy) folded into
  its convolutions. Every layer is one gather (or one small matmul) plus one
  ``addmm`` on time-major data. The kernels are non-causal, so only the
  decoder frames inside the last output frame's receptive field are computed
  (per layer, from the last: 1, 5 and 7 of 64, 32 and 16 frames for the
  shipped 3-level, kernel-15 model); the decoder's upsampling (linear,
  ``align_corners=False``) and reflect padding become a constant matrix
  applied to the previous layer's needed frames (for the last layer, one
  output frame, folded into its weight). The encoder runs in full (the
  decoder's first layer reads every latent frame). What is left is about
  4 MB of float32 weights and 9 M multiply-adds per step (the reference: 46 M).
  Input normalisation and output denormalisation stay explicit (the smallest
  feature std is 4e-4: folding them into the weights would cost float32
  precision).
* :class:`FrameAngles`: ``JointMap.angles`` for one frame, vectorised over joints.

Weights are snapshotted at construction (:meth:`StreamNet.rebuild` after
changing them). ``tests/test_gan_stream.py`` checks the streamed angles against the
reference path (within 1e-4 rad; ~1e-6 on the trained checkpoint).
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

from retargetkit.errors import ProfileError

TWO_PI = 2.0 * math.pi
_EPS = 1e-12  # as retargetkit.kinematics.rotations.normalize


# -- quaternions (numpy, (N, 4), w first) -------------------------------------------------
def _left(q: np.ndarray) -> np.ndarray:
    """4x4 matrix of ``x -> q * x``."""
    w, x, y, z = q
    return np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])


def _right(q: np.ndarray) -> np.ndarray:
    """4x4 matrix of ``x -> x * q``."""
    w, x, y, z = q
    return np.array([[w, -x, -y, -z], [x, w, z, -y], [y, -z, w, x], [z, y, -x, w]])


# one quaternion / vector as plain floats (numpy's per-call overhead dominates at this size)
def _qmul1(a, b) -> tuple[float, float, float, float]:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def _cross1(a, b) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _rotate1(q, v) -> tuple[float, float, float]:
    """``rotations.rotate`` for one quaternion and vector."""
    w, u = q[0], q[1:]
    t = _cross1(u, v)
    t = (2.0 * t[0], 2.0 * t[1], 2.0 * t[2])
    c = _cross1(u, t)
    return (v[0] + w * t[0] + c[0], v[1] + w * t[1] + c[1], v[2] + w * t[2] + c[2])


# -- human features of one frame -----------------------------------------------------
class FrameFeatures:
    """``(slots * 4,)`` float64 human features of the last frame of a motion of ``source``.

    Equals ``dom.features(make_continuous(upper.convert(motion[-1:]).rotations), root)``
    as computed by the retargeter's reference path (one frame: the root channels
    are ``(0, pelvis height, 0)``, the horizontal part being relative to the frame itself).
    """

    def __init__(self, upper, dom, source):
        self.upper = upper
        self.dom = dom
        self.source = source
        self.parents = tuple(source.parents)
        si = upper.source_index
        if source.n_joints <= max(si):
            raise ProfileError("motion does not have the joints this human skeleton was built from")
        src = [s for s in si if s >= 0]
        C = np.asarray(upper.rest_rotations, dtype=np.float64)
        C_of = {s: C[k] for k, s in enumerate(src)}
        conj = np.array([1.0, -1.0, -1.0, -1.0])
        up_par = upper.skeleton.parents
        J = len(si)
        chains, mats = [], np.zeros((J, 4, 4))
        self.tips = np.array([j for j, s in enumerate(si) if s < 0], dtype=np.intp)
        for j, s in enumerate(si):
            if s < 0:
                chains.append([])
                continue
            if up_par[j] < 0:
                chain = source.chain(self._root_of(s), s)
                mats[j] = _right(C_of[s] * conj)
            else:
                sp = si[up_par[j]]
                chain = source.chain(sp, s)[1:]
                mats[j] = _left(C_of[sp]) @ _right(C_of[s] * conj)
            chains.append(chain)
        # rel = product of the chain's local rotations: one gather, plus a product for longer chains
        # (the root's: source root -> pelvis)
        self.first = np.array([c[0] if c else 0 for c in chains], dtype=np.intp)
        self.long = [(j, c) for j, c in enumerate(chains) if len(c) > 1]
        self.mats = mats
        self.root_chain = source.chain(self._root_of(si[0]), si[0])  # source root -> pelvis (positions)
        self.up = tuple(float(v) for v in upper.up)
        self.forward = tuple(float(v) for v in upper.forward)
        self.left = _cross1(self.up, self.forward)
        self.edge_parents = np.array([a for a, _ in dom.edges], dtype=np.intp)
        self.n_slots = dom.n_slots
        self.window_root = dom.root_mode == "window"
        self.scale = dom.skeleton.scale_to_m

    def _root_of(self, s: int) -> int:
        while self.parents[s] >= 0:
            s = self.parents[s]
        return s

    def fits(self, skeleton) -> bool:
        return skeleton is self.source or tuple(skeleton.parents) == self.parents

    def __call__(self, motion) -> np.ndarray:
        r = np.asarray(motion.rotations[-1], dtype=np.float64)
        acc = r[self.first]
        for j, chain in self.long:
            q = tuple(r[chain[0]].tolist())
            for c in chain[1:]:
                q = _qmul1(q, r[c].tolist())
            acc[j] = q
        out = np.einsum("jab,jb->ja", self.mats, acc)
        out[self.tips] = (1.0, 0.0, 0.0, 0.0)
        # heading removal (the root's yaw about up)
        o0 = tuple(out[0].tolist())
        f = _rotate1(o0, self.forward)
        dot = lambda a, b: a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
        h = -0.5 * math.atan2(dot(f, self.left), dot(f, self.forward))
        sh, up = math.sin(h), self.up
        out[0] = _qmul1((math.cos(h), sh * up[0], sh * up[1], sh * up[2]), o0)
        n = np.sqrt(np.einsum("ja,ja->j", out, out))[:, None]
        good = n > _EPS
        out = np.where(good, out / np.maximum(n, _EPS), 0.0)
        out[:, 0] = np.where(good[:, 0], out[:, 0], 1.0)
        feat = np.zeros((self.n_slots, 4))
        feat[: len(self.edge_parents)] = out[self.edge_parents]
        if self.window_root:
            feat[-1, :3] = np.array([0.0, self._pelvis(motion)[1], 0.0]) * self.scale
        return feat.reshape(-1)

    def _pelvis(self, motion) -> np.ndarray:
        r = motion.rotations[-1]
        jt = motion.joint_translations
        t = motion.skeleton.offsets if jt is None else jt[-1]
        c0 = self.root_chain[0]
        p = tuple(float(v) for v in motion.root_translation[-1])
        R = tuple(float(v) for v in r[c0])
        for c in self.root_chain[1:]:
            d = _rotate1(R, [float(v) for v in t[c]])
            p = (p[0] + d[0], p[1] + d[1], p[2] + d[2])
            R = _qmul1(R, [float(v) for v in r[c]])
        return np.array(p)


# -- network --------------------------------------------------------------------------
def _pad_index(T: int, p: int) -> np.ndarray:
    """Source frame of each of the ``T + 2p`` padded frames (``SkeletonConv``: reflect if ``T > p``, else replicate)."""
    i = np.arange(-p, T + p)
    if T > p:
        i = np.abs(i)
        return np.where(i > T - 1, 2 * (T - 1) - i, i)
    return np.clip(i, 0, T - 1)


def _upsample_matrix(T: int) -> np.ndarray:
    """``(2T, T)``: ``F.interpolate(scale_factor=2, mode='linear', align_corners=False)`` as a matrix."""
    U = np.zeros((2 * T, T))
    for i in range(2 * T):
        src = max((i + 0.5) * 0.5 - 0.5, 0.0)
        i0 = int(src)
        i1 = i0 + 1 if i0 < T - 1 else i0
        l1 = src - i0
        U[i, i0] += 1.0 - l1
        U[i, i1] += l1
    return U


def _dense(conv) -> torch.Tensor:
    """The masked weight, float64 on the CPU."""
    return (conv.weight * conv.mask).detach().cpu().double()


def _conv_bias(conv, static) -> torch.Tensor:
    """Bias plus the constant static term (computed as ``SkeletonConv.forward`` does), float64 on the CPU."""
    b = torch.zeros(conv.weight.shape[0], dtype=torch.float64)
    if conv.bias is not None:
        b = b + conv.bias.detach().cpu().double()
    if conv.static is not None and static is not None:
        b = b + (conv.static(static)[0] * conv.static_scale).detach().cpu().double()
    return b


def _time_major(W: torch.Tensor) -> torch.Tensor:
    """``(C_out, C_in, k)`` -> ``(k * C_in, C_out)`` for rows gathered as ``(frame, tap, channel)``."""
    co, ci, k = W.shape
    return W.permute(2, 1, 0).reshape(k * ci, co)


class StreamNet:
    """The latest frame of ``setup.human_to_robot`` for one raw window, as robot edge quaternions.

    ``__call__(window)``: ``(T, C_h)`` float64 raw human features (the ring
    buffer, oldest first) -> ``(E_r, 4)`` float64 unit quaternions of the last frame,
    equal to ``kin['r'].quats(denormalise(human_to_robot(normalise(window_root(window_signs(window))))))``
    at the last frame.
    """

    def __init__(self, setup, window: int | None = None):
        self.setup = setup
        self.window = int(window or setup.cfg.window)
        self.rebuild()

    @torch.no_grad()
    def rebuild(self) -> None:
        """(Re)derive every constant from the setup's current weights and statistics."""
        s = self.setup
        dev = s.device
        f32 = lambda a: torch.as_tensor(a, dtype=torch.float32).to(dev).contiguous()
        G = s.G
        st_h, st_r = s.statics("h", 1), s.statics("r", 1)  # the static encoders' outputs (constant)
        self.n_slots_h = s.dom_h.n_slots
        self.n_slots_r = s.dom_r.n_slots
        self.E_r = s.kin["r"].E
        mean_h, std_h = s.stats["h"]
        mean_r, std_r = s.stats["r"]
        # normalisation in numpy float32 (the same IEEE float32 operations as GANSetup.normalise /
        # denormalise; a few numpy calls cost less than the torch calls on tensors this small)
        np32 = lambda t: t.detach().cpu().numpy().astype(np.float32)
        self.mean_h, self.std_h = np32(mean_h), np32(std_h)
        self.mean_r, self.std_r = np32(mean_r), np32(std_r)
        self.device = dev
        self.root_window = s.cfg.root == "window"

        # encoder: conv (stride 2) -> + static -> pool -> LeakyReLU; the pool (a mean) folded into the conv
        self.enc: list[tuple[torch.Tensor, int, torch.Tensor, torch.Tensor]] = []
        T = self.window
        for l, (conv, pool) in enumerate(zip(G.human.encoder.convs, G.human.encoder.pools)):
            P = torch.kron(pool.matrix.detach().double().cpu(), torch.eye(pool.channels, dtype=torch.float64))
            W = torch.einsum("po,oik->pik", P, _dense(conv))
            b = P @ _conv_bias(conv, st_h[l])
            k, stride, p = conv.kernel, conv.stride, conv.padding
            T_out = (T + 2 * p - k) // stride + 1
            idx = _pad_index(T, p)[(np.arange(T_out)[:, None] * stride + np.arange(k)[None]).reshape(-1)]
            self.enc.append((torch.as_tensor(idx, device=dev), T_out, f32(_time_major(W)), f32(b)))
            T = T_out
        T_z = T

        # decoder: upsample x2 -> unpool -> conv -> + static (-> LeakyReLU); only the frames the
        # last output frame depends on, found from the last layer back
        layers = list(zip(G.robot.decoder.unpools, G.robot.decoder.convs))
        n_layers = len(layers)
        plan = []
        need = np.array([T_z * 2 ** n_layers - 1])  # output frames needed of layer k
        for k in reversed(range(n_layers)):
            conv = layers[k][1]
            T_up = T_z * 2 ** (k + 1)
            rows = _pad_index(T_up, conv.padding)[(need[:, None] + np.arange(conv.kernel)[None]).reshape(-1)]
            U = _upsample_matrix(T_up // 2)[rows]  # (len(need) * kernel, T_up / 2)
            low = np.arange(T_z) if k == 0 else np.nonzero(np.abs(U).sum(0) > 0)[0]
            plan.append((k, need, U[:, low]))
            need = low
        self.dec: list[tuple[torch.Tensor, int, torch.Tensor, torch.Tensor, bool]] = []
        for k, out, U in reversed(plan):
            unpool, conv = layers[k]
            # unpool copies pooled slot j to its members i: fold it into the conv as a sum over members
            index = unpool.index.detach().cpu()
            onehot = torch.zeros(len(index), int(index.max()) + 1, dtype=torch.float64)
            onehot[torch.arange(len(index)), index] = 1.0
            Uc = torch.kron(onehot, torch.eye(unpool.channels, dtype=torch.float64))
            W = _time_major(torch.einsum("oik,ij->ojk", _dense(conv), Uc))  # (kernel * C, C_out)
            b = _conv_bias(conv, st_r[n_layers - 1 - k])
            if len(out) == 1:
                # one output frame (the last layer): fold the upsampling + padding matrix into the
                # weight, y = sum_t W_t sum_j U[t, j] x[j] = sum_j (sum_t U[t, j] W_t) x[j]
                Ut = torch.as_tensor(U, dtype=torch.float64)
                W = torch.einsum("tj,tco->jco", Ut, W.view(conv.kernel, -1, W.shape[1])).reshape(-1, W.shape[1])
                self.dec.append((None, 1, f32(W), f32(b), k < n_layers - 1))
            else:
                self.dec.append((f32(U), len(out), f32(W), f32(b), k < n_layers - 1))
        self.dec_frames = [d[1] for d in self.dec]

    def __call__(self, window: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return self._run(window)

    def _run(self, window: np.ndarray) -> np.ndarray:
        n = self.n_slots_h
        x = window.astype(np.float32)
        # window_signs: each edge slot flipped so that the window's first frame has w >= 0
        flip = np.nonzero(window[0, 0:4 * (n - 1):4] < 0)[0]
        if len(flip):
            v = x.reshape(len(x), n, 4)
            v[:, flip] = -v[:, flip]
        if self.root_window:  # train.window_root: horizontal root relative to the first frame
            g = 4 * (n - 1)
            x[:, g:g + 3] -= x[:1, g:g + 3] * np.array([1.0, 0.0, 1.0], dtype=np.float32)
        x -= self.mean_h
        x /= self.std_h
        x = torch.from_numpy(x)
        if self.device.type != "cpu":
            x = x.to(self.device)
        for idx, T_out, W, b in self.enc:
            x = F.leaky_relu_(torch.addmm(b, x.index_select(0, idx).view(T_out, -1), W), 0.2)
        for U, T_out, W, b, act in self.dec:
            x = torch.addmm(b, (x if U is None else torch.mm(U, x)).view(T_out, -1), W)
            if act:
                x = F.leaky_relu_(x, 0.2)
        y = x[-1].cpu().numpy() * self.std_r + self.mean_r  # denormalise (float32)
        v = y.reshape(self.n_slots_r, 4)[: self.E_r]
        q = v / np.maximum(np.sqrt(np.einsum("ea,ea->e", v, v)), np.float32(1e-8))[:, None]  # Kinematics.quats
        return q.astype(np.float64)


# -- joint angles of one frame --------------------------------------------------------
class FrameAngles:
    """``JointMap.angles`` for one frame ``(E, 4)``: ``(n,)`` unwrapped, clamped values and the beyond-limit count."""

    KS = np.array([-2, -1, 0, 1, 2])

    def __init__(self, jmap, n_edges: int):
        self.jmap = jmap
        L = max(1, max((len(ks) for ks in jmap.joint_edges), default=1))
        pad = n_edges  # an appended zero quaternion: adds nothing in the branch average
        self.edges = np.array([list(ks) + [pad] * (L - len(ks)) for ks in jmap.joint_edges], dtype=np.intp)
        self.has = np.array([bool(ks) for ks in jmap.joint_edges])
        self.shift = (self.KS * TWO_PI)[:, None]

    def raw(self, quats: np.ndarray, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(n,)`` raw values (``JointMap.raw_angles``), validity and ``hypot(w, v.a)`` (the twist's
        conditioning: a quaternion error ``d`` moves the angle by about ``2 d / hypot``)."""
        jm = self.jmap
        qa = np.concatenate([np.asarray(quats, dtype=np.float64), np.zeros((1, 4))])
        qq = qa[self.edges[:, 0]]
        for m in range(1, self.edges.shape[1]):
            o = qa[self.edges[:, m]]
            s = np.sign(np.sum(o * qq, -1, keepdims=True))
            qq = qq + np.where(s == 0, 1.0, s) * o
        w = qq[:, 0]
        p = np.einsum("ja,ja->j", qq[:, 1:], jm.axes)
        flip = w < 0
        w, p = np.where(flip, -w, w), np.where(flip, -p, p)
        q = np.where(self.has, jm.q0 + jm.signs * (2.0 * np.arctan2(p, w)), jm.home)
        h = np.hypot(w, p)
        ok = self.has & (h >= eps)
        return q, ok, h

    def __call__(self, quats: np.ndarray, prev: np.ndarray | None) -> tuple[np.ndarray, int]:
        jm = self.jmap
        raw, ok, _ = self.raw(quats)
        r = raw if prev is None else np.where(ok, raw, prev)
        ref = jm.home if prev is None else prev
        c = r[None] + self.shift
        cost = (np.maximum(jm.lo - c, 0) + np.maximum(c - jm.hi, 0)) * 1e3 + np.abs(c - ref)
        u = c[np.argmin(cost, 0), np.arange(c.shape[1])]
        beyond = int(np.sum((u < jm.lo - 1e-9) | (u > jm.hi + 1e-9)))
        return np.clip(u, jm.lo, jm.hi), beyond
