"""The controller's bin model (pipelines/bin_fill.py): the pattern fills the floor, then layers,
inside the walls and below the rim; the release height follows the pile; and in the simulated
cell a bin receives its whole capacity of the largest boxes without one leaving it."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipelines.bin_fill import DROP_M, GAP_M, RIM_CLEAR_M, RIM_MARGIN_M, TOP_BELOW_RIM_SHARE, WALL_MARGIN_M, BinFill

INNER, FLOOR, RIM = (0.46, 0.46), 0.02, 0.30


def fill_with(fill, footprint, height):
    placed = []
    while (p := fill.plan(footprint, height)) is not None:
        fill.commit(p, height)
        placed.append(p)
    return placed


def test_equal_boxes_fill_the_floor_row_by_row_then_the_next_layer():
    fill = BinFill((1.0, 2.0), INNER, FLOOR, RIM)
    side = math.hypot(0.08, 0.08)
    placed = fill_with(fill, side, 0.08)
    per_row = int((INNER[0] - 2 * WALL_MARGIN_M) // (side + GAP_M))
    per_layer = per_row * per_row
    layers = int((RIM - max(RIM_MARGIN_M, TOP_BELOW_RIM_SHARE * 0.08) - FLOOR + 1e-9) // 0.08)
    assert len(placed) == per_layer * layers == fill.capacity_for(side, 0.08)
    rests = [round(p.rest_z - FLOOR, 6) for p in placed]
    assert rests == sorted(rests)  # never a layer before the one below is complete
    assert rests[:per_layer] == [0.0] * per_layer
    first_layer = np.array([p.xy for p in placed[:per_layer]])
    apart = np.abs(first_layer[:, None] - first_layer[None]).max(axis=2) + np.eye(per_layer)
    assert np.min(apart) >= side + GAP_M - 1e-9


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0.04, 0.12), st.floats(0.03, 0.12)), min_size=1, max_size=60))
def test_any_sequence_stays_inside_the_walls_below_the_rim_and_never_overlaps_on_a_level(sizes):
    fill = BinFill((0.0, 0.0), INNER, FLOOR, RIM)
    placed = []
    for footprint, height in sizes:
        p = fill.plan(footprint, height)
        if p is None:
            continue
        half = footprint / 2
        assert np.all(np.abs(p.xy) + half <= np.array(INNER) / 2 - WALL_MARGIN_M + 1e-9)
        assert p.rest_z + height <= RIM - max(RIM_MARGIN_M, TOP_BELOW_RIM_SHARE * height) + 1e-9
        assert p.release_z == pytest.approx(max(p.rest_z + DROP_M, RIM + RIM_CLEAR_M))
        for q, q_size, q_height in placed:  # an object is never inside another one's volume
            apart = np.max(np.abs(p.xy - q.xy)) >= (footprint + q_size) / 2 - 1e-9
            assert apart or p.rest_z >= q.rest_z + q_height - 1e-9 or q.rest_z >= p.rest_z + height - 1e-9
        fill.commit(p, height)
        placed.append((p, footprint, height))


def test_capacity_limit_and_reset():
    fill = BinFill((0.0, 0.0), INNER, FLOOR, RIM, capacity=3)
    assert len(fill_with(fill, 0.06, 0.05)) == 3 and fill.count == 3
    fill.reset()
    assert fill.count == 0 and fill.plan(0.06, 0.05) is not None
    assert BinFill((0.0, 0.0), INNER, FLOOR, RIM).plan(0.5, 0.05) is None  # wider than the bin
    assert BinFill((0.0, 0.0), INNER, FLOOR, RIM).plan(0.05, 0.3) is None  # taller than the bin


def test_a_bin_receives_its_capacity_of_the_largest_boxes_without_one_leaving_it():
    from app.sim.config import CellConfig
    from app.sim.world import World

    rng = np.random.default_rng(4)
    with World(CellConfig(belt=None, classes=("box",)), rng) as world:
        b = world.bins["box"]
        fill = BinFill(b.centre_xy_m, b.inner_size_m, b.floor_height_m, b.rim_height_m)
        size, side = 0.08, 0.08  # the controller's footprint: the longer side of the measured top
        bodies = []
        while (p := fill.plan(side, size)) is not None:
            fill.commit(p, size)
            # Released as the controller does: the bottom at the release height, a small random turn.
            bodies.append(world.spawn("box", p.xy, float(rng.uniform(-0.5, 0.5)), bottom_z=p.release_z,
                                      size=(size, size, size), mass_kg=0.4).body)
            world.step(240)
        assert len(bodies) == fill.capacity_for(side, size) >= 30
        world.step(480)
        outside = [k for k, body in enumerate(bodies) if not b.contains(world.object_pose(body)[:3, 3])]
        assert outside == []
