"""The belt stop and the frame during a carry (pipelines/carry_watch.py), on a stub cell: the
controller's own decisions, isolated from the physics."""

from types import SimpleNamespace

import numpy as np
import pytest

from app.kinematics.robots import load_robot
from app.sim import pinhole
from app.sim.trajectory import JointPath
from pipelines.carry_watch import CarryWatch
from pipelines.cell_interface import BeltGeometry

DT = 1.0 / 240.0
WINDOW_END_M, INTERCEPT_S, FOLLOW_S = 0.4, 1.0, 0.8


class StubCell:
    """Time, belt travel and the arm's path advance together; the encoder reads exact travel."""

    def __init__(self, speed_mps):
        self.belt = BeltGeometry(np.array([0.9, 0.0, 0.8]), np.array([0.0, 1.0, 0.0]), np.array([-1.0, 0.0, 0.0]),
                                 0.6, 3.0, 0.0, speed_mps)
        self.time_step_s, self.time_s, self.travel_m, self.belt_running = DT, 0.0, 0.0, True
        self.chain = load_robot("irb4600")
        self.T_cam_base = np.linalg.inv(pinhole.look_at((0.9, 0.0, 2.6), (0.9, 0.0, 0.8), up=(0.0, 1.0, 0.0)))
        self.encoder = SimpleNamespace(read=self._read)
        self.arm = SimpleNamespace(follow=self._follow)
        self.reads, self.followed, self.stopped_at_m = 0, 0, None

    def _read(self):
        self.reads += 1
        return self.travel_m, self.belt.speed_mps if self.belt_running else 0.0

    def _follow(self, path, settle=False):
        self.followed += path.steps
        self.time_s += path.steps * DT
        if self.belt_running:
            self.travel_m += path.steps * DT * self.belt.speed_mps

    def belt_stop(self):
        self.belt_running, self.stopped_at_m = False, self.travel_m


class Watcher(CarryWatch):
    track_from_m = 0.7

    def __init__(self, cell):
        self.cell = cell
        self.view = (pinhole.intrinsics(320, 240, 50.0), (240, 320))
        self.view_start_m, self.frame_time_s, self.frame_travel_m = None, 0.0, 0.0
        self.intercept_s, self.view_changed = INTERCEPT_S, True
        self.log = SimpleNamespace(phase="carry", carry_frames=0)
        self.frames, self.decisions = [], []

    def observe(self):
        self.frames.append((self.cell.time_s, self.cell.travel_m))
        return self.cell.travel_m

    def _hold_the_line(self, lead_s):
        self.decisions.append(lead_s)

    def _follow_s(self):
        return FOLLOW_S

    def _nearest_window_end(self):
        return WINDOW_END_M


def carry(steps=960):
    positions = np.zeros((steps, 6))
    positions[:, 0] = np.linspace(0.0, np.pi, steps)  # in 4 s axis 1 turns the arm away from the belt
    return JointPath(positions, np.zeros_like(positions), DT)


def test_a_fast_belt_stops_in_time_and_a_frame_comes_once_the_arm_has_left_the_belt():
    cell = StubCell(speed_mps=0.5)
    watcher = Watcher(cell)
    watcher._follow_watching(carry())
    span = WINDOW_END_M - watcher.view_start_m
    # the belt ran as far as leaves an object that came into view after the last frame catchable
    assert cell.stopped_at_m == pytest.approx(span - 0.5 * (INTERCEPT_S + FOLLOW_S), abs=0.5 * DT + 1e-9)
    assert len(watcher.frames) == 1 and watcher.log.carry_frames == 1 and not watcher.view_changed
    frame_s, _ = watcher.frames[0]
    assert cell.stopped_at_m / 0.5 < frame_s < 4.0 and watcher.frame_time_s == frame_s  # later, in the carry
    assert watcher.decisions == [pytest.approx(4.0 - frame_s + INTERCEPT_S)]  # the rest of the carry, the intercept
    assert cell.followed == 960  # the whole path, in parts


def test_a_slow_belt_runs_on_and_the_encoder_is_not_read():
    cell = StubCell(speed_mps=0.05)
    watcher = Watcher(cell)
    watcher._follow_watching(carry())
    assert cell.belt_running and cell.stopped_at_m is None and not watcher.frames
    assert cell.reads == 0 and cell.followed == 960
