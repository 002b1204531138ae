"""The sensor-only controller on a moving belt: the ground-truth firewall, the TCP moving with the
belt while it grasps, both belt modes, spurious detections, and the throughput sweep."""

import json

import numpy as np
import pytest

import pipelines.belt_line as belt_line
from app.sim.online_trajectory import axis_limits, state_to_state
from graspdemo.cli import main
from pipelines.episode import Episode, run_episode
from pipelines.ground_truth import GroundTruthAccess
from pipelines.scenario import load_scenario

BELT_SPEED_TOL_MPS = 0.01  # the TCP's velocity during the close, against the belt's
MAX_FOLLOW_LAG_RAD = 0.05  # any axis's reading behind its command, at any step of an episode


@pytest.fixture(scope="module")
def short():
    return load_scenario("default").replace(detector="oracle").with_objects(2)


def test_ruckig_moves_reach_position_and_velocity_within_limits():
    v = np.radians([175.0, 175.0, 175.0, 250.0, 250.0, 360.0])
    limits = axis_limits(v, 0.25, 0.08)
    q1, qd1 = np.radians([90.0, 10.0, -20.0, 5.0, 5.0, 30.0]), np.array([0.2, 0.1, 0.0, 0.0, 0.0, 0.0])
    path = state_to_state(np.zeros(6), np.zeros(6), q1, qd1, limits, 1 / 240)
    np.testing.assert_allclose(path.positions[-1], q1, atol=1e-12)
    np.testing.assert_allclose(path.velocities[-1], qd1, atol=1e-12)
    assert np.all(np.abs(path.velocities) <= v * (1 + 1e-6))
    accel = np.diff(path.velocities, axis=0) * 240
    assert np.all(np.abs(accel) <= limits[1] * 1.05)
    stretched = state_to_state(np.zeros(6), np.zeros(6), q1, qd1, limits, 1 / 240, min_duration_s=2.0)
    assert stretched.duration_s == pytest.approx(2.0, abs=1 / 240)


def test_the_controller_reads_no_ground_truth(tmp_path):
    """With the world's ground-truth accessors refusing reads outside the task, an episode with the
    learned detector runs to the end: the controller decided from sensors alone."""
    scenario = load_scenario("default").with_objects(2)
    m = Episode(scenario, seed=1, out_dir=tmp_path, video=False, guard=True).run()
    assert m["finished"] and m["placed_correct"] == 2


def test_the_guard_refuses_a_ground_truth_read_outside_the_task(short):
    with belt_line.BeltLine(short.cell, np.random.default_rng(0), [], 0.5, "tracking", guard=True) as line:
        body = line.spawn("box", line.conveyor.pick_point[:2]).body
        with pytest.raises(GroundTruthAccess, match="object_pose"):
            line.object_pose(body)
        with pytest.raises(GroundTruthAccess, match="objects"):
            list(line.objects)
        with line.truth():
            assert line.object_pose(body).shape == (4, 4)


def test_the_tcp_moves_with_the_belt_while_the_fingers_close(short, tmp_path, monkeypatch):
    speeds = []
    on_close = belt_line.BeltLine.on_close

    def record_speed(self):
        import pybullet as p

        state = p.getLinkState(self.robot, self.arm.tcp_link, computeLinkVelocity=1, physicsClientId=self.sim.id)
        speeds.append(np.asarray(state[6]) - self.belt_speed_mps * self.conveyor.direction)
        on_close(self)

    monkeypatch.setattr(belt_line.BeltLine, "on_close", record_speed)
    m = run_episode(short, seed=0, out_dir=tmp_path, video=False)
    assert m["belt_mode"] == "tracking" and m["belt_stops"] == 0 and m["placed_correct"] == 2
    assert len(speeds) >= 2  # one close per attempt
    assert np.max(np.linalg.norm(speeds, axis=1)) < BELT_SPEED_TOL_MPS


