"""Tracks in the belt frame: association across frames by belt travel, memory of what was given
up, objects that stop being seen, duplicates of a picked object."""

from collections import namedtuple

import numpy as np

from app.grasp import GraspPose
from pipelines.tracks import ASSOCIATION_M, FORGET_BEYOND_M, MAX_UNSEEN, TrackBook

Seen = namedtuple("Seen", "grasp class_name score")
DIRECTION = np.array([0.0, 1.0, 0.0])


def seen(x, y, cls="box", score=0.9) -> Seen:
    T = np.eye(4)
    T[:3, 3] = [x, y, 0.85]
    return Seen(GraspPose(T, T[:3, 3].copy(), 0.86, 0.05, 0.06, 300), cls, score)


def test_the_same_object_seen_after_belt_travel_is_one_track():
    book = TrackBook(DIRECTION)
    book.update([seen(1.0, -0.3)], travel_m=2.0)
    book.update([seen(1.0, -0.3 + 0.45 + 0.004, cls="cylinder")], travel_m=2.45)  # moved with the belt
    assert len(book.tracks) == 1
    track = book.tracks[0]
    assert track.detections == 2 and dict(track.votes) == {"box": 1, "cylinder": 1}
    np.testing.assert_allclose(track.T_base_tcp(3.0)[:3, 3], [1.0, -0.3 + 1.004, 0.85], atol=1e-12)


def test_a_detection_beyond_the_gate_starts_a_new_track():
    book = TrackBook(DIRECTION)
    book.update([seen(1.0, 0.0)], travel_m=0.0)
    book.update([seen(1.0, 0.0 + 0.2 + 1.5 * ASSOCIATION_M)], travel_m=0.2)
    assert len(book.tracks) == 2


def test_two_objects_of_one_frame_are_two_tracks_however_near_their_grasps():
    """Touching balls whose grasps a shared mask pulls within the gate: one track each, and the
    next frame's sightings go one to each, nearest first."""
    book = TrackBook(DIRECTION)
    near = 0.6 * ASSOCIATION_M
    book.update([seen(1.0, 0.0), seen(1.0 + near, 0.0)], travel_m=0.0)
    assert len(book.tracks) == 2 and all(t.detections == 1 for t in book.tracks)
    a, b = book.tracks
    book.update([seen(1.0 + near, 0.1), seen(1.0 + 0.1 * near, 0.1)], travel_m=0.1)
    assert len(book.tracks) == 2 and a.detections == 2 and b.detections == 2
    np.testing.assert_allclose(a.T_belt_tcp[:2, 3], [1.0 + 0.1 * near, 0.0], atol=1e-12)
    np.testing.assert_allclose(b.T_belt_tcp[:2, 3], [1.0 + near, 0.0], atol=1e-12)


def test_a_given_up_track_is_remembered_not_restarted():
    book = TrackBook(DIRECTION)
    book.update([seen(1.0, 0.0)], travel_m=0.0)
    book.tracks[0].state = "given_up"
    touched = book.update([seen(1.0, 0.1)], travel_m=0.1)
    assert touched == [] and len(book.tracks) == 1 and book.open_tracks() == []


def test_a_track_the_camera_should_see_but_does_not_is_lost():
    book = TrackBook(DIRECTION)
    book.update([seen(1.0, 0.0)], travel_m=0.0)
    for k in range(MAX_UNSEEN):
        assert book.open_tracks(), k
        book.update([], travel_m=0.01 * (k + 1), in_view=lambda T: True)
    assert book.open_tracks() == [] and book.tracks[0].state == "lost"
    book2 = TrackBook(DIRECTION)
    book2.update([seen(1.0, 0.0)], travel_m=0.0)
    for k in range(3 * MAX_UNSEEN):  # out of view: never counted as unseen
        book2.update([], travel_m=0.01 * (k + 1), in_view=lambda T: False)
    assert len(book2.open_tracks()) == 1


def test_neighbours_of_a_picked_track_wait_to_be_seen_again():
    book = TrackBook(DIRECTION)
    book.update([seen(1.0, 0.0), seen(1.0, 0.07), seen(1.0, 0.4)], travel_m=0.0)
    assert len(book.tracks) == 3
    book.tracks[0].state = "done"
    book.doubt_neighbours(book.tracks[0])
    assert [t.state for t in book.tracks] == ["done", "open", "open"]
    assert book.ready_tracks() == [book.tracks[2]]  # the near one waits for a new sighting
    # The next frame: the picked object is gone; the neighbour is seen again, moved with the belt.
    book.update([seen(1.0, 0.17), seen(1.0, 0.5)], travel_m=0.1)
    assert book.ready_tracks() == [book.tracks[1], book.tracks[2]]


