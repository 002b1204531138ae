"""The arm's wrist behind the TCP: the grasp planner's keep-out depth (app.jaw_boxes.WRIST_REACH_M)
against the real link geometry in PyBullet, over the pick zone, jaw yaws and tilted approaches."""

import numpy as np
import pytest

from app import jaw_boxes
from app.sim import BeltConfig, CellConfig, World
from app.sim.arm import top_down_pose
from app.spatial import rot_x

ARM_LINKS = ("link3", "link4", "link5", "link6")  # what reaches down behind the tool
PROBE_HALF_M = 0.09  # the probe box's half-size across the tool axis: the widest object the jaws take


@pytest.fixture(scope="module")
def world():
    with World(CellConfig(belt=BeltConfig(speed_mps=0.0)), rng=np.random.default_rng(3)) as w:
        yield w


def _touches(world, T_tcp: np.ndarray, depth_m: float) -> bool:
    """Whether a box PROBE_HALF_M wide from the TCP back ``depth_m`` along the tool axis touches an arm link."""
    sim, body = world.sim, world.arm.body
    P, cid = sim.p, sim.id
    shape = P.createCollisionShape(P.GEOM_BOX, halfExtents=[PROBE_HALF_M, PROBE_HALF_M, depth_m / 2],
                                   physicsClientId=cid)
    centre = T_tcp[:3, 3] - T_tcp[:3, 2] * depth_m / 2
    probe = P.createMultiBody(0, shape, basePosition=centre.tolist(),
                              baseOrientation=sim.matrix_to_quaternion(T_tcp[:3, :3]), physicsClientId=cid)
    try:
        return any(P.getClosestPoints(body, probe, 0.0, linkIndexA=sim.link_index(body, name), physicsClientId=cid)
                   for name in ARM_LINKS)
    finally:
        P.removeBody(probe, physicsClientId=cid)


@pytest.mark.parametrize("along_m, across_m, yaw_rad, tilt_rad", [
    (0.0, 0.0, 0.0, 0.0), (-0.3, 0.2, 1.2, 0.0), (0.3, -0.2, 0.0, np.radians(35.0)), (0.0, 0.2, 2.5, np.radians(45.0)),
])
def test_the_wrist_stays_behind_the_planners_keep_out_depth(world, along_m, across_m, yaw_rad, tilt_rad):
    belt = world.conveyor
    point = belt.point(belt.config.pick_offset_m + along_m, across_m)
    T = top_down_pose([point[0], point[1], belt.config.top_height_m + 0.1], yaw_rad)
    T[:3, :3] = T[:3, :3] @ rot_x(tilt_rad)
    result = world.arm.solver.solve(T, world.config.arm.home_q)
    assert result.success
    world.arm.reset(result.q)
    T_tcp = world.arm.tcp_pose()
    assert np.allclose(T_tcp[:3, 3], T[:3, 3], atol=1e-3)
    keep_out = jaw_boxes.WRIST_REACH_M + jaw_boxes.PAD_MARGIN_M
    assert not _touches(world, T_tcp, keep_out + 0.005)  # the margin the planner's docs claim
    assert _touches(world, T_tcp, 0.06)  # the probe does find the wrist a little further back