@pytest.mark.parametrize("mode", ["tracking", "stop-and-go"])
def test_both_belt_modes_place_every_object(short, tmp_path, mode):
    m = run_episode(short.replace(belt={"mode": mode}), seed=2, out_dir=tmp_path, video=False)
    assert m["belt_mode"] == mode and m["placed_correct"] == 2 and m["missed"] == 0
    if mode == "stop-and-go":
        assert m["belt_stops"] >= 2  # the barrier stopped the belt for each object
    else:  # a frame after each pick, else one per FRAME_TRAVEL_M of belt travel (at most)
        from pipelines.tracking_controller import FRAME_TRAVEL_M

        travel = m["sim_s"] * short.belt.speed_mps
        assert 2 <= m["detector_frames"] <= len(m["attempts"]) + travel / FRAME_TRAVEL_M + 1
    assert all(a["result"] == "released" for a in m["attempts"] if a["body"] >= 0)
    # in both modes the jaws go in opened to the object's size plus a margin, not the full stroke
    from pipelines.pick_controller import JAW_CLEARANCE_M

    openings = [a["approach_opening_m"] for a in m["attempts"]]
    assert openings and all(JAW_CLEARANCE_M < o < 0.06 for o in openings)  # the stroke: 6 cm per finger


@pytest.mark.parametrize("mode", ["tracking", "stop-and-go"])
def test_the_joints_follow_their_command_in_both_modes(short, tmp_path, monkeypatch, mode):
    """Every move is within the axes' acceleration and jerk limits, so the motors keep up: a move
    the position control cannot follow overshoots (a swing home lagging 0.36 rad; an approach
    overshooting 30 cm and the fingers striking the belt beside the object)."""
    lags = []
    step = belt_line.BeltLine.step

    def watched_step(self, count=1):
        for _ in range(int(count)):
            step(self, 1)
            lags.append(float(np.max(np.abs(self.arm.q() - self.arm.target))))

    monkeypatch.setattr(belt_line.BeltLine, "step", watched_step)
    m = run_episode(short.replace(belt={"mode": mode}), seed=2, out_dir=tmp_path, video=False)
    assert m["placed_correct"] == 2
    assert max(lags) < MAX_FOLLOW_LAG_RAD


def test_stop_and_go_looks_again_when_the_barrier_is_blocked_and_no_track_explains_it(short, tmp_path,
                                                                                     monkeypatch):
    """A detector that scores every object 0.3, under the usual 0.5 threshold: the first look at
    each stop finds nothing, the second (pipelines/stop_and_go_controller.SECOND_LOOK_SCORE) finds
    the object at the barrier, and the cell picks it."""
    import dataclasses

    import pipelines.episode as episode
    from pipelines.stop_and_go_controller import SECOND_LOOK_SCORE

    assert SECOND_LOOK_SCORE < 0.3
    make = episode.make_detector

    class Unsure:
        def __init__(self, inner):
            self.inner, self.classes = inner, inner.classes

        def detect(self, frame, min_score=None):
            found = [dataclasses.replace(d, score=0.3) for d in self.inner.detect(frame)]
            return found if (0.5 if min_score is None else min_score) <= 0.3 else []

    monkeypatch.setattr(episode, "make_detector", lambda *args, **kwargs: Unsure(make(*args, **kwargs)))
    m = run_episode(short.replace(belt={"mode": "stop-and-go"}), seed=2, out_dir=tmp_path, video=False)
    assert m["placed_correct"] == 2 and m["missed"] == 0 and m["false_attempts"] == 0


def test_spurious_detections_are_attempted_or_rejected_and_cost_no_object(short, tmp_path):
    scenario = short.replace(faults={"spurious_detections_per_frame": 1.0}).with_objects(3)
    m = run_episode(scenario, seed=0, out_dir=tmp_path, video=False)
    assert m["placed_correct"] == 3 and m["missed"] == 0
    false = [a for a in m["attempts"] if a["closed"] and a["body"] < 0]
    assert m["false_attempts"] == len(false)
    assert all(a["result"] == "empty" for a in false)


