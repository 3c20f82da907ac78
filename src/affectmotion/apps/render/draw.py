"""Drawing one frame with Pillow: sky, a checkered ground that moves past, a shadow, the figure.

Frames are drawn at ``supersample`` times the output size and reduced with a box filter, which
anti-aliases lines cheaply. The sky and the plain ground below the horizon do not change while
the camera keeps its height and pitch, so they are drawn once per clip and copied per frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from affectmotion.apps.render.clip import RenderClip
from affectmotion.apps.render.scene import CameraPath, follow_camera

RGB = tuple[int, int, int]


@dataclass
class Style:
    """Colours (RGB) and sizes. Sizes are fractions of the output image height unless noted."""

    sky_top: RGB = (200, 214, 230)
    sky_bottom: RGB = (236, 240, 244)
    ground: RGB = (203, 196, 182)  # far ground / base colour
    tile_light: RGB = (232, 226, 212)
    tile_dark: RGB = (178, 170, 154)
    shadow: RGB = (150, 144, 132)
    plain_background: RGB = (255, 255, 255)
    left: RGB = (36, 104, 216)  # blue
    right: RGB = (222, 82, 28)  # orange-red
    centre: RGB = (44, 44, 52)  # spine, neck, head
    text: RGB = (30, 30, 36)
    line_width: float = 1 / 110
    joint_dots: bool = True
    tile_size: float = 0.5  # metres
    ground_radius: float = 12.0  # metres around the figure where tiles are drawn
    fog_start: float = 5.0  # metres from the figure where tiles start fading into the ground
    font_size: float = 1 / 24

    def side_colour(self, side: int) -> RGB:
        """The colour of a bone on side ``side`` (-1 left, 0 centre, +1 right)."""
        return self.left if side < 0 else self.right if side > 0 else self.centre


@lru_cache(maxsize=16)
def font(size_px: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    """DejaVu Sans (shipped with matplotlib) at ``size_px``; Pillow's default font otherwise."""
    size_px = max(6, int(size_px))
    try:
        import matplotlib

        path = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"
        return ImageFont.truetype(str(path), size_px)
    except (ImportError, OSError):
        return ImageFont.load_default(size=size_px)


def text_size(draw: ImageDraw.ImageDraw, text: str, fnt: ImageFont.ImageFont) -> tuple[int, int]:
    left, top, right, bottom = draw.textbbox((0, 0), text, font=fnt)
    return int(right - left), int(bottom - top)


