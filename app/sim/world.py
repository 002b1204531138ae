"""The cell: one object owns the simulator and everything in it.

>>> with World(CellConfig(), rng=np.random.default_rng(0)) as world:
...     obj = world.spawn("box", world.conveyor.spawn_point[:2])
...     world.step(240)
...     frame = world.camera.render(world.steps)

Order inside the constructor matters: the EGL renderer plugin is loaded before any body (bodies
loaded earlier render blank through EGL). ``step()`` is the one way time passes: due spawns,
then the belt's velocity rule, then one physics step, then the sphere tool follows the tool flange.
The world frame is the robot base frame b.

Objects are the built-in classes (app/sim/objects.py) and the cell's models from files
(``CellConfig.models``, app/sim/object_models.py): each world resolves class names against its own
configuration, so two worlds in one process may carry different models. A concave model's
convex decomposition is made (or read from its cache) when the world is built, for the models of
its classes, else the first time one is spawned.

The arm is ``CellConfig.robot.model``: the IRB 4600 (assets/urdf/irb4600.urdf) or pybullet_data's
KUKA LBR iiwa on a pedestal with the same gripper, its URDF composed at build time in a temporary
directory (app/kinematics/mounted_urdf.py) that the world removes on close.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from app.kinematics import chain_from_urdf
from app.kinematics.mounted_urdf import write_kuka_iiwa_urdf
from app.kinematics.robots import IRB4600_URDF
from app.sim.arm import Arm
from app.sim.camera import RGBDCamera, select_renderer
from app.sim.client import BulletClient
from app.sim.config import CellConfig
from app.sim.conveyor import Conveyor
from app.sim.gripper import Gripper
from app.sim.object_models import collision_file, create_model_body
from app.sim.objects import (
    SpawnedObject,
    check_class,
    class_models,
    create_body,
    draw_instance,
    draw_model,
    object_class,
)
from app.sim.scenery import Bin, bin_name, build_bin, build_camera_mast, build_floor
from app.sim.sphere_tool import SphereTool

FRICTION_ERP = 0.8
SPAWN_DROP_M = 0.005  # new objects appear this far above the belt and settle onto it


def robot_urdf(model: str, directory: str | Path) -> Path:
    """The URDF the cell loads for ``model`` (a RobotConfig model): the IRB 4600's shipped file, or
    the iiwa with the gripper written into ``directory``. Its links include ``base_link``,
    ``flange``, ``tool0``, ``tcp`` and the gripper's fingers."""
    if model == "irb4600":
        return IRB4600_URDF
    if model == "kuka_iiwa":
        return write_kuka_iiwa_urdf(directory)
    raise ValueError(f"RobotConfig.model: got {model!r}; the cell builds irb4600, kuka_iiwa")