def test_throughput_sweep_on_a_small_case(tmp_path, capsys):
    rc = main(["throughput", "--scenario", "default", "--detector", "oracle", "--objects", "2", "--rates",
               "600,1000", "--modes", "tracking", "--out", str(tmp_path), "--json"])
    assert rc == 0
    r = json.loads(capsys.readouterr().out)
    from pipelines.throughput import sustained

    # Two objects give one release interval: whether it meets the pace rule is the carry's spread
    # between the bins (a benchmark's 20 objects average it out); the sweep must apply the rule.
    points = r["points"]["tracking"]
    assert [p["arrival_per_hour"] for p in points] == [600.0, 1000.0]
    assert all(p["placed_rate"] == 1.0 and p["sustained"] == sustained(p, 0.99) for p in points)
    best = max((p for p in points if p["sustained"]), key=lambda p: p["arrival_per_hour"], default=None)
    assert r["tracking"]["arrival_per_hour"] == (None if best is None else best["arrival_per_hour"])
    assert (tmp_path / "default_throughput.png").stat().st_size > 1000


def test_a_rate_is_sustained_only_when_the_cell_places_at_its_pace():
    from pipelines.throughput import PACE_SHARE, sustained

    point = {"arrival_per_hour": 1200.0, "placed_rate": 1.0, "release_pace_per_hour": 1195.0}
    assert sustained(point, 0.99)
    assert not sustained({**point, "release_pace_per_hour": PACE_SHARE * 1200.0 - 1.0}, 0.99)  # falls behind
    assert not sustained({**point, "placed_rate": 0.98}, 0.99)  # keeps pace, loses objects
    assert not sustained({**point, "release_pace_per_hour": None}, 0.99)  # fewer than two placed


def test_an_arm_held_by_the_belt_is_freed_and_goes_home(tmp_path):
    """A joint-space move from a low drop behind the arm, run unchecked, pins the forearm against
    the belt's frame (the readings stay 1.5 rad off the command); the controller sees it in the
    joint readings, counts it and brings the arm home from where it stands."""
    from types import SimpleNamespace

    from pipelines.cell_interface import CellInterface, Encoder
    from pipelines.tracking_controller import BLOCKED_RAD, TrackingController

    scenario = load_scenario("household").replace(detector="oracle").with_objects(1)
    with belt_line.BeltLine(scenario.cell, np.random.default_rng(0), [], 0.5, "tracking") as line:
        cell = CellInterface(line, None, np.eye(4), Encoder(line, 0.0))
        log = SimpleNamespace(phase="", overlay=[], attempts=[], arm_freed=0)
        controller = TrackingController(scenario, cell, log)
        assert not controller.free_if_blocked()  # at home, as commanded
        q_drop = np.array([-1.83, 1.5, 0.66, 1.02, 1.16, -3.03])
        q_above = np.array([0.3, 0.62, -0.98, 2.47, 0.14, -0.54])
        line.arm.reset(q_drop)
        cell.arm.follow(state_to_state(q_drop, np.zeros(6), q_above, np.zeros(6), controller.limits,
                                       line.config.time_step_s), settle=False)
        line.step(60)
        assert np.max(np.abs(cell.arm.q() - cell.arm.target)) > BLOCKED_RAD  # held by the belt
        assert controller.free_if_blocked() and log.arm_freed == 1
        line.step(120)
        np.testing.assert_allclose(cell.arm.q(), cell.home_q, atol=0.02)
        assert line.arm_clearance(cell.arm.q()) > 0.0


