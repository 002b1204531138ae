"""The RGB-D camera: renders through PyBullet and hands out frames in the OpenCV convention.

Renderer: PyBullet's EGL plugin (OpenGL; Mesa's llvmpipe on a CPU-only machine) when it loads,
else TinyRenderer, PyBullet's software rasteriser. The two sample pixels differently: EGL at pixel
centres, TinyRenderer half a pixel off in u and v (measured: a rendered sphere's silhouette sits
(+0.5, -0.5) px from its projection through a centred K). Each frame's K carries the renderer's
true principal point, so back-projection is exact for either.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from app.sim import pinhole
from app.sim.client import BulletClient, native_output_silenced
from app.sim.config import CameraConfig

# (du, dv) [px] added to the centred principal point ((W-1)/2, (H-1)/2), per renderer.
PRINCIPAL_POINT_SHIFT_PX = {"egl": (0.0, 0.0), "tiny": (0.5, -0.5)}
LIGHT_DIRECTION = (-0.4, 0.3, 1.0)  # TinyRenderer's light (world frame), from above the belt


def select_renderer(sim: BulletClient, choice: str) -> str:
    """Load the renderer ``choice`` ("auto", "egl" or "tiny") before any body; returns "egl" or "tiny"."""
    if choice == "tiny":
        return "tiny"
    if sim.load_egl_renderer():
        return "egl"
    if choice == "egl":
        raise ValueError("renderer: 'egl' asked for, but PyBullet's eglRenderer plugin did not load; "
                         "use 'auto' or 'tiny'")
    return "tiny"


def render_rgbd(sim: BulletClient, renderer: str, view_gl: list[float], projection_gl: list[float], width_px: int,
                height_px: int, near_m: float, far_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One getCameraImage call: rgb (H, W, 3) uint8, depth (H, W) float32 [m], segmentation (H, W) int32."""
    p = sim.p
    flag = p.ER_BULLET_HARDWARE_OPENGL if renderer == "egl" else p.ER_TINY_RENDERER
    with native_output_silenced():  # the EGL plugin prints its vendor string on every frame
        _, _, rgba, depth_buffer, seg = p.getCameraImage(
            width_px, height_px, view_gl, projection_gl, renderer=flag, lightDirection=list(LIGHT_DIRECTION),
            shadow=0, physicsClientId=sim.id)
    H, W = height_px, width_px
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(H, W, 4)[..., :3].copy()
    depth_m = pinhole.depth_buffer_to_m(np.asarray(depth_buffer, dtype=np.float32).reshape(H, W), near_m, far_m)
    return rgb, depth_m, np.asarray(seg, dtype=np.int32).reshape(H, W)


def render_rgb(sim: BulletClient, renderer: str, view_gl: list[float], projection_gl: list[float], width_px: int,
               height_px: int) -> np.ndarray:
    """One getCameraImage call for colour only: rgb (H, W, 3) uint8, for pictures, not sensors. No
    segmentation pass and no depth conversion; through EGL, projective-texture mode with this
    camera as its own projector, in which PyBullet's OpenGL renderer skips the 4096 x 4096
    shadow-map pass it draws before every other frame (measured: 0.033 s instead of 0.058 s at
    864 x 676 on llvmpipe). Untextured bodies look the same, without cast shadows."""
    p = sim.p
    if renderer == "egl":
        options = {"renderer": p.ER_BULLET_HARDWARE_OPENGL,
                   "flags": p.ER_NO_SEGMENTATION_MASK | p.ER_USE_PROJECTIVE_TEXTURE,
                   "projectiveTextureView": view_gl, "projectiveTextureProj": projection_gl}
    else:
        options = {"renderer": p.ER_TINY_RENDERER, "flags": p.ER_NO_SEGMENTATION_MASK}
    with native_output_silenced():
        _, _, rgba, _, _ = p.getCameraImage(width_px, height_px, view_gl, projection_gl,
                                            lightDirection=list(LIGHT_DIRECTION), shadow=0, physicsClientId=sim.id,
                                            **options)
    return np.asarray(rgba, dtype=np.uint8).reshape(height_px, width_px, 4)[..., :3]