class World:
    """An arm with its gripper, a conveyor, one bin per class, a floor and an RGB-D camera."""

    def __init__(self, config: CellConfig | None = None, rng: np.random.Generator | None = None):
        self.config = config if config is not None else CellConfig()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        for name in self.config.classes:
            check_class(name, self.config.models)
        self._collision: dict[str, Path] = {}  # model name -> the mesh file it collides as
        self.sim = BulletClient(time_step_s=self.config.time_step_s)
        try:
            self._build()
        except BaseException:
            self.close()
            raise

    def _build(self) -> None:
        c = self.config
        sim = self.sim
        self.renderer = select_renderer(sim, c.camera.renderer)
        # frictionERP: how hard friction anchors pull contacts back (see app/sim/gripper.py).
        sim.p.setPhysicsEngineParameter(numSolverIterations=c.solver_iterations, frictionERP=FRICTION_ERP,
                                        physicsClientId=sim.id)
        self.steps = 0
        self.objects: dict[int, SpawnedObject] = {}
        for model in c.models:  # decompositions first: a cache that cannot be written fails here
            if model.class_name in c.classes:
                self._collision[model.name] = collision_file(sim, model, c.model_cache_dir)
        self.floor = build_floor(sim)
        profile = c.robot.profile
        self._urdf_dir = tempfile.TemporaryDirectory(prefix="graspdemo_robot_") if c.robot.model != "irb4600" else None
        self.urdf_path = robot_urdf(c.robot.model, self._urdf_dir.name if self._urdf_dir else "")
        self.robot = sim.load_urdf(self.urdf_path, fixed_base=True)
        # A sleeping multibody ignores its motors: an arm at rest would freeze with whatever
        # tracking error it had (seen: 1 mrad on axis 6 once an object rested on the belt).
        sim.p.changeDynamics(self.robot, -1, activationState=sim.p.ACTIVATION_STATE_DISABLE_SLEEPING,
                             physicsClientId=sim.id)
        self.chain = chain_from_urdf(self.urdf_path, "base_link", "tcp", name=c.robot.model)
        self.tool_chain = chain_from_urdf(self.urdf_path, "base_link", "tool0", name=c.robot.model)
        # The pedestal stands on the floor and the IRB 4600's link1 joint housing reaches into it:
        # contacts there would only fight the fixed base (and, measured, stall the axis motors).
        # Filtered: every link up to and including the one joint 1 turns (IRB 4600: -1, 0, 1).
        first_axis_link = sim.joint_indices(self.robot)[self.chain.joint_names[0]]
        for link in range(-1, first_axis_link + 1):
            sim.p.setCollisionFilterPair(self.robot, self.floor, link, -1, 0, physicsClientId=sim.id)
        self.arm = Arm(sim, self.robot, self.chain, c.arm, self.step, self.rng)
        self.gripper = Gripper(sim, self.robot, c.gripper, self.step)
        self.arm.reset(c.arm.home_q)
        self.gripper.reset()
        self.conveyor = Conveyor(sim, c.belt) if c.belt is not None else None
        self.bins: dict[str, Bin] = {}
        if c.bins is not None:
            for i in range(len(c.classes) * c.bins.per_class):
                copy, class_name = divmod(i, len(c.classes))
                name = bin_name(c.classes[class_name], copy)
                self.bins[name] = build_bin(sim, c.bins, i, c.classes[class_name], profile.joint1_xy_m, name)
        self.camera = RGBDCamera(sim, c.camera, self.renderer, self.rng)
        self.mast = build_camera_mast(sim, self.camera.T_base_cam)
        self.sphere_tool = None
        if c.sphere_tool is not None:
            self.sphere_tool = SphereTool(sim, self.robot, sim.link_index(self.robot, "tool0"), c.sphere_tool)
        self.static_bodies = [self.floor, *(b.body for b in self.bins.values())]
        if self.conveyor is not None:
            self.static_bodies.append(self.conveyor.body)

    # -- lifetime -------------------------------------------------------------------------
    def close(self) -> None:
        if getattr(self, "sphere_tool", None) is not None:
            self.sphere_tool.close()
        self.sim.close()
        if getattr(self, "_urdf_dir", None) is not None:
            self._urdf_dir.cleanup()
            self._urdf_dir = None

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def time_s(self) -> float:
        return self.steps * self.config.time_step_s

    # -- time -----------------------------------------------------------------------------
    def step(self, count: int = 1) -> None:
        """Advance ``count`` fixed time steps (belt, physics, sphere tool)."""
        for _ in range(int(count)):
            if self.conveyor is not None:
                self.conveyor.update(set(self.objects), exempt=self._touching_robot())
            self.sim.step()
            self.steps += 1
            if self.sphere_tool is not None:
                self.sphere_tool.follow()

    def _touching_robot(self) -> set[int]:
        contacts = self.sim.p.getContactPoints(bodyA=self.robot, physicsClientId=self.sim.id)
        return {c[2] for c in contacts}

    # -- objects --------------------------------------------------------------------------
    def spawn(self, class_name: str, xy, yaw_rad: float = 0.0, bottom_z: float | None = None,
              size=None, mass_kg: float | None = None, rgb=None, model: str | None = None) -> SpawnedObject:
        """Create an object of ``class_name`` above ``xy`` (2,) [m] (on the belt's top by default);
        unspecified size, mass and colour are drawn from the class with the world's generator.
        A model class (``CellConfig.models``): ``model`` names which of its models (None: drawn),
        ``size`` is (scale,)."""
        if bottom_z is None:
            bottom_z = (self.conveyor.config.top_height_m if self.conveyor is not None else 0.0) + SPAWN_DROP_M
        models = class_models(self.config.models, class_name)
        if models:
            chosen, drawn_scale, drawn_mass, drawn_rgb = draw_model(models, self.rng, model)
            size = (drawn_scale,) if size is None else tuple(float(v) for v in size)
            mass = drawn_mass if mass_kg is None else float(mass_kg)
            rgb = drawn_rgb if rgb is None else tuple(rgb)
            if chosen.name not in self._collision:
                self._collision[chosen.name] = collision_file(self.sim, chosen, self.config.model_cache_dir)
            body = create_model_body(self.sim, chosen, self._collision[chosen.name], size[0], mass, rgb, xy,
                                     bottom_z, yaw_rad)
            obj = SpawnedObject(body, class_name, size, mass, rgb, chosen.name)
        else:
            if model is not None:
                raise ValueError(f"spawn: model {model!r} given for {class_name!r}, which is not a model class")
            cls = object_class(class_name)
            drawn_size, drawn_mass, drawn_rgb = draw_instance(cls, self.rng)
            size = drawn_size if size is None else tuple(float(v) for v in size)
            mass = drawn_mass if mass_kg is None else float(mass_kg)
            rgb = drawn_rgb if rgb is None else tuple(rgb)
            body = create_body(self.sim, cls, size, mass, rgb, xy, bottom_z, yaw_rad)
            obj = SpawnedObject(body, cls.name, size, mass, rgb)
        self.objects[body] = obj
        return obj

    def remove(self, body: int) -> None:
        self.sim.p.removeBody(body, physicsClientId=self.sim.id)
        self.objects.pop(body, None)

    def allow_sleep(self, body: int) -> None:
        """Let the physics engine deactivate ``body`` while it rests (Bullet's sleeping: it wakes
        when something touches it); a pile of resting objects then costs almost no solver time."""
        p = self.sim.p
        p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING, physicsClientId=self.sim.id)

    def object_pose(self, body: int) -> np.ndarray:
        """T_base_object (4, 4) of an object's base frame."""
        return self.sim.link_pose(body, -1)

    def object_position(self, body: int) -> tuple[float, float, float]:
        """The origin (x, y, z) [m] of an object's base frame (cheaper than the whole pose)."""
        return self.sim.p.getBasePositionAndOrientation(body, physicsClientId=self.sim.id)[0]

    def set_arm_collisions(self, enabled: bool) -> None:
        """Let the arm's links (link1 on) collide with the static scenery, or pass through it
        (kinematic experiments such as Table-3 that must not be blocked by the floor)."""
        n = self.sim.p.getNumJoints(self.robot, physicsClientId=self.sim.id)
        for body in self.static_bodies:
            for link in range(self.arm.joints[0], n):
                if body == self.floor and link == self.arm.joints[0]:
                    continue  # link1's housing always passes through the floor (see _build)
                self.sim.p.setCollisionFilterPair(self.robot, body, link, -1, int(enabled),
                                                  physicsClientId=self.sim.id)

    # -- checks ---------------------------------------------------------------------------
    def path_clearance(self, q_start, q_goal, samples: int = 16) -> float:
        """Smallest :meth:`arm_clearance` [m] along the straight joint path (``samples`` points)."""
        q0, q1 = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
        return min(self.arm_clearance(q0 + s * (q1 - q0)) for s in np.linspace(0.0, 1.0, samples))

    def first_collision(self, configurations, margin_m: float) -> int:
        """Index of the first configuration (rows of (N, 6)) that brings the arm's links from link2
        on within ``margin_m`` of the static scenery, -1 when none does; checked by placing the arm
        kinematically, then restoring it, speeds included (as :meth:`arm_clearance`)."""
        saved, speeds = self.arm.q(), self.arm.qd()
        moving = set(range(self.arm.joints[1], self.sim.p.getNumJoints(self.robot, physicsClientId=self.sim.id)))
        found = -1
        try:
            for k, q in enumerate(np.asarray(configurations, dtype=float)):
                self.sim.set_joint_positions(self.robot, self.arm.joints, q)
                if any(c[3] in moving for body in self.static_bodies
                       for c in self.sim.p.getClosestPoints(self.robot, body, distance=margin_m,
                                                            physicsClientId=self.sim.id)):
                    found = k
                    break
        finally:
            self.sim.set_joint_positions(self.robot, self.arm.joints, saved, speeds)
            self.arm.command(self.arm.target, self.arm.target_velocity)
        return found

    def arm_clearance(self, q) -> float:
        """Smallest distance [m] between the arm's links from link2 on (link1 turns in place on
        the pedestal) and the static scenery at ``q``, found by placing the arm there
        kinematically and restoring it, speeds included; negative means penetration."""
        saved, speeds = self.arm.q(), self.arm.qd()
        self.sim.set_joint_positions(self.robot, self.arm.joints, q)
        nearest = np.inf
        moving = set(range(self.arm.joints[1], self.sim.p.getNumJoints(self.robot, physicsClientId=self.sim.id)))
        for body in self.static_bodies:
            for c in self.sim.p.getClosestPoints(self.robot, body, distance=1.0, physicsClientId=self.sim.id):
                if c[3] in moving:
                    nearest = min(nearest, float(c[8]))
        self.sim.set_joint_positions(self.robot, self.arm.joints, saved, speeds)
        self.arm.command(self.arm.target, self.arm.target_velocity)
        return nearest
