"""Cameras and projection: a pinhole camera per frame that follows the figure smoothly.

World coordinates are metres, Y up (see :class:`~affectmotion.apps.render.clip.Figure`). A
:class:`CameraPath` holds one camera per frame; :meth:`CameraPath.project` maps world points to
pixel coordinates (x right, y down) so tests can check where a joint must appear in an image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from affectmotion.apps.render.clip import Figure
from affectmotion.errors import ConfigError

UP = np.array([0.0, 1.0, 0.0])

#: Named views: (azimuth from the figure's facing direction, elevation), degrees. Azimuth 0 looks
#: at the figure's front; positive azimuths swing the camera towards the figure's left.
VIEWS = {
    "three-quarter": (40.0, 12.0),
    "front": (0.0, 8.0),
    "side": (90.0, 6.0),
    "back": (180.0, 10.0),
}


@dataclass
class CameraPath:
    """Per-frame pinhole cameras: ``eye (F, 3)``, ``basis (F, 3, 3)`` rows right/up/forward.

    ``focal`` is in pixels; ``centre`` is the principal point; ``size`` the image (W, H).
    """

    eye: np.ndarray
    basis: np.ndarray
    focal: float
    centre: tuple[float, float]
    size: tuple[int, int]
    target: np.ndarray | None = None  # (F, 3) point each camera looks at, if known
    near: float = 0.05

    @property
    def n_frames(self) -> int:
        return int(self.eye.shape[0])

    def to_camera(self, points: np.ndarray, frame: int | np.ndarray | None = None) -> np.ndarray:
        """Camera coordinates (right, up, forward) of world ``points``.

        ``points`` is ``(F, N, 3)`` (one set per frame) with ``frame=None``, or ``(N, 3)`` with an
        integer ``frame``.
        """
        points = np.asarray(points, dtype=np.float64)
        if frame is None:
            rel = points - self.eye[:, None, :]
            return np.einsum("fij,fnj->fni", self.basis, rel)
        rel = points - self.eye[frame]
        return rel @ self.basis[frame].T

    def project(
        self, points: np.ndarray, frame: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates ``(..., 2)`` and depth ``(...)`` of world points (see to_camera)."""
        cam = self.to_camera(points, frame)
        depth = cam[..., 2]
        safe = np.maximum(depth, self.near)
        px = self.centre[0] + self.focal * cam[..., 0] / safe
        py = self.centre[1] - self.focal * cam[..., 1] / safe
        return np.stack([px, py], axis=-1), depth

    def horizon_y(self, frame: int = 0) -> float:
        """Image row of the horizon (ground plane at infinity) for a camera with no roll."""
        fwd = self.basis[frame, 2]
        up = self.basis[frame, 1]
        # Direction along the ground straight ahead: forward with its vertical part removed.
        ahead = fwd - fwd[1] * UP
        ahead /= max(np.linalg.norm(ahead), 1e-9)
        y_cam = float(ahead @ up)
        z_cam = float(ahead @ fwd)
        return self.centre[1] - self.focal * y_cam / max(z_cam, 1e-9)


def look_at_basis(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``(F, 3, 3)`` camera bases (rows right, up, forward) looking from ``eye`` to ``target``."""
    fwd = target - eye
    fwd /= np.linalg.norm(fwd, axis=-1, keepdims=True)
    right = np.cross(fwd, UP)
    right /= np.maximum(np.linalg.norm(right, axis=-1, keepdims=True), 1e-9)
    up = np.cross(right, fwd)
    return np.stack([right, up, fwd], axis=1)


def smooth_track(points: np.ndarray, fps: float, seconds: float) -> np.ndarray:
    """Zero-phase Gaussian smoothing of a ``(F, k)`` track with a ``seconds``-long sigma.

    The ends are extended by extrapolating the mean velocity of the last (first) ``sigma``
    frames, so steady motion is kept up to the last frame instead of the smoothed track lagging
    behind the figure there.
    """
    points = np.asarray(points, dtype=np.float64)
    n = points.shape[0]
    sigma = seconds * fps
    if n < 2 or sigma <= 0:
        return points.copy()
    pad = int(np.ceil(4 * sigma)) + 1  # gaussian_filter1d truncates at 4 sigma
    m = max(1, min(n - 1, round(sigma)))
    steps = np.arange(1, pad + 1, dtype=np.float64)[:, None]
    v0 = (points[m] - points[0]) / m
    v1 = (points[-1] - points[-1 - m]) / m
    head = points[0] - steps[::-1] * v0
    tail = points[-1] + steps * v1
    ext = np.concatenate([head, points, tail])
    return gaussian_filter1d(ext, sigma=sigma, axis=0, mode="nearest")[pad : pad + n]


def rotate_y(vec: np.ndarray, degrees: float) -> np.ndarray:
    """Rotate horizontal vector(s) about +Y by ``degrees`` (counter-clockwise seen from above)."""
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    x, z = vec[..., 0], vec[..., 2]
    return np.stack([c * x + s * z, vec[..., 1], -s * x + c * z], axis=-1)


def follow_camera(
    figure: Figure,
    fps: float,
    size: tuple[int, int],
    *,
    view: str = "three-quarter",
    azimuth: float | None = None,
    elevation: float | None = None,
    fov: float = 32.0,
    fill: float = 0.58,
    smoothing: float = 0.6,
) -> CameraPath:
    """Cameras that keep the figure centred while the ground moves past.

    The camera looks at the smoothed pelvis track (ground-plane part, Gaussian sigma of
    ``smoothing`` seconds) at a fixed height, from a direction fixed relative to the figure's mean
    facing (``view`` or an explicit ``azimuth``/``elevation`` in degrees), at the distance where
    the figure's height fills ``fill`` of the image height with vertical field of view ``fov``.
    """
    if view not in VIEWS:
        raise ConfigError(f"unknown view {view!r}; expected one of {', '.join(VIEWS)}")
    az0, el0 = VIEWS[view]
    az = az0 if azimuth is None else azimuth
    el = el0 if elevation is None else elevation
    width, height_px = size
    focal = 0.5 * height_px / np.tan(np.radians(fov) / 2)
    distance = figure.height * focal / (fill * height_px)

    track = figure.world[:, figure.pelvis][:, [0, 2]]
    track = smooth_track(track, fps, smoothing)
    target = np.stack([track[:, 0], np.full(len(track), 0.5 * figure.height), track[:, 1]], axis=-1)
    direction = rotate_y(figure.facing, az)
    el_r = np.radians(el)
    offset = distance * (np.cos(el_r) * direction + np.sin(el_r) * UP)
    eye = target + offset
    basis = look_at_basis(eye, np.broadcast_to(target, eye.shape).copy())
    return CameraPath(
        eye, basis, focal, (width / 2.0, height_px / 2.0), (width, height_px), target=target
    )