def test_a_neighbour_cut_off_by_the_frame_is_seen_again_where_it_was_last_seen_whole():
    book = TrackBook(DIRECTION)
    book.update([seen(1.0, 0.0), seen(1.0, 0.07, cls="duck")], travel_m=0.0)
    whole = book.tracks[1].T_belt_tcp.copy()
    book.tracks[0].state = "done"
    book.doubt_neighbours(book.tracks[0])
    assert book.ready_tracks() == []
    # The next frame shows the neighbour at the frame's edge: its partial cloud's grasp 3 cm off
    # (towards the frame), labelled otherwise. A sighting, not a new pose; no track starts for
    # the other cut-off object, which no track is near.
    touched = book.update([], travel_m=0.3, in_view=lambda T: True,
                          partial=[seen(1.0, 0.37 - 0.03, cls="box"), seen(1.0, 0.9)])
    track = book.tracks[1]
    assert touched == [track] and book.ready_tracks() == [track] and len(book.tracks) == 2
    assert track.detections == 2 and track.unseen == 0 and dict(track.votes) == {"duck": 1}
    np.testing.assert_array_equal(track.T_belt_tcp, whole)
    # Seen neither whole nor cut off, where the camera should see it: it goes as before.
    for k in range(MAX_UNSEEN):
        book.update([], travel_m=0.31 + 0.01 * k, in_view=lambda T: True)
    assert track.state == "lost"


def test_a_track_of_the_picked_object_seen_elsewhere_is_lost_not_attempted():
    book = TrackBook(DIRECTION)
    book.update([seen(1.0, 0.0), seen(1.0, 0.08)], travel_m=0.0)  # one object, two tracks
    book.tracks[0].state = "done"
    book.doubt_neighbours(book.tracks[0])
    for k in range(MAX_UNSEEN):  # gone with the pick: never seen again
        assert book.ready_tracks() == []
        book.update([], travel_m=0.01 * (k + 1), in_view=lambda T: True)
    assert book.tracks[1].state == "lost"


def test_tracks_past_the_window_are_closed():
    book = TrackBook(DIRECTION)
    book.update([seen(1.0, 0.2)], travel_m=0.0)
    pick = np.array([1.0, 0.0, 0.8])
    book.forget_passed(travel_m=0.3, beyond_along_m=0.51, pick_point=pick)  # now 0.5 downstream
    assert book.tracks[0].state == "open"
    book.forget_passed(travel_m=0.32, beyond_along_m=0.51, pick_point=pick)
    assert book.tracks[0].state == "passed"


def test_closed_tracks_far_past_the_window_are_dropped_and_ids_keep_counting():
    book = TrackBook(DIRECTION)
    book.update([seen(1.0, 0.2)], travel_m=0.0)
    pick = np.array([1.0, 0.0, 0.8])
    book.forget_passed(travel_m=0.32, beyond_along_m=0.51, pick_point=pick)
    assert [t.state for t in book.tracks] == ["passed"]
    book.forget_passed(travel_m=0.32 + FORGET_BEYOND_M, beyond_along_m=0.51, pick_point=pick)
    assert book.tracks == []
    book.update([seen(1.0, 0.2)], travel_m=1.0)
    assert [t.id for t in book.tracks] == [1] and book.started == 2


def test_a_track_goes_to_the_most_voted_class_that_has_a_bin():
    book = TrackBook(DIRECTION)
    for cls in ("other", "cylinder", "other", "cylinder", "other"):
        book.update([seen(1.0, 0.2, cls)], travel_m=0.0)
    track = book.tracks[0]
    assert track.class_name == "other"
    assert track.class_among({"box", "cylinder"}) == "cylinder"
    assert track.class_among({"box", "cylinder", "other"}) == "other"
    assert track.class_among({"box"}) == "other"  # no vote for a sorted class: the vote stands


def test_a_grasp_that_closed_on_nothing_is_recognised_turned_or_nearby_not_beside_or_across():
    book = TrackBook(DIRECTION)
    book.update([seen(1.0, 0.0)], travel_m=0.0)
    track = book.tracks[0]
    failed = np.diag([1.0, -1.0, -1.0, 1.0])  # top-down, closing along base y
    failed[:3, 3] = [1.0, 0.0, 0.85]
    track.failed.append(failed)
    half_turn = failed @ np.diag([-1.0, -1.0, 1.0, 1.0])  # the same jaw turned about its approach
    half_turn[:3, 3] += [0.01, 0.01, 0.0]
    assert track.repeats_failure(half_turn)
    beside = failed.copy()
    beside[:3, 3] += [0.05, 0.0, 0.0]
    assert not track.repeats_failure(beside)
    c, s = np.cos(np.pi / 2), np.sin(np.pi / 2)
    across = failed @ np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])  # closing along x
    assert not track.repeats_failure(across)


