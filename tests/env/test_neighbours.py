import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mixed_traffic.env.neighbours import find_neighbours, find_neighbours_all_pairs, lane_end_obstacles
from mixed_traffic.world.road import LaneEnd, Road

FIELDS = ("front", "front_gap", "rear", "rear_gap", "lane")


@st.composite
def traffic(draw):
    """A road (maybe with a lane drop) and vehicles on it: some at the same x, some alongside, some between lanes."""
    n_lanes = draw(st.integers(1, 4))
    ends = ()
    if n_lanes > 1 and draw(st.booleans()):
        ends = (LaneEnd(draw(st.sampled_from([0, n_lanes - 1])), draw(st.floats(10.0, 190.0))),)
    road = Road(length=200.0, n_lanes=n_lanes, lane_ends=ends)
    n = draw(st.integers(1, 12))
    # x from a few values (ties, vehicles alongside) or on a quarter-metre grid: exact distances, so
    # that "nearest" means the same in both (all pairs compares rounded |dx|, where two x closer than
    # its rounding tie; the sorted query orders them by x).
    xs = st.one_of(st.sampled_from([0.0, 10.0, 12.0, 50.0, 100.0]), st.integers(-40, 840).map(lambda k: k / 4))
    x = np.array(draw(st.lists(xs, min_size=n, max_size=n)))
    y = np.array(draw(st.lists(st.floats(-2.0, road.width + 2.0), min_size=n, max_size=n)))
    length = np.array(draw(st.lists(st.sampled_from([4.6, 0.2, 12.0]), min_size=n, max_size=n)))
    width = np.array(draw(st.lists(st.sampled_from([1.8, 0.5, 3.0]), min_size=n, max_size=n)))
    return road, x, y, length, width


@settings(max_examples=300, deadline=None)
@given(traffic())
def test_sorted_neighbour_query_agrees_with_all_pairs(case):
    road, x, y, length, width = case
    obstacles = lane_end_obstacles(road)
    fast = find_neighbours(x, y, length, width, road, obstacles)
    reference = find_neighbours_all_pairs(x, y, length, width, road, obstacles)
    for field in FIELDS:
        np.testing.assert_array_equal(getattr(fast, field), getattr(reference, field), err_msg=field)


def test_a_car_changing_lanes_leads_both_lanes_and_a_lane_end_stands_in_its_lane():
    road = Road(length=200.0, n_lanes=2, lane_ends=(LaneEnd(0, 120.0),))
    # 0: behind in lane 0; 1: across the lane line ahead of it; 2: behind in lane 1.
    x = np.array([10.0, 30.0, 20.0])
    y = np.array([1.75, 3.5, 5.25])
    length, width = np.full(3, 4.6), np.full(3, 1.8)
    nb = find_neighbours(x, y, length, width, road, lane_end_obstacles(road))
    assert nb.front[0] == [1, 2] and nb.front[2] == [1, 1]
    assert nb.front_gap[0][0] == 20.0 - 4.6
    assert nb.front[1] == [3, -1]  # the lane end (index n) ahead in lane 0 only
    assert nb.rear[1] == [0, 2]
