"""The parallel-jaw gripper: two prismatic fingers kept symmetric by a gear constraint.

Closing drives both fingers inwards under velocity control with a force limit, so once they
meet an object they squeeze it with that force; opening is position control to full travel.
A grasp is judged from contacts: both finger pads touching the same body with at least
``contact_force_min_n`` of normal force each, and the fingers not closed on nothing.

The URDF gives the pads the Franka Panda's soft contact (stiffness 3e4 N/m, damping 1e3), tuned
for its ~20 N grip. At this gripper's 100 N the pads sink 3 mm and, measured, a 1 kg box crept
23 mm along the pads during a full-speed transfer. Stiffer pads (1e6 N/m, 2e3 N s/m) with a
stronger friction-anchor correction (the world's frictionERP = 0.8) bring that to about 1 mm.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from app.kinematics.urdf_export import GRIPPER
from app.sim.client import BulletClient
from app.sim.config import MAX_FINGER_FORCE_N, GripperConfig

# The finger tips reach this far past the TCP along the approach axis [m] (palm + finger - TCP depth).
FINGERTIP_BEYOND_TCP_M = GRIPPER.palm_size[2] + GRIPPER.finger_size[2] - GRIPPER.tcp_depth

CLOSED_EMPTY_M = 0.002  # finger opening below which a closed gripper holds nothing
PAD_STIFFNESS_N_PER_M = 1e6
PAD_DAMPING_N_S_PER_M = 2e3
SETTLED_SPEED_MPS = 1e-3
OPENING_TOLERANCE_M = 1e-4  # a finger move is done within this of its target opening
# Torsional friction of the pads, about the closing axis: what keeps an object gripped off its
# centre of mass from pivoting between the jaws during the carry (then wedging them at release).
# The URDF's 0.1 let boxes gripped 5-12 mm off-centre (depth noise) pivot; 0.5 halved those drops.
PAD_SPINNING_FRICTION = 0.5


@dataclass(frozen=True)
class GripResult:
    """After open/close: opening_m is each finger's travel from the centre line [m] (0..0.06);
    steps used; ``settled``: the fingers stopped (or reached their target) within the steps
    allowed; ``holding``: the body held (None if none), read from the contacts when asked (a
    simulator's answer, for tests and scoring; a controller has only the opening)."""

    opening_m: float
    steps: int
    held: Callable[[], int | None] = field(repr=False, compare=False, default=lambda: None)
    settled: bool = True

    @property
    def holding(self) -> int | None:
        return self.held()


class Gripper:
    def __init__(self, sim: BulletClient, body: int, config: GripperConfig, step: Callable[[], None]):
        self.sim = sim
        self.body = body
        self.config = config
        self._step = step
        index = sim.joint_indices(body)
        self.fingers = [index["finger_left_joint"], index["finger_right_joint"]]
        info = sim.p.getJointInfo(body, self.fingers[0], physicsClientId=sim.id)
        self.travel_m = float(info[9])
        p = sim.p
        for link in self.fingers:
            p.changeDynamics(body, link, contactStiffness=PAD_STIFFNESS_N_PER_M, contactDamping=PAD_DAMPING_N_S_PER_M,
                             frictionAnchor=1, spinningFriction=PAD_SPINNING_FRICTION, physicsClientId=sim.id)
        gear = p.createConstraint(body, self.fingers[0], body, self.fingers[1], p.JOINT_GEAR, [0, 1, 0],
                                  [0, 0, 0], [0, 0, 0], physicsClientId=sim.id)
        p.changeConstraint(gear, gearRatio=-1, erp=0.1, maxForce=50, physicsClientId=sim.id)
        self.gear = gear

    def opening(self) -> float:
        states = self.sim.p.getJointStates(self.body, self.fingers, physicsClientId=self.sim.id)
        return float(np.mean([s[0] for s in states]))

    def _speed(self) -> float:
        states = self.sim.p.getJointStates(self.body, self.fingers, physicsClientId=self.sim.id)
        return float(np.max(np.abs([s[1] for s in states])))

    def reset(self, opening_m: float | None = None) -> None:
        """Teleport the fingers (initial states) and hold them there."""
        q = self.travel_m if opening_m is None else float(opening_m)
        self.sim.set_joint_positions(self.body, self.fingers, [q, q])
        self._hold(q)

    def _hold(self, opening_m: float) -> None:
        p = self.sim.p
        p.setJointMotorControlArray(self.body, self.fingers, p.POSITION_CONTROL, targetPositions=[opening_m] * 2,
                                    forces=[self.config.force_n] * 2, physicsClientId=self.sim.id)

    def command_opening(self, opening_m: float) -> None:
        """Send the fingers towards ``opening_m`` [m] and return at once (they move while the
        world steps)."""
        p = self.sim.p
        target = float(np.clip(opening_m, 0.0, self.travel_m))
        p.setJointMotorControlArray(self.body, self.fingers, p.POSITION_CONTROL, targetPositions=[target] * 2,
                                    targetVelocities=[0.0, 0.0], forces=[self.config.force_n] * 2,
                                    physicsClientId=self.sim.id)

    def open(self, opening_m: float | None = None, clear_m: float | None = None) -> GripResult:
        """Open to ``opening_m`` (default full travel); waits at most ``max_steps``. With
        ``clear_m``, returns as soon as each finger has moved that far out (what it held is free)
        while the fingers go on to the target (``settled`` False until they are there).

        First the pads' contacts with what they touch are dropped for one step (a fresh contact
        set is built on the next): the persistent contact points from the closing, friction
        anchors included, can carry normals far off the jaw axis, even pointing into the held
        object, and then push the opening fingers closed with more than their force (measured:
        a box held square stayed between fingers pushing 100 N apart; docs/episodes.md).
        """
        target = self.travel_m if opening_m is None else float(np.clip(opening_m, 0.0, self.travel_m))
        clear_at = np.inf if clear_m is None else min(target, self.opening() + float(clear_m))
        p = self.sim.p
        p.setJointMotorControlArray(self.body, self.fingers, p.POSITION_CONTROL, targetPositions=[target] * 2,
                                    targetVelocities=[0.0, 0.0], forces=[self.config.force_n] * 2,
                                    physicsClientId=self.sim.id)
        touching = {(c[2], c[4], link) for link in self.fingers
                    for c in p.getContactPoints(bodyA=self.body, linkIndexA=link, physicsClientId=self.sim.id)
                    if c[2] != self.body}
        for body, other_link, link in touching:
            p.setCollisionFilterPair(self.body, body, link, other_link, 0, physicsClientId=self.sim.id)
        if touching:
            self._step()  # the fingers already on their way out
        for body, other_link, link in touching:
            p.setCollisionFilterPair(self.body, body, link, other_link, 1, physicsClientId=self.sim.id)
        for k in range(1, self.config.max_steps + 1):
            self._step()
            if abs(self.opening() - target) < OPENING_TOLERANCE_M and self._speed() < SETTLED_SPEED_MPS:
                return GripResult(self.opening(), k, self.held_body)
            if self.opening() >= clear_at - OPENING_TOLERANCE_M:
                return GripResult(self.opening(), k, self.held_body, settled=False)
        return GripResult(self.opening(), self.config.max_steps, self.held_body, settled=False)

    def close(self, force_n: float | None = None) -> GripResult:
        """Close with ``force_n`` per finger (default the config's) until the fingers stop
        (``settled`` False when they were still moving after ``max_steps``)."""
        force = self.config.force_n if force_n is None else float(force_n)
        if not 0 < force <= MAX_FINGER_FORCE_N:
            raise ValueError(f"gripper force_n: got {force!r}; expected a number in (0, {MAX_FINGER_FORCE_N}] N")
        p = self.sim.p
        p.setJointMotorControlArray(self.body, self.fingers, p.VELOCITY_CONTROL,
                                    targetVelocities=[-self.config.speed_mps] * 2, forces=[force] * 2,
                                    physicsClientId=self.sim.id)
        moving_started = False
        for k in range(1, self.config.max_steps + 1):
            self._step()
            speed = self._speed()
            moving_started = moving_started or speed > 10 * SETTLED_SPEED_MPS
            if (moving_started and speed < SETTLED_SPEED_MPS) or self.opening() <= 1e-4:
                return GripResult(self.opening(), k, self.held_body)
        return GripResult(self.opening(), self.config.max_steps, self.held_body, settled=False)

    def finger_contacts(self, body: int) -> tuple[float, float]:
        """Total normal force [N] of each finger (left, right) on ``body``."""
        forces = []
        for link in self.fingers:
            contacts = self.sim.p.getContactPoints(bodyA=self.body, bodyB=body, linkIndexA=link,
                                                   physicsClientId=self.sim.id)
            forces.append(float(sum(c[9] for c in contacts)))
        return forces[0], forces[1]

    def held_body(self) -> int | None:
        """The body both fingers press on (the lowest id if several), or None."""
        if self.opening() < CLOSED_EMPTY_M:
            return None
        touching = [set(), set()]
        for side, link in enumerate(self.fingers):
            for c in self.sim.p.getContactPoints(bodyA=self.body, linkIndexA=link, physicsClientId=self.sim.id):
                if c[2] != self.body and c[9] >= self.config.contact_force_min_n:
                    touching[side].add(c[2])
        both = sorted(touching[0] & touching[1])
        return both[0] if both else None

    def holding(self, body: int) -> bool:
        return self.held_body() == body