def test_a_confirmed_track_that_failed_or_stood_beside_a_pick_is_tried_out_of_the_cameras_view():
    from types import SimpleNamespace

    from pipelines.tracking_controller import BLIND_RETRY_DETECTIONS, TrackingController

    book = TrackBook(DIRECTION)
    for k in range(BLIND_RETRY_DETECTIONS):
        book.update([seen(1.0, 0.0 + 0.1 * k)], travel_m=0.1 * k)
    track = book.tracks[0]
    track.retry_after = track.detections + 1
    unseen = SimpleNamespace(in_view=lambda T: False)  # downstream of the frame: no sighting can come
    in_view = SimpleNamespace(in_view=lambda T: True)
    retry = TrackingController._retry_blind
    assert retry(unseen, track, 0.2)  # a doubted neighbour the camera can no longer show
    assert not retry(in_view, track, 0.2)  # the next frame can show it: wait for it
    track.hemmed_in = True
    assert not retry(unseen, track, 0.2)  # a part seen beside its whole leaves with it
    track.failed.append(np.eye(4))
    assert retry(unseen, track, 0.2)
    assert not retry(in_view, track, 0.2)  # the next frame can show it: wait for it
    track.detections = BLIND_RETRY_DETECTIONS - 1
    assert not retry(unseen, track, 0.2)  # seen once: perhaps a phantom


def test_an_object_seen_where_one_was_picked_is_a_new_track():
    book = TrackBook(DIRECTION)
    book.update([seen(1.0, 0.0)], travel_m=0.0)
    book.tracks[0].state = "done"  # held when lifted: gone
    book.update([seen(1.0, 0.1 + 0.02)], travel_m=0.1)  # within the gate of where it was
    assert [t.state for t in book.tracks] == ["done", "open"]
    assert book.ready_tracks() == [book.tracks[1]]


def test_a_hemmed_in_track_waits_for_its_neighbour_and_leaves_with_it():
    Hemmed = namedtuple("Hemmed", "grasp class_name score hemmed_in")
    book = TrackBook(DIRECTION)
    handle = Hemmed(*seen(1.0, 0.06), True)  # no feasible grasp, its cloud touching the body's
    book.update([handle, seen(1.0, 0.0), seen(1.0, 0.4)], travel_m=0.0)
    part, body, far = book.tracks
    assert part.hemmed_in and book.deferred(part) and not book.deferred(body)
    assert book.ready_tracks() == [body, far]
    # Picked first, the body takes its handle along: the handle's track is never seen again.
    body.state = "done"
    book.doubt_neighbours(body)
    assert not book.deferred(part) and part not in book.ready_tracks()
    for k in range(MAX_UNSEEN):
        book.update([seen(1.0, 0.4 + 0.01 * (k + 1))], travel_m=0.01 * (k + 1), in_view=lambda T: True)
    assert part.state == "lost" and book.ready_tracks() == [far]


def test_hemmed_in_tracks_alone_or_side_by_side_are_not_deferred():
    Hemmed = namedtuple("Hemmed", "grasp class_name score hemmed_in")
    book = TrackBook(DIRECTION)
    book.update([Hemmed(*seen(1.0, 0.0), True), Hemmed(*seen(1.0, 0.06), True), Hemmed(*seen(1.0, 0.5), True)],
                travel_m=0.0)
    assert not any(book.deferred(t) for t in book.tracks) and book.ready_tracks() == book.tracks


def test_a_crowded_track_waits_for_a_neighbour_with_a_feasible_grasp():
    """No feasible grasp with a neighbour touching (the top-down fallback could push it off the
    belt): the neighbour first, then the crowded one once seen again, planned afresh."""
    Crowded = namedtuple("Crowded", "grasp class_name score crowded")
    book = TrackBook(DIRECTION)
    book.update([Crowded(*seen(1.0, 0.0), True), seen(1.0, 0.07), Crowded(*seen(1.0, 0.5), True)], travel_m=0.0)
    teddy, mug, alone = book.tracks
    assert book.deferred(teddy) and not book.deferred(mug) and not book.deferred(alone)
    assert book.ready_tracks() == [mug, alone]
    mug.state = "done"
    book.doubt_neighbours(mug)
    assert teddy not in book.ready_tracks()
    book.update([seen(1.0, 0.01), Crowded(*seen(1.0, 0.51), True)], travel_m=0.01)  # seen alone: feasible now
    assert not teddy.crowded and book.ready_tracks() == [teddy, alone]
    # Crowded side by side, neither with a feasible grasp: neither waits.
    book2 = TrackBook(DIRECTION)
    book2.update([Crowded(*seen(1.0, 0.0), True), Crowded(*seen(1.0, 0.07), True)], travel_m=0.0)
    assert not any(book2.deferred(t) for t in book2.tracks)

