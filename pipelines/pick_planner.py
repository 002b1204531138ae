"""Where the arm goes in a pick: the grasp pose it can reach on its home branch, and the carry.

Pure planning against the cell's static model (the chain, the belt's and bins' geometry, the
arm's collision check at a configuration): it moves nothing and reads no ground truth. The controller
(pipelines/pick_controller.py) executes what it returns.
"""

from __future__ import annotations

import numpy as np

from app.sim.gripper import FINGERTIP_BEYOND_TCP_M
from app.spatial import rot_z

# The top-down grasp across an object's top face (the primitives' grasp, and every object's when
# no planned grasp is reached) puts the TCP at most this far below the object's top. The wrist
# would allow app.jaw_boxes.WRIST_REACH_M; the primitive scenarios' figures are measured at this
# depth, which holds boxes and upright cylinders by their top 42 mm.
MAX_TCP_BELOW_TOP_M = 0.012
MIN_ARM_CLEARANCE_M = 0.01  # arm links to belt, bins and floor at the grasp configuration
YAW_STEP_RAD = np.radians(15.0)  # jaw-yaw continuation step of the grasp planning
CARRY_IK_STEP_M = 0.05  # continuation step of the drop pose's IK
CARRY_BELT_MARGIN_M = 0.15  # the held object stays lifted until the TCP is this far off the belt
JAW_MARGIN_M = 0.02  # open jaws this much wider than the side they close across (perception errors)
WIDTH_TIE_M = 1e-3  # closures this close in width count as equally narrow (the nearest to home wins)
# A continuation step whose solution moves any axis further than this has jumped to another IK
# branch: the step is refused.
MAX_JOINT_JUMP_RAD = 0.5
REACH_STEP_M = 0.05  # the reach map's grid along and across the belt
REACH_PROBE_HEIGHT_M = 0.06  # the object the reach map is probed with: this tall, gripped 3 cm below its top
MIN_APPROACH_COS = 0.5  # a planned approach is at most 60 deg from straight down (the planner keeps 45)


