"""One owner for a PyBullet connection: DIRECT mode, a client id on every call, closed on exit.

Two clients in one process are independent physics servers; nothing here touches PyBullet's
implicit default client.
"""

from __future__ import annotations

import contextlib
import os
import pkgutil
import sys
from pathlib import Path

import numpy as np


@contextlib.contextmanager
def native_output_silenced():
    """Send C-level writes to stdout and stderr (PyBullet's build banner, the EGL plugin's device
    and vendor lines, URDF warnings) to /dev/null.

    PyBullet prints from C straight to file descriptors 1 and 2, which would corrupt ``--json``
    output and put its banner before a command's own first line; Python-level prints inside the
    block are flushed first and still go to the real streams after.
    """
    streams = []
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
        try:
            streams.append(stream.fileno())
        except (AttributeError, OSError, ValueError):  # captured (pytest): nothing to guard
            pass
    saved = [os.dup(fd) for fd in streams]
    try:
        with open(os.devnull, "w") as devnull:
            for fd in streams:
                os.dup2(devnull.fileno(), fd)
            try:
                yield
            finally:
                _flush_c_stdio()  # C's buffers still hold the banner; drop it here
                for fd, copy in zip(streams, saved):
                    os.dup2(copy, fd)
    finally:
        for copy in saved:
            os.close(copy)


def _flush_c_stdio() -> None:
    import ctypes

    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


