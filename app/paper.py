"""The seed paper's published inputs and results, in one place (strings keep the printed precision).

*Extrinsic camera calibration and inverse kinematics calculation through root finding problem*:
eq. 48 (the IK target of Figure 7), Table-2 (four sphere centres in both frames) with its results
(eqs. 44-47), and Table-3 (eq. 38 norms of the two IK methods in the paper's simulator).
"""

from __future__ import annotations

import numpy as np

from app.spatial import nearest_rotation

# The paper's eq. 48 target; its rotation block is printed to 3 digits, so it is projected onto SO(3).
EQ48 = np.array([[0.707, -0.707, 0.0, -1.2], [0.707, 0.707, 0.0, -0.041], [0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 0.0, 1.0]])


def eq48_target() -> np.ndarray:
    """Eq. 48 with its 3-digit rotation block projected onto SO(3) (the Figure 7 target)."""
    T = EQ48.copy()
    T[:3, :3] = nearest_rotation(T[:3, :3])
    return T


def eq48_target_sqrt_half() -> np.ndarray:
    """Eq. 48 with every 0.707 read as 1/sqrt(2): the same pose, at most 1.1e-16 from :func:`eq48_target`."""
    c = np.sqrt(0.5)
    T = EQ48.copy()
    T[:3, :3] = [[c, -c, 0.0], [c, c, 0.0], [0.0, 0.0, 1.0]]
    return T


# Table-2, as printed (strings keep the printed precision). Rows p0..p3; metres.
TABLE2_BASE = [
    ["-16.42e-3", "-0.733", "2.576"],
    ["-24.66e-3", "0.563", "4.042"],
    ["-22.97e-3", "0.884", "2.904"],
    ["-1.121", "-0.915", "2.621"],
]
TABLE2_CAM = [
    ["-1.498", "-41.45e-3", "2.04"],
    ["0.405", "-49.69e-3", "1.591"],
    ["15.05e-3", "-48.009e-3", "2.708"],
    ["-1.621", "-1.146", "1.907"],
]
# The paper's printed results of eqs. 44-47.
TABLE2_RESULTS = {
    "eq44_X": [
        ["-8.24e-3", "1.297", "1.466"],
        ["-6.55e-3", "1.618", "0.328"],
        ["-1.104", "-0.1816", "45.53e-3"],
    ],
    "eq44_Yx": ["1.903", "1.513", "-0.1226"],
    "eq45_Yy": ["-8.24e-3", "-6.551e-3", "-1.104"],
    "eq46_i_r": ["6.74e-9", "0.819", "0.5735"],
    "eq46_j_r": ["0.999", "2.152e-9", "1.507e-9"],
    "eq47_T_cam_base": [
        ["6.7e-9", "0.819", "0.573", "-2.375"],
        ["1", "-5.5e-9", "-3.86e-9", "-25.03e-3"],
        ["2.1e-14", "0.5735", "-0.819", "4.58"],
    ],
}
PAPER_REPORTED_METRIC = 1.788e-7  # eq. 47 against the simulator's matrix (not printed in the paper)

# The paper's Table-3 (eq. 38 norm, Coppelia's gripper pose against the desired one).
PAPER_TABLE3 = {
    "conventional": [78.9e-3, 93.03e-3, 3.02e-3, 1.04e-3, 75.3e-3],
    "proposed": [2.26e-5, 2.568e-5, 7.81e-5, 4.18e-5, 2.1e-4],
}
