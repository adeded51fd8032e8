"""Hand-checked tests of obstacles and ground path planning (SPEC section 3)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from mhmr_common import rng as rngs
from mhmr_world.core.terrain import GridPlanner, cell_of, make_obstacles

SQRT2 = math.sqrt(2.0)


class ScriptedRng:
    """Stands in for a numpy Generator: ``integers`` returns scripted pairs in order."""

    def __init__(self, pairs):
        self.pairs = list(pairs)
        self.calls = []

    def integers(self, lo, hi, size):
        assert size == 2
        self.calls.append((lo, hi))
        v = self.pairs.pop(0)
        assert lo <= v[0] < hi and lo <= v[1] < hi, (v, lo, hi)
        return np.array(v)


# ---------------------------------------------------------------- cell_of

@pytest.mark.parametrize("x, y, expected", [
    (0.0, 0.0, (0, 0)), (0.99, 0.0, (0, 0)), (1.0, 0.0, (0, 1)),  # col = floor(x / 1 m)
    (3.5, 7.2, (7, 3)),                                            # (row = y, col = x)
    (10.0, 10.0, (9, 9)), (-0.5, 12.0, (9, 0)),                    # clamped to the 10x10 map
])
def test_cell_of(x, y, expected):
    assert cell_of(x, y, 1.0, 10) == expected


def test_cell_of_with_coarser_resolution():
    # 2 m cells: x 5.0 -> col 2, y 3.9 -> row 1
    assert cell_of(5.0, 3.9, 2.0, 50) == (1, 2)


# ---------------------------------------------------------------- make_obstacles

def test_no_obstacles_when_fraction_is_zero():
    grid = make_obstacles(ScriptedRng([]), 10, 0.0, 1, 3, (0, 0, 2, 2))
    assert grid.shape == (10, 10) and not grid.any()


def test_scripted_rectangles_and_pocket_filling():
    # four rectangles (w, h), (cx, cy) ring the free cell (row 6, col 6):
    #   3x1 at (5,5): row 5 cols 5-7;  3x1 at (5,7): row 7 cols 5-7
    #   1x1 at (5,6): row 6 col 5;     1x1 at (7,6): row 6 col 7
    # 3 + 3 + 1 + 1 = 8 cells = 0.08 * 100 -> the loop stops after the 4th
    rng = ScriptedRng([(3, 1), (5, 5), (3, 1), (5, 7), (1, 1), (5, 6), (1, 1), (7, 6)])
    grid = make_obstacles(rng, 10, 0.08, 1, 3, (0, 0, 2, 2))
    assert rng.pairs == []  # exactly 4 rectangles drawn
    # sizes drawn from [min, max + 1) = [1, 4), positions from [0, cells) = [0, 10)
    assert rng.calls == [(1, 4), (0, 10)] * 4
    # (6, 6) is a 4-connected pocket cut off from the start box: it is filled -> 8 + 1 = 9
    assert grid[6, 6]
    assert grid.sum() == 9
    expected = np.zeros((10, 10), dtype=bool)
    expected[5, 5:8] = expected[7, 5:8] = expected[6, 5:8] = True
    assert (grid == expected).all()


def test_start_box_is_cleared_of_rectangles():
    # one 3x1 rectangle at (0,0) covers row 0, cols 0-2; the keep-free box x,y in [0,2)
    # clears cols 0-1 -> 3 - 2 = 1 cell left; target 0.01 * 100 = 1 -> the loop stops
    rng = ScriptedRng([(3, 1), (0, 0)])
    grid = make_obstacles(rng, 10, 0.01, 1, 3, (0, 0, 2, 2))
    assert not grid[0:2, 0:2].any()
    assert grid.sum() == 1 and grid[0, 2]


def test_ring_around_start_box_fills_everything_outside():
    # a 3x3 rectangle at (0,0) minus the 2x2 box leaves an L of 5 cells that walls the box in:
    # all 100 - 4 - 5 = 91 cells outside it are unreachable pockets, filled -> 96 blocked
    rng = ScriptedRng([(3, 3), (0, 0)])
    grid = make_obstacles(rng, 10, 0.05, 1, 3, (0, 0, 2, 2))
    assert not grid[0:2, 0:2].any()
    assert grid.sum() == 96


def test_diagonal_only_connection_is_a_pocket():
    # free cell (0, 9) touches the rest only diagonally once (0, 8) and (1, 9) are blocked:
    # a diagonal move into it would cut both corners, so it must be filled.
    rng = ScriptedRng([(1, 1), (8, 0), (1, 1), (9, 1)])
    grid = make_obstacles(rng, 10, 0.02, 1, 3, (0, 0, 2, 2))  # target 2 cells
    assert grid[0, 8] and grid[1, 9] and grid[0, 9]
    assert grid.sum() == 3


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_obstacles_cover_target_keep_box_and_stay_connected(seed):
    cells, fraction, box = 100, 0.15, (45, 45, 55, 55)
    grid = make_obstacles(rngs.generator(seed, 0, rngs.SETUP_STREAM, 0), cells, fraction, 2, 8, box)
    assert grid.sum() >= 0.15 * 100 * 100  # >= 1500 cells
    assert not grid[45:55, 45:55].any()
    _, n_regions = ndimage.label(~grid)  # 4-connectivity
    assert n_regions == 1  # every free cell is reachable


# ---------------------------------------------------------------- GridPlanner

def _walk(planner, goal_id, x, y, limit=200):
    """Follow next_waypoint from (x, y) to the goal cell; return the cells and the length."""
    cells, length = [cell_of(x, y, 1.0, planner.cells)], 0.0
    for _ in range(limit):
        nxt = planner.next_waypoint(goal_id, x, y)
        if nxt is None:
            return cells, length
        length += math.hypot(nxt[0] - x, nxt[1] - y)
        x, y = nxt
        cells.append(cell_of(x, y, 1.0, planner.cells))
    raise AssertionError("no path")


def test_open_grid_path_is_octile():
    planner = GridPlanner(np.zeros((10, 10), dtype=bool), 1.0, {3: (7.5, 4.5)})
    cells, length = _walk(planner, 3, 1.5, 1.5)
    # (r1,c1) -> (r4,c7): 3 diagonals + 3 straight = 3*sqrt2 + 3
    assert length == pytest.approx(3 * SQRT2 + 3)
    assert cells[-1] == (4, 7)
    assert planner.next_waypoint(3, 7.9, 4.1) is None  # already in the goal cell


def test_path_through_gap_never_enters_blocked_cells():
    blocked = np.zeros((20, 20), dtype=bool)
    blocked[:, 10] = True
    blocked[15, 10] = False
    planner = GridPlanner(blocked, 1.0, {0: (15.5, 5.5)})
    cells, length = _walk(planner, 0, 5.5, 5.5)
    assert all(not blocked[c] for c in cells)
    assert (15, 9) in cells and (15, 10) in cells and (15, 11) in cells
    # 2 * (6 + 4*sqrt2) + 2 = 14 + 8*sqrt2 (see test_world_core)
    assert length == pytest.approx(14 + 8 * SQRT2)


def test_no_corner_cutting():
    blocked = np.zeros((5, 5), dtype=bool)
    blocked[1, 2] = True  # beside the diagonal (r1,c1) -> (r2,c2)
    planner = GridPlanner(blocked, 1.0, {0: (2.5, 2.5)})
    # from (r1,c1) the only 2 m route avoids brushing (r1,c2): via (r2,c1), centre x 1.5, y 2.5
    assert planner.next_waypoint(0, 1.5, 1.5) == (1.5, 2.5)
    _, length = _walk(planner, 0, 1.5, 1.5)
    assert length == pytest.approx(2.0)
    # block the other orthogonal cell too: (r1,c2) and (r2,c1) blocked. The goal (r2,c2) can then
    # only be entered from (r2,c3), (r3,c2) or diagonally from (r3,c3). Shortest, over the top:
    # (1,1)->(0,1)->(0,2)->(0,3)->(1,3)->(2,3)->(2,2) = 6 straight moves ((0,2)->(1,3) would brush
    # (1,2), (1,3)->(2,2) too); the bottom route is its mirror image, also 6.
    blocked[2, 1] = True
    planner = GridPlanner(blocked, 1.0, {0: (2.5, 2.5)})
    cells, length = _walk(planner, 0, 1.5, 1.5)
    for (r0, c0), (r1, c1) in zip(cells, cells[1:]):
        assert max(abs(r1 - r0), abs(c1 - c0)) == 1
        assert not blocked[r1, c1]
        if r1 != r0 and c1 != c0:
            assert not blocked[r0, c1] and not blocked[r1, c0]
    assert length == pytest.approx(6.0)


def test_goal_ids_need_not_be_contiguous():
    planner = GridPlanner(np.zeros((6, 6), dtype=bool), 1.0, {7: (0.5, 0.5), 2: (5.5, 5.5)})
    assert planner.next_waypoint(7, 1.5, 1.5) == (0.5, 0.5)
    assert planner.next_waypoint(2, 4.5, 4.5) == (5.5, 5.5)