def test_a_passed_object_keeps_its_id_until_the_scorer_has_recorded_it(short):
    """PyBullet hands a removed body's id to the next one spawned: an object that passed the window
    stays (unwatched) until the recorder has its row, so no newcomer's row takes its place."""
    with belt_line.BeltLine(short.cell, np.random.default_rng(0), [], 0.5, "tracking") as line:
        beyond = line.conveyor.pick_point[:2] + (belt_line.MISS_ALONG_M + 0.05) * line.conveyor.direction[:2]
        body = line.spawn("box", beyond).body
        line.step(120)
        assert line.passed == [body]
        line.step(10)
        assert line.passed == [body]  # reported once
        newcomer = line.spawn("box", line.conveyor.pick_point[:2]).body
        assert newcomer != body and line.serial(body) == 0 and line.serial(newcomer) == 1
        line.remove_passed()
        assert line.passed == []
        with line.truth():
            assert body not in line.objects and newcomer in line.objects


@pytest.mark.parametrize("name", ["default", "iiwa-7dof"])
def test_the_reach_map_follows_the_arm(name):
    """The IRB 4600 reaches a top-down grasp over the whole window, near and far side of the belt;
    the iiwa (0.8 m reach) loses the belt's far side downstream, so its tracks' windows end sooner."""
    from pipelines.cell_interface import CellInterface, Encoder
    from pipelines.pick_controller import ZONE_AHEAD_M, ZONE_BEHIND_M
    from pipelines.pick_planner import PickPlanner

    scenario = load_scenario(name).replace(detector="oracle").with_objects(1)
    with belt_line.BeltLine(scenario.cell, np.random.default_rng(0), [], 0.5, "tracking") as line:
        cell = CellInterface(line, None, np.eye(4), Encoder(line, 0.0))
        planner = PickPlanner(cell, scenario.grasp)
        near_sign = np.sign(cell.belt.across(np.zeros(3)))  # the robot's base lies on the near side
        near, far = (planner.reach_end_m(s * 0.15, -ZONE_BEHIND_M, ZONE_AHEAD_M) for s in (near_sign, -near_sign))
    if name == "default":
        assert near == far == pytest.approx(ZONE_AHEAD_M)
    else:
        assert -ZONE_BEHIND_M <= far < near and far < ZONE_AHEAD_M - 0.2


def test_encoder_noise_is_a_function_of_the_physics_step():
    """Reads within one step agree; the readings of a step do not depend on how often earlier
    steps were read (a controller that reads more perturbs nothing)."""
    from pipelines.cell_interface import Encoder

    class Line:
        steps, belt_travel_m, belt_speed_mps = 0, 1.0, 0.2

    def readings(extra_reads: int) -> list:
        line = Line()
        enc = Encoder(line, 0.002, (7, 1))
        out = []
        for step in range(20):
            line.steps = step
            first = enc.read()
            for _ in range(extra_reads * (step % 3)):
                assert enc.read() == first
            out.append(first)
        return out

    once, often = readings(0), readings(4)
    assert once == often
    travels = np.array([r[0] for r in once]) - 1.0
    assert np.std(travels) > 0.0005 and len(set(travels)) == 20


def test_the_fingers_narrow_for_the_next_object_only_once_the_released_one_has_dropped():
    """The intercept after a release: the preset to a narrower opening waits RELEASE_DROP_S from
    the release (the object let go falls clear of the pads first); a wider one, or one long after
    the release, is sent at once."""
    from app.sim.trajectory import JointPath
    from pipelines.tracking_controller import RELEASE_DROP_S, TrackingController

    class Cell:
        time_step_s = 1 / 240

        def __init__(self):
            self.time_s, self.log = 10.0, []
            self.arm = self

        def follow(self, path, settle=False):
            self.time_s += path.steps * self.time_step_s
            self.log.append(("follow", path.steps))

        def gripper_preset(self, opening_m):
            self.log.append(("preset", round(self.time_s, 6)))

    path = JointPath(np.zeros((240, 6)), np.zeros((240, 6)), 1 / 240)
    for released_at, opening, preset_at in ((10.0, 0.03, 10.0 + RELEASE_DROP_S), (10.0, 0.06, 10.0),
                                             (9.0, 0.03, 10.0)):
        ctl = TrackingController.__new__(TrackingController)
        ctl.cell = Cell()
        ctl.released_at_s, ctl.release_opening_m = released_at, 0.05
        ctl._intercept_presetting(path, opening)
        presets = [t for what, t in ctl.cell.log if what == "preset"]
        assert presets == [pytest.approx(preset_at, abs=1 / 240)], (released_at, opening)
        assert sum(n for what, n in ctl.cell.log if what == "follow") == 240