@dataclass(frozen=True)
class CameraFrame:
    """One RGB-D frame.

    rgb: (H, W, 3) uint8; depth_m: (H, W) float32 depth along the optical axis [m] (far where
    nothing is drawn); segmentation: (H, W) int32 body unique id per pixel, -1 for none;
    K: (3, 3) intrinsics [px]; T_base_cam: (4, 4) the camera's true pose in the robot base frame,
    OpenCV axes (x right, y down, z forward); step: the simulation step it was taken at;
    renderer: "egl" or "tiny".
    """

    rgb: np.ndarray
    depth_m: np.ndarray
    segmentation: np.ndarray
    K: np.ndarray
    T_base_cam: np.ndarray
    step: int
    renderer: str

    @property
    def T_cam_base(self) -> np.ndarray:
        return np.linalg.inv(self.T_base_cam)


class RGBDCamera:
    """A fixed camera in the world (the world frame is the robot base frame)."""

    def __init__(self, sim: BulletClient, config: CameraConfig, renderer: str, rng: np.random.Generator):
        self.sim = sim
        self.config = config
        self.renderer = renderer
        self.rng = rng
        c = config
        self.T_base_cam = pinhole.look_at(c.eye_m, c.target_m, c.up)
        self.K = pinhole.intrinsics(c.width_px, c.height_px, c.fovy_deg)
        du, dv = PRINCIPAL_POINT_SHIFT_PX[renderer]
        self.K[0, 2] += du
        self.K[1, 2] += dv
        self._view = pinhole.view_matrix_gl(self.T_base_cam)
        self._projection = pinhole.projection_matrix_gl(c.width_px, c.height_px, c.fovy_deg, c.near_m, c.far_m)
        self.frames = 0
        self.render_seconds = 0.0  # wall time spent rendering after the first frame (fps report only)
        self.first_frame_s = float("nan")  # the first frame also sets up the renderer

    @property
    def fps(self) -> float:
        """Frames per second of wall time, over the frames after the first (NaN before two frames)."""
        return (self.frames - 1) / self.render_seconds if self.render_seconds > 0 else float("nan")

    def render(self, step: int = 0, noise: bool = True) -> CameraFrame:
        """Render the current state; noise (if configured) is drawn from the world's generator."""
        c = self.config
        start = time.perf_counter()
        rgb, depth_m, segmentation = render_rgbd(self.sim, self.renderer, self._view, self._projection,
                                                 c.width_px, c.height_px, c.near_m, c.far_m)
        elapsed = time.perf_counter() - start
        if self.frames == 0:
            self.first_frame_s = elapsed
        else:
            self.render_seconds += elapsed
        self.frames += 1
        if noise:
            rgb, depth_m = self._add_noise(rgb, depth_m, segmentation)
        return CameraFrame(rgb, depth_m, segmentation, self.K.copy(), self.T_base_cam.copy(), step, self.renderer)

    def _add_noise(self, rgb: np.ndarray, depth_m: np.ndarray, segmentation: np.ndarray):
        c = self.config
        seen = segmentation >= 0
        if c.depth_noise_m_at_1m > 0:
            sigma = c.depth_noise_m_at_1m * depth_m.astype(np.float64) ** 2
            noisy = depth_m + self.rng.standard_normal(depth_m.shape) * sigma
            depth_m = np.where(seen, np.clip(noisy, c.near_m, c.far_m), depth_m).astype(np.float32)
        if c.rgb_noise_std > 0:
            noisy = rgb.astype(np.float64) + self.rng.standard_normal(rgb.shape) * c.rgb_noise_std
            rgb = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        return rgb, depth_m
