"""The camera of the video and the contact sheet: fixed for a fixed base, following a floating base.

A floating base's horizontal path is smoothed (:func:`smooth_path`: a Gaussian of 0.5 s, so that
the camera does not sway with each step, and without lag at the clip's ends) and the
camera is carried along it: a free camera's ``lookat`` moves with the smoothed path, its
distance, azimuth and elevation stay those of the first frame; a model's ``front`` camera that
is fixed in the world is moved by the same amount (one on a robot body, or tracking one, moves
by itself and is left as it is), and so are the lights fixed in the world. The height does not
follow (no bobbing).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

#: the smoothing of the followed path (s): the Gaussian's standard deviation
FOLLOW_SIGMA_S = 0.5
#: the free camera's azimuth (deg) for a robot facing +x: in front of it, a little to its right
AZIMUTH_DEG = 160.0
ELEVATION_DEG = -12.0


def smooth_path(times: np.ndarray, values: np.ndarray, at: np.ndarray, sigma: float = FOLLOW_SIGMA_S,
                chunk: int = 256) -> np.ndarray:
    """``values (N, D)`` sampled at ``times (N,)``, smoothed and evaluated at ``at (M,)``: the Gaussian-weighted
    mean (standard deviation ``sigma`` s) of the samples, the path continued past each end by its
    point reflection there (``2 v(end) - v(end -+ tau)``). The reflection keeps a steady walk exact up
    to the clip's ends (a plain moving average lags there) and does not overshoot: at an end the
    value is about that end's (exactly, for a clip longer than a few ``sigma``)."""
    times = np.asarray(times, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64).reshape(len(times), -1)
    at = np.asarray(at, dtype=np.float64).reshape(-1)
    if len(times) == 1 or sigma <= 0:
        return np.column_stack([np.interp(at, times, values[:, k]) for k in range(values.shape[1])])
    t0, t1 = times[0], times[-1]
    tt = np.concatenate([2 * t0 - times[:0:-1], times, 2 * t1 - times[-2::-1]])
    vv = np.concatenate([2 * values[0] - values[:0:-1], values, 2 * values[-1] - values[-2::-1]])
    at = np.clip(at, t0, t1)
    out = np.empty((len(at), values.shape[1]))
    for a in range(0, len(at), chunk):
        w = np.exp(-0.5 * ((tt[None, :] - at[a:a + chunk, None]) / sigma) ** 2)   # (m, 3N - 2)
        out[a:a + chunk] = (w @ vv) / w.sum(axis=1, keepdims=True)
    return out


class Follow:
    """The camera's shift ``(3,)`` at a time: the smoothed horizontal travel of a floating base since
    the clip's start (``times``, ``points (N, 3)``: the base's positions); zero for a fixed base."""

    def __init__(self, times: np.ndarray | None = None, points: np.ndarray | None = None,
                 sigma: float = FOLLOW_SIGMA_S):
        self.times = None if times is None else np.asarray(times, dtype=np.float64)
        self.xy = None if points is None else np.asarray(points, dtype=np.float64)[:, :2]
        self.sigma = sigma
        self._start = None if self.times is None else smooth_path(self.times, self.xy, self.times[:1], sigma)[0]

    @property
    def active(self) -> bool:
        return self.times is not None

    def shift(self, t: float) -> np.ndarray:
        if self.times is None:
            return np.zeros(3)
        xy = smooth_path(self.times, self.xy, np.array([t]), self.sigma)[0] - self._start
        return np.array([xy[0], xy[1], 0.0])

    def shifts(self, times: np.ndarray) -> np.ndarray:
        """``(len(times), 3)``: :meth:`shift` at each time."""
        times = np.asarray(times, dtype=np.float64)
        if self.times is None:
            return np.zeros((len(times), 3))
        xy = smooth_path(self.times, self.xy, times, self.sigma) - self._start
        return np.column_stack([xy, np.zeros(len(times))])


def free_camera(model, lookat: np.ndarray, extent: float, heading: float = 0.0) -> mujoco.MjvCamera:
    """A free camera in front of a robot facing ``heading`` (rad about z; 0: +x), looking at ``lookat``."""
    cam = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(model, cam)
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = lookat
    cam.distance = max(1.0, 2.2 * extent)
    cam.azimuth = AZIMUTH_DEG + math.degrees(heading)
    cam.elevation = ELEVATION_DEG
    return cam


class ViewCamera:
    """What the frames are seen through: a model camera (its id) or a free camera, following ``follow``.

    :meth:`at` gives the camera for time ``t`` (a model camera fixed in the world is moved by the
    follow shift, and so are the lights fixed in the world, so that the robot walks under the
    lighting it started in: :meth:`restore` puts them back); ``lookat`` is the free camera's point
    of view at the last :meth:`at` (None for a model camera), ``shift`` the follow shift applied.
    """

    def __init__(self, model, camera, follow: Follow | None = None):
        self.model = model
        self.camera = camera
        self.follow = follow or Follow()
        self.shift = np.zeros(3)
        fixed = int(mujoco.mjtCamLight.mjCAMLIGHT_FIXED)
        self._lights = np.array([i for i in range(model.nlight) if int(model.light_bodyid[i]) == 0
                                 and int(model.light_mode[i]) == fixed], dtype=int) if self.follow.active else \
            np.zeros(0, dtype=int)
        self._light_pos = np.array(model.light_pos[self._lights], dtype=np.float64)
        if isinstance(camera, mujoco.MjvCamera):
            self._base = np.array(camera.lookat, dtype=np.float64)
            self._moves = self.follow.active
        else:
            self._base = np.array(model.cam_pos[camera], dtype=np.float64)
            fixed = int(model.cam_mode[camera]) == int(mujoco.mjtCamLight.mjCAMLIGHT_FIXED)
            self._moves = self.follow.active and fixed and int(model.cam_bodyid[camera]) == 0

    @property
    def lookat(self) -> np.ndarray | None:
        if isinstance(self.camera, mujoco.MjvCamera):
            return np.array(self.camera.lookat, dtype=np.float64)
        return None

    def at(self, t: float, shift: np.ndarray | None = None):
        """The camera for time ``t`` (``shift``: the follow shift, when already computed). A moved model
        camera takes effect at the next ``mj_camlight``."""
        if self._moves:
            self.shift = self.follow.shift(t) if shift is None else np.asarray(shift, dtype=np.float64)
            if isinstance(self.camera, mujoco.MjvCamera):
                self.camera.lookat[:] = self._base + self.shift
            else:
                self.model.cam_pos[self.camera] = self._base + self.shift
        if len(self._lights):
            if not self._moves:
                self.shift = self.follow.shift(t) if shift is None else np.asarray(shift, dtype=np.float64)
            self.model.light_pos[self._lights] = self._light_pos + self.shift
        return self.camera

    def restore(self) -> None:
        if self._moves and not isinstance(self.camera, mujoco.MjvCamera):
            self.model.cam_pos[self.camera] = self._base
        if len(self._lights):
            self.model.light_pos[self._lights] = self._light_pos
