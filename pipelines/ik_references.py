"""External IK references for the benchmark: TRAC-IK (pytracik) and PyBullet's iterated IK.

Both need a URDF. TRAC-IK (KDL) mishandles a root link that carries inertia, so when the chain's
base is the URDF's root it gets a copy of the URDF with a massless root link added above it;
when the base already has a parent (a ``world`` link, as in the ROS UR5 URDF) the copy is left
with its own root, since a second root would make KDL refuse the tree. ``safety_controller``
soft limits are removed (KDL otherwise reads them as zero-width limits for pybullet_data's Panda).
Both references' answers for unbounded (continuous) joints are reported as the equivalent angle
nearest the seed, like the production solver's.
"""

from __future__ import annotations

import re
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from app.ik.result import IKResult, make_result

IK_ROOT = "ik_bench_root"


def _has_parent_joint(text: str, link: str) -> bool:
    root = ET.fromstring(text)
    return any(child.get("link") == link for child in root.findall("joint/child"))


def kdl_friendly_urdf(urdf: Path, base_link: str, out_dir: Path) -> tuple[Path, str]:
    """(path of the KDL copy of ``urdf``, the link TRAC-IK's chain starts from)."""
    text = Path(urdf).read_text()
    text = re.sub(r"<safety_controller[^>]*/>", "", text)
    path = Path(out_dir) / f"{Path(urdf).stem}_kdl.urdf"
    if _has_parent_joint(text, base_link):
        path.write_text(text)
        return path, base_link
    root = (f'<link name="{IK_ROOT}"/><joint name="{IK_ROOT}_joint" type="fixed">'
            f'<parent link="{IK_ROOT}"/><child link="{base_link}"/></joint>')
    text, count = re.subn(r"(<robot\b[^>]*>)", lambda m: m.group(1) + root, text, count=1)
    if count != 1:
        raise ValueError(f"{urdf}: no <robot> element found")
    path.write_text(text)
    return path, IK_ROOT


class TracIKReference:
    """TRAC-IK on the chain ``base_link`` -> ``tip_link`` of a URDF, at its own tolerance."""

    name = "trac-ik"

    def __init__(self, chain, urdf: Path, timeout_s: float = 0.005, epsilon: float = 1e-5):
        from trac_ik import TracIK

        self.chain = chain
        self.epsilon = epsilon
        self._tmp = tempfile.TemporaryDirectory()
        path, base = kdl_friendly_urdf(urdf, chain.base_link, Path(self._tmp.name))
        self._ik = TracIK(base, chain.tip_link, str(path), timeout=timeout_s, epsilon=epsilon,
                          solver_type="Speed")
        if self._ik.dof != chain.dof:
            raise ValueError(f"trac-ik: chain has {self._ik.dof} joints, expected {chain.dof}")

    def solve(self, T_target: np.ndarray, seed: np.ndarray) -> IKResult:
        q = self._ik.ik(T_target[:3, 3], T_target[:3, :3], seed)
        ok = q is not None
        self.last_claimed = ok
        q = self.chain.wrap_unbounded(q, seed) if ok else np.asarray(seed, dtype=float)
        # Judged on the common measures at its own epsilon, like every other solver.
        return make_result(self.name, self.chain, T_target, q, 0, self.epsilon, self.epsilon) if ok else \
            make_result(self.name, self.chain, T_target, q, 0, -1.0, -1.0)


def kinematic_copy_urdf(urdf: Path, out_dir: Path) -> Path:
    """The URDF with every centre of mass moved to its link origin (kinematics unchanged).

    PyBullet's inverse-dynamics tree, which calculateInverseKinematics builds, rejects a link
    whose COM offset, once rotated into the joint frame, leaves the inertia asymmetric by 1e-15
    (b3Error "invalid inertia tensor"); IK is purely kinematic, so the copy is equivalent.
    """
    text = re.sub(r'(<inertial>\s*<origin\s+xyz=")[^"]*"', r'\g<1>0 0 0"', Path(urdf).read_text())
    # Geometry is irrelevant to IK, and its relative mesh paths would not resolve from the copy.
    text = re.sub(r"<(visual|collision)\b.*?</\1>", "", text, flags=re.DOTALL)
    path = Path(out_dir) / f"{Path(urdf).stem}_kinematic.urdf"
    path.write_text(text)
    return path


class PyBulletReference:
    """PyBullet's ``calculateInverseKinematics``, iterated the way its users do: solve, set the
    joints, re-read the pose, repeat until the pose error is below tolerance or the budget ends."""

    name = "pybullet"

    def __init__(self, chain, urdf: Path, client, max_iterations: int = 200):
        self.chain = chain
        self.client = client
        self.max_iterations = max_iterations
        self._tmp = tempfile.TemporaryDirectory()
        self.body = client.load_urdf(kinematic_copy_urdf(urdf, Path(self._tmp.name)), fixed_base=True)
        info = client.joint_indices(self.body)
        self.joint_ids = [info[name] for name in chain.joint_names]
        self.movable = client.movable_joint_indices(self.body)
        self.tip_id = client.link_index(self.body, chain.tip_link)
        # The chain's poses are in its base frame; PyBullet's in the frame of the URDF's root.
        # The base sits above every chain joint, so its pose does not move during a solve.
        base_id = client.link_index(self.body, chain.base_link)
        self.T_world_base = np.eye(4) if base_id == -1 else client.link_pose(self.body, base_id)
        self.T_base_world = np.linalg.inv(self.T_world_base)
        lo, hi = chain.sampling_limits()
        order = {j: k for k, j in enumerate(self.joint_ids)}
        # PyBullet wants one limit entry per movable joint of the whole body.
        self.lower = [float(lo[order[j]]) if j in order else -10.0 for j in self.movable]
        self.upper = [float(hi[order[j]]) if j in order else 10.0 for j in self.movable]
        self.ranges = [u - lw for u, lw in zip(self.upper, self.lower)]
        self.index_in_movable = [self.movable.index(j) for j in self.joint_ids]

    def solve(self, T_target: np.ndarray, seed: np.ndarray, tolerance: float = 1e-5) -> IKResult:
        from app.ik.result import converged

        T_world_target = self.T_world_base @ T_target
        pos = T_world_target[:3, 3].tolist()
        quat = self.client.matrix_to_quaternion(T_world_target[:3, :3])
        q = np.asarray(seed, dtype=float).copy()
        it = 0
        for it in range(1, self.max_iterations + 1):
            self.client.set_joint_positions(self.body, self.joint_ids, q)
            T = self.T_base_world @ self.client.link_pose(self.body, self.tip_id)
            if converged(T_target, T, tolerance):
                it -= 1
                break
            rest = [0.0] * len(self.movable)
            for k, m in enumerate(self.index_in_movable):
                rest[m] = q[k]
            sol = self.client.inverse_kinematics(self.body, self.tip_id, pos, quat, self.lower, self.upper,
                                                 self.ranges, rest)
            q = np.array([sol[m] for m in self.index_in_movable])
        q = self.chain.wrap_unbounded(q, seed)
        return make_result(self.name, self.chain, T_target, q, it, tolerance, tolerance)