class PickPlanner:
    """Grasp and carry planning for one cell. ``cell``: the controller's
    :class:`~pipelines.cell_interface.CellInterface` (the chain, the arm's solver, the belt's
    geometry, the collision check against the static scenery); ``settings``: the scenario's
    [grasp] table (GraspSpec)."""

    def __init__(self, cell, settings):
        self.cell = cell
        self.settings = settings
        self._T_ready = None
        self._reach_ends: dict[tuple, float] = {}  # reach_end_m's (grid line, from, to) -> its end [m]

    def grasp_pose_from(self, T_base_tcp: np.ndarray, grasp) -> np.ndarray:
        """The perceived grasp pose ``T_base_tcp`` (4, 4) (where the object is now) with the finger
        tips kept above the belt and the wrist above the object's top (``grasp.top_z_m``)."""
        T = np.asarray(T_base_tcp, dtype=float).copy()
        floor_z = self.cell.belt.pick_point[2] + FINGERTIP_BEYOND_TCP_M + self.settings.fingertip_clearance_m
        T[2, 3] = max(T[2, 3], floor_z, grasp.top_z_m - MAX_TCP_BELOW_TOP_M)
        return T

    def plan(self, T_seen: np.ndarray, grasp, planned, rec):
        """(T_grasp, T_above, q_above) for an object whose top-down grasp is perceived at
        ``T_seen`` (where the object is now): the first of its ``planned`` grasps (each
        (T_top_down_to_tcp, width, family, opening), pipelines/perception.py) the arm reaches, else
        the top-down grasp's best jaw direction (:meth:`plan_grasp`). ``rec.jaw_opening_m``: the
        planned grasp's finger opening, NaN for the top-down one (the controller's own)."""
        for T_rel, width, family, opening in planned:
            Tg, Ta, q = self._plan_tilted(self.planned_pose(np.asarray(T_seen) @ T_rel), grasp, width, rec)
            if Tg is not None:
                rec.grasp_family, rec.jaw_opening_m = family, float(opening)
                return Tg, Ta, q
        rec.grasp_family, rec.jaw_opening_m = "", float("nan")
        return self.plan_grasp(self.grasp_pose_from(T_seen, grasp), grasp, rec)

    def planned_pose(self, T_base_tcp: np.ndarray) -> np.ndarray:
        """A planned grasp pose with the finger tips kept above the belt along its approach."""
        T = np.asarray(T_base_tcp, dtype=float).copy()
        floor_z = self.cell.belt.pick_point[2] + self.settings.fingertip_clearance_m
        T[2, 3] = max(T[2, 3], floor_z + FINGERTIP_BEYOND_TCP_M * max(-T[2, 2], 0.0))
        return T

    @staticmethod
    def above(Tg: np.ndarray, z_m: float) -> np.ndarray:
        """``Tg`` drawn back along its approach axis (its z) until the TCP is at height ``z_m``."""
        Ta = Tg.copy()
        back = (z_m - Tg[2, 3]) / max(-Tg[2, 2], MIN_APPROACH_COS)
        Ta[:3, 3] = Tg[:3, 3] - back * Tg[:3, 2]
        return Ta

    def _plan_tilted(self, T: np.ndarray, grasp, width_m: float, rec):
        """Like :meth:`plan_grasp` for a grasp planned on the cloud (any approach within the
        planner's tilt): the pose and its half turn about the approach axis (the jaw is
        symmetric), approached along that axis from the height the top-down grasp would use."""
        poses = []
        for turn in (0.0, np.pi):
            Tg = T.copy()
            Tg[:3, :3] = T[:3, :3] @ rot_z(turn)
            poses.append((Tg, width_m))
        return self._best_pose(T, grasp, poses, rec)

    def reach_end_m(self, across_m: float, from_m: float, to_m: float) -> float:
        """How far downstream of the pick line [m] (between ``from_m`` and ``to_m``) the arm still
        reaches a top-down grasp (home's jaw yaw, an object REACH_PROBE_HEIGHT_M tall) at
        ``across_m`` from the belt's centre line: the last reachable point of a REACH_STEP_M grid
        scanned downstream from ``from_m``, -inf when none is. Computed once per grid line (a few
        IK solves each) and kept: a long arm reaches the whole window, a short one (the iiwa, 0.8 m)
        only part of its far half."""
        line = round(across_m / REACH_STEP_M)
        key = (line, float(from_m), float(to_m))
        if key not in self._reach_ends:
            from types import SimpleNamespace

            from app.grasp import GraspPose

            belt = self.cell.belt
            T_home = self.cell.chain.forward(self.cell.home_q)
            end = -np.inf
            for along in np.arange(from_m, to_m + 1e-9, REACH_STEP_M):
                p = belt.pick_point + along * belt.direction + line * REACH_STEP_M * belt.lateral
                T = T_home.copy()
                T[:3, 3] = p + [0.0, 0.0, REACH_PROBE_HEIGHT_M - 0.03]
                grasp = GraspPose(T, T[:3, 3], float(p[2] + REACH_PROBE_HEIGHT_M), 0.05, 0.05, 1)
                rec = SimpleNamespace(ik_iterations=0, ik_position_error_m=0.0, ik_angle_error_rad=0.0,
                                      grasp_width_m=0.0)
                if self.plan_grasp(self.grasp_pose_from(T, grasp), grasp, rec)[0] is not None:
                    end = float(along)
                elif end > -np.inf:
                    break
            self._reach_ends[key] = end
        return self._reach_ends[key]

    def pick_ready_q(self) -> np.ndarray:
        """The reference every grasp is solved near: home (beside the pick zone, TCP down)."""
        q_home = np.array(self.cell.home_q)
        self._T_ready = self.cell.chain.forward(q_home)
        return q_home

    def plan_grasp(self, T: np.ndarray, grasp, rec):
        """(T_grasp, T_above, q_above) for the best of the equivalent jaw directions: the
        perceived one and its half turn (a parallel jaw is symmetric), and, when the object's
        length also fits between the open jaws with JAW_MARGIN_M to spare, the two quarter turns
        (the jaws across the long side). Each is kept if the arm clears the belt and bins at the
        grasp; the narrowest closure wins (across the short side: an object gripped across its
        length left the fingers far more often), then the one nearest home. (None, None, None)
        when none works.

        Each is reached by continuation: the home pose moved above the object (home's jaw yaw),
        then the jaw turned to its yaw in steps of at most YAW_STEP_RAD, every solve seeded from
        the last. The gripper hangs on axis 6 (the tool flange, tool0), so the turn is mostly
        axis 6's; along the home branch the jaw turns at least 150 deg each way at the pick
        point and 0.3-0.4 m around it (measured), so one of the perceived direction and its half
        turn is reached there. Solving a turned pose from home in one go could reach other
        branches (wrist flips whose carry flings the object out of the fingers)."""
        turns = [0.0, np.pi]
        if grasp.length_m + JAW_MARGIN_M <= 2 * self.cell.gripper_travel_m:
            turns += [np.pi / 2, -np.pi / 2]
        poses = []
        for turn in turns:
            Tg = T.copy()
            Tg[:3, :3] = rot_z(turn) @ T[:3, :3]
            poses.append((Tg, grasp.width_m if abs(np.sin(turn)) < 0.5 else grasp.length_m))
        return self._best_pose(T, grasp, poses, rec)

    def _best_pose(self, T: np.ndarray, grasp, poses, rec):
        """(T_grasp, T_above, q_above) for the best of ``poses`` ((T_grasp, width) each) that the
        arm reaches from the home pose moved above ``T`` (see plan_grasp), approached along each
        pose's own axis; (None, None, None) when none works."""
        arm = self.cell.arm
        q_ref = self.pick_ready_q()
        T_ready_above = self._T_ready.copy()
        T_ready_above[:3, 3] = [T[0, 3], T[1, 3], max(T[2, 3], grasp.top_z_m + FINGERTIP_BEYOND_TCP_M)
                                + self.settings.approach_height_m]
        ready = arm.solver.solve(T_ready_above, q_ref)
        rec.ik_iterations += int(ready.iterations)
        if not ready.success:
            return None, None, None
        yaw_ready = float(np.arctan2(self._T_ready[1, 0], self._T_ready[0, 0]))
        candidates = []
        for Tg, width in poses:
            Ta = self.above(Tg, T_ready_above[2, 3])  # the finger tips approach_height_m above the top
            dyaw = float(np.arctan2(Tg[1, 0], Tg[0, 0])) - yaw_ready
            dyaw = (dyaw + np.pi) % (2 * np.pi) - np.pi
            candidates.append((Tg, Ta, dyaw, width))
        options = []
        for continuation in (True, False):
            for Tg, Ta, dyaw, width in candidates:
                self._grasp_option(q_ref, ready.q, T_ready_above, width, Tg, Ta, dyaw, rec, options, continuation)
            if options:
                break
        if not options:
            return None, None, None
        narrowest = min(o[4] for o in options)
        _, Tg, Ta, ik, width = min(options, key=lambda o: (o[4] > narrowest + WIDTH_TIE_M, o[0]))
        rec.ik_position_error_m, rec.ik_angle_error_rad = float(ik.position_error_m), float(ik.angle_error_rad)
        rec.grasp_width_m = float(width)
        return Tg, Ta, ik.q

    def _grasp_option(self, q_ref, q_ready, T_ready_above, width, Tg, Ta, dyaw, rec, options,
                      continuation: bool) -> None:
        """Solve one jaw direction (see plan_grasp) and append it to ``options`` when it works.
        Without ``continuation`` (the fallback when no direction works along the home branch),
        the turned pose is solved straight from the home branch above the object; the carry then
        stays on whatever branch that reaches (it turns about axis 1, see carry_goal)."""
        arm = self.cell.arm
        q = np.asarray(q_ready, dtype=float)
        if continuation:
            for yaw in np.linspace(0.0, dyaw, 1 + max(1, int(np.ceil(abs(dyaw) / YAW_STEP_RAD))))[1:]:
                Tk = T_ready_above.copy()
                Tk[:3, :3] = rot_z(yaw) @ T_ready_above[:3, :3]
                ik_a = arm.solver.solve(Tk, q)
                rec.ik_iterations += int(ik_a.iterations)
                if not ik_a.success or np.max(np.abs(ik_a.q - q)) > 4 * YAW_STEP_RAD:
                    return
                q = ik_a.q
        ik_a = arm.solver.solve(Ta, q)  # the exact perceived orientation (a near-top-down pose)
        rec.ik_iterations += int(ik_a.iterations)
        if not ik_a.success:
            return
        ik_g = arm.solver.solve(Tg, ik_a.q)
        rec.ik_iterations += int(ik_g.iterations)
        if not ik_g.success or np.max(np.abs(ik_g.q - ik_a.q)) > MAX_JOINT_JUMP_RAD:
            return
        if self.cell.arm_clearance(ik_g.q) < MIN_ARM_CLEARANCE_M:
            return
        options.append((float(np.max(np.abs(ik_a.q - q_ref))), Tg, Ta, ik_a, width))


    def carry_path(self, q_start, q_goal, waypoints: int = 48):
        """Joint path to the bin that keeps the held object at its lifted height while it is over
        the belt: axis 1 turns evenly along the path, the other axes (which lower the TCP to the
        drop height) wait until the TCP has left the belt's footprint by CARRY_BELT_MARGIN_M, then
        blend in (smoothstep). A straight joint move lowered the object during the whole turn and
        swept it through the next objects coming down the belt. One quintic time scaling over the
        path, as fast as the axis limits allow (axis 1's turn sets it)."""
        from app.sim.trajectory import waypoint_path

        arm = self.cell.arm
        q0, q1 = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
        for s in np.linspace(0.0, 1.0, 97):
            q = q0.copy()
            q[0] += s * (q1[0] - q0[0])
            if not self.cell.belt.over(self.cell.chain.forward(q)[:3, 3], CARRY_BELT_MARGIN_M):
                s_clear = float(s)
                break
        else:
            s_clear = 0.0  # the bin itself is over the belt: nothing to keep clear of
        S = np.linspace(0.0, 1.0, waypoints + 1)
        u = np.clip((S - s_clear) / max(1e-9, 1.0 - s_clear), 0.0, 1.0)
        blend = u * u * (3.0 - 2.0 * u)
        W = q0 + blend[:, None] * (q1 - q0)
        W[:, 0] = q0[0] + S * (q1[0] - q0[0])
        return waypoint_path(W, arm.velocity_limits, self.cell.time_step_s, 0.0, arm.config.speed_fraction)

    def carry_goal(self, drop_point) -> tuple[np.ndarray | None, str]:
        """Joints that put the TCP at ``drop_point`` (3,) [m], on the branch the arm is on: the
        current pose turned about axis 1 towards the bin (same orientation relative to the arm,
        so the wrist hardly moves), then moved over the bin at that height and down to the drop
        point in CARRY_IK_STEP_M steps, each solve seeded from the last; where the branch cannot go
        down all the way (the wrist meets a limit), it releases from the lowest point it reached
        over the bin. Solving the drop pose from the lifted joints alone (or from the turned joints
        in one go) reached other branches (wrist turns of up to 4.6 rad: objects flung out of the
        fingers, and 1.8-2.0 s carries)."""
        arm = self.cell.arm
        q_now = arm.target.copy()
        frames, T_now = self.cell.chain.joint_frames(q_now)
        axis_xy = frames[0][:2, 3]
        drop = np.asarray(drop_point, dtype=float)
        turn = (np.arctan2(drop[1] - axis_xy[1], drop[0] - axis_xy[0])
                - np.arctan2(T_now[1, 3] - axis_xy[1], T_now[0, 3] - axis_xy[0]))
        turn = float((turn + np.pi) % (2 * np.pi) - np.pi)
        T_goal = np.eye(4)
        T_goal[:3, :3] = rot_z(turn) @ T_now[:3, :3]
        T_goal[:3, 3] = drop
        seeds = []
        for k in (0.0, -2 * np.pi, 2 * np.pi):  # axis 1 may have to go the long way round its limits
            seed = q_now.copy()
            seed[0] += turn + k
            if self.cell.chain.lower[0] <= seed[0] <= self.cell.chain.upper[0]:
                seeds.append(seed)
        start = (T_goal[:3, :3] @ T_now[:3, :3].T) @ (T_now[:3, 3] - np.array([*axis_xy, 0.0]))
        start += np.array([*axis_xy, 0.0])  # the TCP turned with axis 1: what each seed reaches exactly
        above = np.array([drop[0], drop[1], max(start[2], drop[2])])
        def segment(a, b) -> list[np.ndarray]:  # points every CARRY_IK_STEP_M at most, a excluded, b included
            n = max(1, int(np.ceil(np.linalg.norm(b - a) / CARRY_IK_STEP_M)))
            return [a + k / n * (b - a) for k in range(1, n + 1)]

        points = segment(start, above)
        across = len(points)  # the first `across` points bring the TCP over the bin at the lifted height
        points += segment(above, drop)
        for seed in seeds:
            q, reached = seed, 0
            for point in points:
                T_k = T_goal.copy()
                T_k[:3, 3] = point
                result = arm.solver.solve(T_k, q)
                if not result.success or np.max(np.abs(result.q - q)) > MAX_JOINT_JUMP_RAD:
                    break
                q, reached = result.q, reached + 1
            # Over the bin (down to the drop point, or as low as this branch reaches), the arm clear of
            # the scenery there (an elbow swung into the belt would be blocked by it).
            if reached >= across and self.cell.arm_clearance(q) >= 0.0:
                return q, ""
        return None, "IK: no collision-free solution over the bin on the arm's branch"