class BulletClient:
    """A headless PyBullet physics server, opened and closed as a context manager.

    >>> with BulletClient() as sim:
    ...     body = sim.load_urdf("assets/urdf/irb4600.urdf", fixed_base=True)
    """

    def __init__(self, time_step_s: float = 1.0 / 240.0, gravity_mps2: float = -9.81):
        with native_output_silenced():
            import pybullet
            import pybullet_data

            self.p = pybullet
            self.id = pybullet.connect(pybullet.DIRECT)
        self.plugin_id: int | None = None
        if self.id < 0:
            raise RuntimeError("pybullet: could not open a DIRECT connection")
        self.time_step_s = time_step_s
        pybullet.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self.id)
        pybullet.setTimeStep(time_step_s, physicsClientId=self.id)
        pybullet.setGravity(0.0, 0.0, gravity_mps2, physicsClientId=self.id)
        pybullet.setRealTimeSimulation(0, physicsClientId=self.id)
        pybullet.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=self.id)

    # -- lifetime -------------------------------------------------------------------------
    def close(self) -> None:
        if self.id is not None and self.id >= 0:
            if self.p.isConnected(physicsClientId=self.id):
                with native_output_silenced():
                    if self.plugin_id is not None:
                        self.p.unloadPlugin(self.plugin_id, physicsClientId=self.id)
                    self.p.disconnect(physicsClientId=self.id)
            self.id = None
            self.plugin_id = None

    def __enter__(self) -> BulletClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def connected(self) -> bool:
        return self.id is not None and bool(self.p.isConnected(physicsClientId=self.id))

    # -- rendering ------------------------------------------------------------------------
    def load_egl_renderer(self) -> bool:
        """Load PyBullet's EGL renderer plugin if it ships with this build; True when it loaded.

        Must run before any body is loaded (bodies loaded earlier render blank through EGL).
        """
        if self.plugin_id is not None:
            return True
        if self.p.getNumBodies(physicsClientId=self.id) > 0:
            raise ValueError("egl renderer: load it before any body (this client already has bodies)")
        loader = pkgutil.get_loader("eglRenderer")
        if loader is None:
            return False
        # torchvision pulls in triton, whose bundled LLVM segfaults when imported after this plugin
        # (Mesa llvmpipe's LLVM) has loaded: import it first, so one process can render and detect.
        import torchvision  # noqa: F401
        with native_output_silenced():
            plugin = self.p.loadPlugin(loader.get_filename(), "_eglRendererPlugin", physicsClientId=self.id)
        if plugin < 0:
            return False
        self.plugin_id = plugin
        return True

    def step(self, count: int = 1) -> None:
        """Advance the physics by ``count`` fixed time steps."""
        for _ in range(int(count)):
            self.p.stepSimulation(physicsClientId=self.id)

    # -- bodies and joints ----------------------------------------------------------------
    def load_urdf(self, path: str | Path, base_position=(0.0, 0.0, 0.0), base_orientation=(0.0, 0.0, 0.0, 1.0),
                  fixed_base: bool = False, flags: int = 0, global_scaling: float = 1.0,
                  maximal_coordinates: bool = False) -> int:
        """``maximal_coordinates``: a one-link body as a plain rigid body (Bullet's btRigidBody)
        instead of a Featherstone multibody: a pile of them solves several times faster."""
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"urdf: file not found: {path}")
        with native_output_silenced():
            return self.p.loadURDF(str(path), list(base_position), list(base_orientation),
                                   useFixedBase=fixed_base, flags=flags, globalScaling=float(global_scaling),
                                   useMaximalCoordinates=maximal_coordinates, physicsClientId=self.id)

    def joint_indices(self, body: int) -> dict[str, int]:
        """Joint name -> joint index (PyBullet's joint index equals its child link index)."""
        n = self.p.getNumJoints(body, physicsClientId=self.id)
        return {self.p.getJointInfo(body, j, physicsClientId=self.id)[1].decode(): j for j in range(n)}

    def movable_joint_indices(self, body: int) -> list[int]:
        n = self.p.getNumJoints(body, physicsClientId=self.id)
        return [j for j in range(n)
                if self.p.getJointInfo(body, j, physicsClientId=self.id)[2] != self.p.JOINT_FIXED]

    def link_index(self, body: int, link_name: str) -> int:
        n = self.p.getNumJoints(body, physicsClientId=self.id)
        names = {}
        for j in range(n):
            names[self.p.getJointInfo(body, j, physicsClientId=self.id)[12].decode()] = j
        base = self.p.getBodyInfo(body, physicsClientId=self.id)[0].decode()
        if link_name == base:
            return -1
        if link_name not in names:
            raise ValueError(f"link: unknown name {link_name!r}; links are {[base, *names]}")
        return names[link_name]

    def set_joint_positions(self, body: int, joint_ids, q, qd=None) -> None:
        """Teleport joints (no dynamics): for kinematic checks and initial states; speeds ``qd``
        (default zero)."""
        speeds = [0.0] * len(q) if qd is None else qd
        for j, v, w in zip(joint_ids, q, speeds):
            self.p.resetJointState(body, j, float(v), float(w), physicsClientId=self.id)

    def link_pose(self, body: int, link: int) -> np.ndarray:
        """World pose (4, 4) of a link's URDF frame (not its centre of mass)."""
        if link == -1:
            pos, quat = self.p.getBasePositionAndOrientation(body, physicsClientId=self.id)
        else:
            state = self.p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=self.id)
            pos, quat = state[4], state[5]
        T = np.eye(4)
        T[:3, :3] = np.array(self.p.getMatrixFromQuaternion(quat, physicsClientId=self.id)).reshape(3, 3)
        T[:3, 3] = pos
        return T

    def matrix_to_quaternion(self, R: np.ndarray) -> list[float]:
        """(3, 3) rotation -> xyzw quaternion (PyBullet's order)."""
        from scipy.spatial.transform import Rotation

        return Rotation.from_matrix(np.asarray(R)).as_quat().tolist()

    def inverse_kinematics(self, body: int, link: int, position, quaternion, lower, upper, ranges, rest,
                           iterations: int = 100, threshold: float = 1e-12) -> tuple[float, ...]:
        return self.p.calculateInverseKinematics(
            body, link, position, quaternion, lowerLimits=lower, upperLimits=upper, jointRanges=ranges,
            restPoses=rest, maxNumIterations=iterations, residualThreshold=threshold, physicsClientId=self.id)
