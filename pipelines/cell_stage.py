"""The training frames' simulator side: the reused world, a scene built in it, rendered from a
jittered camera, annotated from the segmentation buffer and cleared again.

The few PyBullet operations this needs beyond World's API (a pose with roll, a tint, visual-only
bodies, a render from another pose with its own light) are in app/sim/props.py.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from app.sim import pinhole, props
from app.sim.objects import OBJECT_CLASSES, ObjectClass, create_body
from pipelines.dataset_catalogue import HELDOUT_IDENTITIES, identity
from pipelines.dataset_config import Randomisation
from pipelines.placement import PickZone
from pipelines.scene_draw import Item, Scene, draw_scene, frame_rng, photometric

MIN_VISIBLE_PX = 30  # an instance needs this many visible pixels to be annotated
BLANK_FRAME_OBJECTS = 4  # this many objects in a frame and none visible: the renderer has failed


@dataclass(frozen=True)
class Instance:
    """A body in a rendered frame: its id, kind and name (see Item), visible mask (H, W) bool (a
    compound's: the union of its parts')."""

    body: int
    kind: str
    name: str
    mask: np.ndarray
    bodies: tuple[int, ...] = ()  # every body of the instance (a compound's parts); () = (body,)

    @property
    def area_px(self) -> int:
        return int(self.mask.sum())


@dataclass(frozen=True)
class RenderedFrame:
    """rgb (H, W, 3) uint8 after the photometric changes; segmentation (H, W) int32 body ids
    (-1 none); instances: every object and distractor in the scene, in item order."""

    scene: Scene
    rgb: np.ndarray
    segmentation: np.ndarray
    instances: tuple[Instance, ...]
    render_s: float

    def annotated(self) -> list[Instance]:
        """Objects and held-out objects with at least MIN_VISIBLE_PX visible pixels."""
        return [i for i in self.instances if i.kind != "distractor" and i.area_px >= MIN_VISIBLE_PX]


def visible_half_along(K: np.ndarray, T_base_cam: np.ndarray, size_wh: tuple[int, int], centre, along, lateral,
                       half_across_m: float, limit_m: float, step_m: float = 0.005) -> float:
    """How far [m] (up to ``limit_m``) the zone may reach along the belt from ``centre`` (3,) with the
    belt-level corners ``half_across_m`` to either side still inside the nominal image."""
    W, H = size_wh
    centre = np.asarray(centre, dtype=float)
    a = np.array([along[0], along[1], 0.0])
    lat = np.array([lateral[0], lateral[1], 0.0])
    T_cam_base = np.linalg.inv(T_base_cam)
    reach = 0.0
    for t in np.arange(step_m, limit_m + 1e-9, step_m):
        corners = np.array([centre + s * t * a + q * half_across_m * lat for s in (-1, 1) for q in (-1, 1)])
        uv, z = pinhole.project(K, pinhole.transform_points(T_cam_base, corners))
        if np.any(z <= 0) or np.any(uv < 0) or np.any(uv[:, 0] > W - 1) or np.any(uv[:, 1] > H - 1):
            break
        reach = float(t)
    if reach <= 0:
        raise ValueError(f"zone: the belt {half_across_m} m to either side of the pick point is not in the camera's "
                         "view; check CameraConfig or Randomisation.zone_half_across_m")
    return reach


class CellStage:
    """The reused world and the few PyBullet calls frames need beyond its API (through its client id).

    Pose with roll (lying cylinders), tint (meshes), belt colour, and a render from a jittered
    camera pose with its own light direction, at the world camera's resolution and intrinsics.
    """

    def __init__(self, world, zone: PickZone | None = None, randomisation: Randomisation = Randomisation()):
        self.world = world
        self.view = props.ViewRenderer(world)
        self.belt_top_m = world.conveyor.config.top_height_m
        pick = world.conveyor.pick_point
        along = world.conveyor.direction[:2]
        self.T_base_cam = world.camera.T_base_cam.copy()
        self.K = world.camera.K.copy()
        c = world.config.camera
        if zone is None:
            half_along = visible_half_along(self.K, self.T_base_cam, (c.width_px, c.height_px), pick, along,
                                            world.conveyor.lateral[:2], randomisation.zone_half_across_m,
                                            randomisation.zone_half_along_m)
            zone = PickZone((float(pick[0]), float(pick[1])), (float(along[0]), float(along[1])), half_along,
                            randomisation.zone_half_across_m)
        self.zone = zone
        self.mesh_loads = 0  # meshes loaded into this client so far (see the module docstring)
        self.mesh_bounds = {name: self._mesh_bounds(cls) for name, cls in
                            {**OBJECT_CLASSES, **HELDOUT_IDENTITIES}.items() if cls.shape == "mesh"}

    def _mesh_bounds(self, cls: ObjectClass) -> tuple[np.ndarray, np.ndarray]:
        """A mesh's x-y extent at scale 1 and yaw 0, relative to its base frame [m]."""
        body = create_body(self.world.sim, cls, (1.0,), 0.1, None, (0.0, 5.0), self.belt_top_m, 0.0)
        self.mesh_loads += 1
        extent = props.extent_xy(self.world, body)
        props.remove_body(self.world, body)
        return extent

    def build(self, scene: Scene) -> list[tuple[int, ...]]:
        """Create the scene's bodies (item order) and pose the arm; returns each item's body ids."""
        bodies = []
        for item in scene.items:
            if item.parts:
                bodies.append(self._build_compound(item))
                continue
            if item.primitives:
                bodies.append(self._build_limbed(item))
                continue
            cls = identity(item.kind, item.name)
            rgb = item.rgb if cls.shape != "mesh" else None
            body = create_body(self.world.sim, cls, item.size, cls.mass_kg[0], rgb, item.xy, self.belt_top_m,
                               item.yaw_rad)
            self.mesh_loads += cls.shape == "mesh" and item.kind != "generic"  # blobs carry no texture
            if item.lying:  # on its side: axis horizontal, along the yawed local y
                props.lay_on_side(self.world, body, (item.xy[0], item.xy[1], self.belt_top_m + item.size[0]),
                                  item.yaw_rad)
            if item.tint and item.rgb is not None:
                props.tint(self.world, body, item.rgb)
            bodies.append((body,))
        props.tint(self.world, self.world.conveyor.body, scene.belt_rgb)
        self._pose_arm(scene)
        return bodies

    def _build_compound(self, item: Item) -> tuple[int, ...]:
        c, s = math.cos(item.yaw_rad), math.sin(item.yaw_rad)
        parts = []
        for name, scale, dx, dy, yaw in item.parts:
            cls = identity("generic", name)
            xy = (item.xy[0] + c * dx - s * dy, item.xy[1] + s * dx + c * dy)
            body = create_body(self.world.sim, cls, (scale,), cls.mass_kg[0], None, xy, self.belt_top_m,
                               item.yaw_rad + yaw)
            props.tint(self.world, body, item.rgb)
            parts.append(body)
        return tuple(parts)

    def _build_limbed(self, item: Item) -> tuple[int, ...]:
        """A limbed object's primitives as static bodies (frames are rendered, not simulated)."""
        return props.visual_parts(self.world, item.primitives, item.xy, self.belt_top_m, item.yaw_rad, item.rgb)

    def _pose_arm(self, scene: Scene) -> None:
        from app.ik import ProductionSolver
        from app.sim.arm import top_down_pose

        world = self.world
        q = np.asarray(world.config.arm.home_q, dtype=float)
        if scene.arm_target is not None:
            point, yaw = scene.arm_target
            point = (point[0], point[1], self.belt_top_m + point[2])
            solver = ProductionSolver(world.chain, rng=np.random.default_rng(scene.index))
            result = solver.solve(top_down_pose(point, yaw), q)
            if result.success and world.arm_clearance(result.q) > 0.02:
                q = result.q
        world.arm.reset(q)
        world.gripper.reset(scene.gripper_fraction * world.gripper.travel_m)

    def render(self, T_base_cam: np.ndarray, light_direction) -> tuple[np.ndarray, np.ndarray]:
        """rgb (H, W, 3) uint8 and segmentation (H, W) int32 from ``T_base_cam`` (OpenCV axes)."""
        return self.view.render(T_base_cam, light_direction)

    def clear(self, bodies: list[tuple[int, ...]]) -> None:
        for group in bodies:
            for body in group:
                self.world.remove(body)

    def frame(self, scene: Scene, rng: np.random.Generator) -> RenderedFrame:
        """Build, render, post-process and clear one scene."""
        bodies = self.build(scene)
        try:
            start = time.perf_counter()
            rgb, seg = self.render(scene.T_base_cam, scene.light_direction)
            render_s = time.perf_counter() - start
        finally:
            self.clear(bodies)
        instances = tuple(Instance(g[0], item.kind, item.name, np.isin(seg, g), g)
                          for g, item in zip(bodies, scene.items))
        objects = [i for i in instances if i.kind != "distractor"]
        if len(objects) >= BLANK_FRAME_OBJECTS and not any(i.area_px for i in objects):
            raise RuntimeError(f"frame {scene.index}: none of its {len(objects)} objects was drawn; the renderer "
                               f"stopped drawing new bodies after {self.mesh_loads} mesh loads")
        return RenderedFrame(scene, photometric(rgb, scene, rng), seg, instances, render_s)


def render_frame(stage: CellStage, seed: int, index: int, split: str, classes: tuple[str, ...],
                 randomisation: Randomisation = Randomisation(), generic: bool = False) -> RenderedFrame:
    """Frame ``index`` of a dataset with ``seed`` (its split decides whether held-out or generic objects appear)."""
    rng = frame_rng(seed, index)
    scene = draw_scene(rng, index, split, classes, stage.zone, stage.T_base_cam, stage.mesh_bounds, randomisation,
                       generic)
    return stage.frame(scene, rng)