def test_the_belt_stops_for_a_track_only_a_standing_belt_leaves_catchable():
    """act(): no track can be caught on the running belt, one can on a standing belt (its follow
    would end past its window's end): the belt stops and that track is picked. Where none can be
    caught either way, the belt runs on."""
    from pipelines.tracking_controller import TrackingController

    class Cell:
        def __init__(self):
            self.belt_running, self.calls = True, []
            self.encoder = type("Encoder", (), {"read": staticmethod(lambda: (1.0, 0.2))})()
            self.belt = type("Belt", (), {"pick_point": np.zeros(3)})()

        def belt_stop(self):
            self.belt_running = False
            self.calls.append("stop")

        def belt_start(self):
            self.belt_running = True
            self.calls.append("start")

        def wait(self, steps):
            self.calls.append("wait")

    def act(catchable_standing: bool):
        ctl = TrackingController.__new__(TrackingController)
        ctl.cell = cell = Cell()
        ctl.arm_in_view, ctl.view_changed, ctl.frame_travel_m, ctl.at_home = True, False, 1.0, True
        ctl.intercept_s = 1.0
        ctl.tracks = type("Book", (), {"forget_passed": lambda *a: None})()
        ctl.free_if_blocked = lambda: False
        ctl._hold_the_line = lambda lead_s: None
        ctl._choose = lambda belt_stopped=False: plan if catchable_standing and (
            belt_stopped or not cell.belt_running) else None
        picked = []
        ctl._pick = lambda *p: picked.append(p)
        ctl.act()
        return cell, picked

    plan = ("track", "attempt", None, None, None, 0.0)
    cell, picked = act(catchable_standing=True)
    assert cell.calls == ["stop"] and picked == [plan] and not cell.belt_running
    cell, picked = act(catchable_standing=False)
    assert cell.calls == ["wait"] and picked == [] and cell.belt_running


def test_an_object_in_a_bin_without_a_row_is_found_for_the_scorer(short):
    """An object that reached a bin with no attempt of its own (lifted with a neighbour in one
    grasp) is found, to be scored where it lies, or in the bin a change carried it away in, by
    its spawn (its body id reused by a later object); one with a row, or one on the belt, is not."""
    with belt_line.BeltLine(short.cell, np.random.default_rng(0), [], 0.5, "tracking") as line:
        name, bin_geometry = next(iter(line.bins.items()))
        in_bin = line.spawn("box", np.asarray(bin_geometry.centre_xy_m), bottom_z=0.05).body
        on_belt = line.spawn("box", line.conveyor.pick_point[:2]).body
        line.step(240)
        serial = line.serial(in_bin)
        assert line.in_bins_unrecorded({}) == [serial]
        assert line.in_bins_unrecorded({serial: None}) == []
        assert on_belt in line.on_belt()
        line.request_bin_change(name)
        line.step(int(np.ceil(short.bins.changeover_s / line.config.time_step_s)) + 2)
        assert in_bin not in line.objects and line.emptied == {serial: name}
        later = line.spawn("cylinder", line.conveyor.pick_point[:2] + np.array([0.0, -0.3]))
        assert later.body == in_bin  # the removed box's id, now a cylinder's
        assert line.in_bins_unrecorded({}) == [serial]
        row = line.record(0, later.body, serial=serial)
        assert (row.body, row.true_class) == (in_bin, "box")
        assert line.record(1, later.body).true_class == "cylinder"