class FrameRenderer:
    """Draws frames of one clip with a follow camera: ``renderer.frame(i) -> PIL.Image (RGB)``.

    ``ground=False`` draws the figure on a plain background (no sky, tiles or shadow).
    ``camera`` may be given to override the default :func:`follow_camera`.
    """

    def __init__(
        self,
        clip: RenderClip,
        size: tuple[int, int] = (640, 480),
        *,
        style: Style | None = None,
        view: str = "three-quarter",
        camera: CameraPath | None = None,
        ground: bool = True,
        supersample: int = 2,
        title: str | None = None,
        label: str | None = None,
    ) -> None:
        self.clip = clip
        self.figure = clip.figure
        self.size = (int(size[0]), int(size[1]))
        self.style = style or Style()
        self.ss = max(1, int(supersample))
        self.ground = ground
        self.title = clip.title if title is None else title
        self.label = label
        self.camera = camera or follow_camera(self.figure, clip.fps, self.size, view=view)
        w, h = self.size
        self._big = (w * self.ss, h * self.ss)
        self._lw = max(2 * self.ss, round(self.style.line_width * h * self.ss))
        # With the default follow camera the view is rigidly attached to the figure's smoothed
        # track, so anything laid out around that track (sky, the dark fading disc under the
        # tiles) looks the same in every frame and is drawn once into the background.
        cam = self.camera
        self._rigid = (
            cam.target is not None
            and np.allclose(cam.eye - cam.target, (cam.eye - cam.target)[0], atol=1e-9)
            and np.allclose(cam.basis, cam.basis[0], atol=1e-12)
        )
        self._background = self._make_background()
        if self.ground and self._rigid:
            self._draw_near_dark(ImageDraw.Draw(self._background), 0, self._ground_centre(0))
        # Project the whole clip at once: joints, head centres and (for shadows) ground points.
        world = self.figure.world
        self._px, self._depth = self.camera.project(world)
        self._px *= self.ss
        if self.figure.head_centre is not None:
            hc, hd = self.camera.project(self.figure.head_centre[:, None, :])
            self._head_px, self._head_depth = hc[:, 0] * self.ss, hd[:, 0]
        flat = world.copy()
        flat[..., 1] = 0.0
        self._shadow_px = self.camera.project(flat)[0] * self.ss
        self._bone_colours = [self.style.side_colour(int(s)) for s in self.figure.bone_side]

    # -- public ---------------------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return self.clip.n_frames

    def frame(self, i: int) -> Image.Image:
        """Frame ``i`` of the clip as an RGB image of ``size``."""
        img = self._background.copy()
        draw = ImageDraw.Draw(img)
        if self.ground:
            self._draw_tiles(draw, i)
            self._draw_shadow(draw, i)
        self._draw_figure(draw, i)
        if self.ss > 1:
            img = img.reduce(self.ss)
        self._draw_text(img)
        return img

    # -- pieces ---------------------------------------------------------------------------------
    def _make_background(self) -> Image.Image:
        w, h = self._big
        st = self.style
        if not self.ground:
            return Image.new("RGB", (w, h), st.plain_background)
        cam = self.camera
        horizon = round(cam.horizon_y(0) * self.ss)
        # Row where the far edge of the tiled disc appears: the ground fades from haze at the
        # horizon to the plain ground colour there.
        far = self._far_row()
        rows = np.arange(h, dtype=np.float64)[:, None]
        sky_t = np.clip(rows / max(horizon, 1), 0.0, 1.0)
        sky = (1 - sky_t) * np.array(st.sky_top) + sky_t * np.array(st.sky_bottom)
        g_t = np.clip((rows - horizon) / max(far - horizon, 1), 0.0, 1.0) ** 0.6
        ground = (1 - g_t) * np.array(st.sky_bottom) + g_t * np.array(st.ground)
        col = np.where(rows < horizon, sky, ground)
        arr = np.broadcast_to(col[:, None, :], (h, w, 3)).astype(np.uint8)
        return Image.fromarray(np.ascontiguousarray(arr), "RGB")

    def _far_row(self) -> float:
        """Supersampled image row of the ground point ``ground_radius`` beyond the figure."""
        cam = self.camera
        fwd = cam.basis[0, 2] * np.array([1.0, 0.0, 1.0])
        fwd /= max(np.linalg.norm(fwd), 1e-9)
        centre = cam.eye[0] * np.array([1.0, 0.0, 1.0])
        if cam.target is not None:
            centre = cam.target[0] * np.array([1.0, 0.0, 1.0])
        point = centre + self.style.ground_radius * fwd
        px, depth = cam.project(point[None, :], 0)
        if depth[0] <= 0:
            return float(self._big[1])
        return float(px[0, 1]) * self.ss

    def _ground_centre(self, i: int) -> np.ndarray:
        """The ground point under what camera ``i`` looks at: the tiled disc's centre."""
        cam = self.camera
        if cam.target is not None:
            return cam.target[i] * np.array([1.0, 0.0, 1.0])
        fwd = cam.basis[i, 2]  # where the view ray meets the ground
        eye = cam.eye[i]
        return eye + fwd * (-eye[1] / fwd[1]) if fwd[1] < -1e-6 else eye * np.array([1.0, 0, 1])

    def _draw_tiles(self, draw: ImageDraw.ImageDraw, i: int) -> None:
        st = self.style
        cam = self.camera
        centre = self._ground_centre(i)
        ts = st.tile_size
        r = st.ground_radius
        x0 = np.floor((centre[0] - r) / ts).astype(int)
        z0 = np.floor((centre[2] - r) / ts).astype(int)
        n = int(np.ceil(2 * r / ts)) + 1
        gx, gz = np.meshgrid(np.arange(x0, x0 + n), np.arange(z0, z0 + n), indexing="ij")
        light = ((gx + gz) % 2 == 0).ravel()
        gx, gz = gx.ravel()[light], gz.ravel()[light]
        corners = (
            np.stack(
                [
                    np.stack([gx, gz], -1),
                    np.stack([gx + 1, gz], -1),
                    np.stack([gx + 1, gz + 1], -1),
                    np.stack([gx, gz + 1], -1),
                ],
                axis=1,
            ).astype(np.float64)
            * ts
        )  # (T, 4, 2) x, z
        pts = np.stack([corners[..., 0], np.zeros(corners.shape[:2]), corners[..., 1]], axis=-1)
        cam_pts = (pts - cam.eye[i]) @ cam.basis[i].T
        depth = cam_pts[..., 2]
        ok = (depth > 0.3).all(axis=1)
        cx = corners[..., 0].mean(axis=1) - centre[0]
        cz = corners[..., 1].mean(axis=1) - centre[2]
        dist = np.hypot(cx, cz)
        ok &= dist < r
        if not ok.any():
            return
        cam_pts, dist = cam_pts[ok], dist[ok]
        f = cam.focal * self.ss
        px = cam.centre[0] * self.ss + f * cam_pts[..., 0] / cam_pts[..., 2]
        py = cam.centre[1] * self.ss - f * cam_pts[..., 1] / cam_pts[..., 2]
        w, h = self._big
        on_screen = (
            (px.max(axis=1) >= 0)
            & (px.min(axis=1) < w)
            & (py.max(axis=1) >= 0)
            & (py.min(axis=1) < h)
        )
        fog = np.clip((dist - st.fog_start) / max(r - st.fog_start, 1e-6), 0.0, 1.0)
        base = np.array(st.ground, dtype=np.float64)
        light_c = np.array(st.tile_light, dtype=np.float64)
        # Only light tiles are drawn; the dark ones are the disc below them showing through.
        if not self._rigid:
            self._draw_near_dark(draw, i, centre)
        cols = ((1 - fog)[:, None] * light_c + fog[:, None] * base).astype(int)
        for k in np.flatnonzero(on_screen):
            poly = list(zip(px[k].tolist(), py[k].tolist(), strict=True))
            draw.polygon(poly, fill=tuple(cols[k].tolist()))

    def _draw_near_dark(self, draw: ImageDraw.ImageDraw, i: int, centre: np.ndarray) -> None:
        """Concentric ground rings from the base colour (far) to the dark tile colour (near)."""
        st = self.style
        dark = np.array(st.tile_dark, dtype=np.float64)
        base = np.array(st.ground, dtype=np.float64)
        cam = self.camera
        rings = 6
        ang = np.linspace(0, 2 * np.pi, 48, endpoint=False)
        f = cam.focal * self.ss
        for k in range(rings, 0, -1):
            rad = st.fog_start + (st.ground_radius - st.fog_start) * (k - 0.5) / rings
            fog = np.clip((rad - st.fog_start) / (st.ground_radius - st.fog_start), 0, 1)
            col = tuple(((1 - fog) * dark + fog * base).astype(int).tolist())
            self._fill_disc(draw, i, centre, rad, ang, f, col)
        self._fill_disc(draw, i, centre, st.fog_start, ang, f, tuple(dark.astype(int).tolist()))

    def _fill_disc(
        self,
        draw: ImageDraw.ImageDraw,
        i: int,
        centre: np.ndarray,
        rad: float,
        ang: np.ndarray,
        f: float,
        col: tuple[int, ...],
    ) -> None:
        """Fill the ground disc of radius ``rad`` around ``centre`` as camera ``i`` sees it
        (``ang``: the polygon's angles; ``f``: the supersampled focal length)."""
        cam = self.camera
        ring = np.stack(
            [centre[0] + rad * np.cos(ang), np.zeros_like(ang), centre[2] + rad * np.sin(ang)], -1
        )
        cp = (ring - cam.eye[i]) @ cam.basis[i].T
        # Clip the ring polygon to the near plane (Sutherland-Hodgman against depth >= near).
        near = 0.3
        out = []
        m = len(cp)
        for a in range(m):
            p, q = cp[a], cp[(a + 1) % m]
            pin, qin = p[2] >= near, q[2] >= near
            if pin:
                out.append(p)
            if pin != qin:
                t = (near - p[2]) / (q[2] - p[2])
                out.append(p + t * (q - p))
        if len(out) < 3:
            return
        out = np.array(out)
        px = cam.centre[0] * self.ss + f * out[:, 0] / out[:, 2]
        py = cam.centre[1] * self.ss - f * out[:, 1] / out[:, 2]
        draw.polygon(list(zip(px.tolist(), py.tolist(), strict=True)), fill=col)

    def _draw_shadow(self, draw: ImageDraw.ImageDraw, i: int) -> None:
        pts = self._shadow_px[i]
        lw = self._lw
        col = self.style.shadow
        for a, b in self.figure.bones:
            draw.line([tuple(pts[a]), tuple(pts[b])], fill=col, width=lw)

    def _draw_figure(self, draw: ImageDraw.ImageDraw, i: int) -> None:
        pts = self._px[i]
        depth = self._depth[i]
        bones = self.figure.bones
        lw = self._lw
        # Far bones first so near limbs are drawn over far ones.
        bone_depth = 0.5 * (depth[bones[:, 0]] + depth[bones[:, 1]])
        items = [(float(bone_depth[k]), 0, k) for k in range(len(bones))]
        head_r = 0.0
        if self.figure.head_centre is not None:
            hd = float(self._head_depth[i])
            head_r = self.camera.focal * self.ss * self.figure.head_radius / max(hd, 0.05)
            items.append((hd, 1, -1))
        items.sort(key=lambda t: -t[0])
        r = lw / 2
        for _, kind, k in items:
            if kind == 1:
                x, y = self._head_px[i]
                draw.ellipse(
                    [x - head_r, y - head_r, x + head_r, y + head_r], fill=self.style.centre
                )
                continue
            a, b = bones[k]
            pa, pb = tuple(pts[a]), tuple(pts[b])
            col = self._bone_colours[k]
            draw.line([pa, pb], fill=col, width=lw)
            if self.style.joint_dots:
                for x, y in (pa, pb):
                    draw.ellipse([x - r, y - r, x + r, y + r], fill=col)

    def _draw_text(self, img: Image.Image) -> None:
        if not self.title and not self.label:
            return
        draw = ImageDraw.Draw(img)
        h = self.size[1]
        fnt = font(round(self.style.font_size * h))
        pad = max(4, h // 60)
        if self.title:
            draw.text((pad, pad), self.title, fill=self.style.text, font=fnt)
        if self.label:
            tw, th = text_size(draw, self.label, fnt)
            draw.text(
                ((self.size[0] - tw) / 2, h - th - 2 * pad),
                self.label,
                fill=self.style.text,
                font=fnt,
            )
