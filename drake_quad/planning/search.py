"""Dijkstra and A* on the 26-connected occupancy grid.

The search runs on flat cell indices of a copy of the grid padded with one blocked cell on every
side, so the inner loop needs no bounds checks. Step costs are Euclidean in metres and respect an
anisotropic resolution: a step by d = (di, dj, dk) cells costs ||d * resolution||. A* uses the
distance in metres between cell centres as its heuristic; it is consistent (by the triangle
inequality it never exceeds a step cost plus the heuristic of the next cell), so A* closes every
cell once and returns the same optimal length as Dijkstra (Hart, Nilsson, Raphael 1968), which is
A* with a zero heuristic.

The inner loop is compiled with numba (cache=True, so later processes load it from __pycache__):
a 4-ary min-heap of (key, flat cell index) pairs, both stored as float64 side by side, with lazy
deletion (a cell may sit in the heap several times; stale entries are skipped when popped because
the cell is already closed).
Per cell it keeps a float64 g (which also encodes unseen / closed / blocked, see _expand_until)
and an int32 parent: 12 bytes, about 19 MB for the 1.5M-cell seed grid at 0.1 m.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numba
import numpy as np

from drake_quad.errors import NoPathError, PointError

PLANNERS = ("astar", "dijkstra")


@dataclass
class SearchResult:
    """A shortest grid path.

    Attributes:
      path: (M, 3) polyline in metres, world frame: the exact start, the centres of the visited
        cells, the exact goal (consecutive duplicate points, e.g. a start that lies exactly on its
        cell centre, appear once). Start == goal gives one point; start and goal in the same cell
        give [start, goal].
      length_m: Euclidean length of `path` in metres.
      nodes_expanded: cells removed from the open set and closed, the goal included.
      planner: "astar" or "dijkstra".
      cells: (K, 3) int64 grid indices (i, j, k) of the path's cells, start cell first.
    """

    path: np.ndarray
    length_m: float
    nodes_expanded: int
    planner: str
    cells: np.ndarray


def neighbour_offsets(resolution):
    """The 26 neighbour offsets of a cell and their step costs.

    Args:
      resolution: (3,) cell size in metres along x, y, z.

    Returns:
      (offsets (26, 3) int64, costs (26,) float64 metres), cost = ||offset * resolution||.
    """
    resolution = np.asarray(resolution, dtype=np.float64)
    offsets = np.array(
        [d for d in itertools.product((-1, 0, 1), repeat=3) if d != (0, 0, 0)], dtype=np.int64
    )
    costs = np.sqrt(((offsets * resolution) ** 2).sum(axis=1))
    return offsets, costs


# --------------------------------------------------------------------------------------------
# Compiled kernel


# The heap is 4-ary rather than binary and stores each entry as two adjacent float64 values
# (key in metres, flat cell index, exact below 2**53), so a node's four children lie in 64
# contiguous bytes and moving an entry touches one place. Measured on the seed scene at 0.1 m, same lazy
# deletion: A* 0.42 s with a binary heap of separate key/cell arrays, 0.31 s 4-ary, 0.28 s 4-ary
# interleaved.
_HEAP_ARITY = 4


@numba.njit(cache=True, inline="always")
def _heap_push(heap, size, key, cell):
    """Insert (key, cell) into the min-heap of `size` entries; capacity is checked by the caller."""
    position = size
    while position > 0:
        parent = (position - 1) // _HEAP_ARITY
        if heap[2 * parent] <= key:
            break
        heap[2 * position] = heap[2 * parent]
        heap[2 * position + 1] = heap[2 * parent + 1]
        position = parent
    heap[2 * position] = key
    heap[2 * position + 1] = cell
    return size + 1


@numba.njit(cache=True, inline="always")
def _heap_pop(heap, size):
    """Remove the smallest entry; returns (cell, new size). `size` must be > 0."""
    top_cell = np.int64(heap[1])
    size -= 1
    if size > 0:
        key = heap[2 * size]
        cell = heap[2 * size + 1]
        position = 0
        while True:
            first = _HEAP_ARITY * position + 1
            if first >= size:
                break
            best = first
            best_key = heap[2 * first]
            last = min(first + _HEAP_ARITY, size)
            for child in range(first + 1, last):
                if heap[2 * child] < best_key:
                    best_key = heap[2 * child]
                    best = child
            if best_key >= key:
                break
            heap[2 * position] = best_key
            heap[2 * position + 1] = heap[2 * best + 1]
            position = best
        heap[2 * position] = key
        heap[2 * position + 1] = cell
    return top_cell, size


# Status codes of _expand_until.
_EXHAUSTED = 0
_FOUND = 1
_HEAP_FULL = 2


@numba.njit(cache=True)
def _expand_until(
    g, parent, heap, size, flat_offsets, offsets_ijk, step_costs,
    stride_i, stride_j, goal, hx2, hy2, hz2, use_heuristic, counters,
):
    """The search loop: pops and expands cells until the goal is closed or the heap runs short.

    g encodes each cell's state so that a neighbour costs one load and one comparison:
    +inf unseen, >= 0 tentative cost (m) of an open cell, -1 - cost once closed, -inf blocked.
    A step improves g only if g_new < g[neighbour], which is false for closed and blocked cells.
    The heap array is an argument and never reassigned here: reassigning it inside the loop
    made numba reference-count it on every push (measured 0.37 s of 0.64 s for Dijkstra).

    Returns:
      (status, size, cost of the goal in metres when status is _FOUND);
      counters[0] += cells expanded, counters[1] = max heap size.
    """
    capacity = heap.size // 2
    nodes_expanded = 0
    heap_peak = counters[1]
    while size > 0:
        if capacity - size < 26:
            counters[0] += nodes_expanded
            counters[1] = heap_peak
            return _HEAP_FULL, size, np.inf
        cell, size = _heap_pop(heap, size)
        g_cell = g[cell]
        if g_cell < 0.0:
            continue  # stale entry of a closed cell (lazy deletion)
        g[cell] = -1.0 - g_cell
        nodes_expanded += 1
        if cell == goal:
            counters[0] += nodes_expanded
            counters[1] = heap_peak
            return _FOUND, size, g_cell
        ci = 0
        cj = 0
        ck = 0
        if use_heuristic:
            ci = cell // stride_i
            cj = (cell - ci * stride_i) // stride_j
            ck = cell - ci * stride_i - cj * stride_j
        for m in range(26):
            neighbour = cell + flat_offsets[m]
            g_new = g_cell + step_costs[m]
            if g_new < g[neighbour]:
                g[neighbour] = g_new
                parent[neighbour] = cell
                key = g_new
                if use_heuristic:
                    # Euclidean distance (m) between the neighbour's and the goal's cell centres.
                    key += math.sqrt(
                        hx2[ci + offsets_ijk[m, 0]]
                        + hy2[cj + offsets_ijk[m, 1]]
                        + hz2[ck + offsets_ijk[m, 2]]
                    )
                size = _heap_push(heap, size, key, neighbour)
        if size > heap_peak:
            heap_peak = size
    counters[0] += nodes_expanded
    counters[1] = heap_peak
    return _EXHAUSTED, size, np.inf


@numba.njit(cache=True)
def _search_kernel(
    free, stride_i, stride_j, start, goal, goal_ijk, resolution, offsets_ijk, step_costs,
    use_heuristic,
):
    """Best-first search on the padded, flattened grid.

    Args:
      free: (n,) uint8, 1 for a free cell of the padded grid (its one-cell border is 0).
      stride_i, stride_j: flat-index strides of i and j in the padded grid (stride of k is 1).
      start, goal: flat padded indices. goal_ijk: (3,) int64 padded indices of the goal.
      resolution: (3,) metres. offsets_ijk: (26, 3) int64. step_costs: (26,) metres.
      use_heuristic: True for A*, False for Dijkstra.

    Returns:
      (found, nodes_expanded, cost_m, path flat indices start..goal, heap peak entries).
    """
    n = free.size
    g = np.empty(n, dtype=np.float64)
    for c in range(n):
        g[c] = np.inf if free[c] != 0 else -np.inf
    parent = np.full(n, -1, dtype=np.int32)
    flat_offsets = np.empty(26, dtype=np.int64)
    for m in range(26):
        flat_offsets[m] = (
            offsets_ijk[m, 0] * stride_i + offsets_ijk[m, 1] * stride_j + offsets_ijk[m, 2]
        )
    # Squared per-axis distances (m^2) from the goal, by padded cell index, for the heuristic.
    hx2 = ((np.arange(n // stride_i) - goal_ijk[0]) * resolution[0]) ** 2
    hy2 = ((np.arange(stride_i // stride_j) - goal_ijk[1]) * resolution[1]) ** 2
    hz2 = ((np.arange(stride_j) - goal_ijk[2]) * resolution[2]) ** 2
    heap = np.empty(2 * 4096, dtype=np.float64)
    g[start] = 0.0
    size = _heap_push(heap, 0, 0.0, start)
    counters = np.zeros(2, dtype=np.int64)
    while True:
        status, size, cost = _expand_until(
            g, parent, heap, size, flat_offsets, offsets_ijk, step_costs,
            stride_i, stride_j, goal, hx2, hy2, hz2, use_heuristic, counters,
        )
        if status != _HEAP_FULL:
            break
        grown = np.empty(2 * heap.size, dtype=np.float64)
        grown[: 2 * size] = heap[: 2 * size]
        heap = grown
    if status == _EXHAUSTED:
        return False, counters[0], np.inf, np.empty(0, dtype=np.int64), counters[1]
    count = 1
    cell = goal
    while cell != start:
        cell = parent[cell]
        count += 1
    path = np.empty(count, dtype=np.int64)
    cell = goal
    for m in range(count - 1, -1, -1):
        path[m] = cell
        cell = parent[cell]
    return True, counters[0], cost, path, counters[1]


# --------------------------------------------------------------------------------------------
# Public API


def _format_point(point):
    return "(" + ", ".join(f"{float(value):.6g}" for value in point) + ")"


def _bounds_text(grid):
    return f"[{_format_point(grid.bounds_min)} .. {_format_point(grid.bounds_max)}]"


def _cell_of(grid, point):
    """Cell index (floor) of an in-bounds point; a point on the max face maps to the last cell."""
    index = np.floor((point - grid.bounds_min) / grid.resolution).astype(np.int64)
    return tuple(int(value) for value in np.clip(index, 0, np.asarray(grid.shape) - 1))


def _obstacles_at(grid, index):
    """Names of the inflated boxes overlapping cell `index` ([] if the grid does not know)."""
    lookup = getattr(grid, "obstacles_at_cell", None)
    return list(lookup(index)) if lookup is not None else []


def _check_point(grid, point, which):
    """Validate a start or goal point; returns (point (3,) float64, cell index tuple)."""
    try:
        point = np.asarray(point, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        raise PointError(f"{which} {point!r} is not a point of 3 numbers (x, y, z) in metres") from None
    if not np.all(np.isfinite(point)):
        raise PointError(f"{which} {_format_point(point)} has a non-finite coordinate")
    if np.any(point < grid.bounds_min) or np.any(point > grid.bounds_max):
        raise PointError(f"{which} {_format_point(point)} is outside the bounds {_bounds_text(grid)}")
    index = _cell_of(grid, point)
    if grid.occupied[index]:
        names = _obstacles_at(grid, index)
        if names:
            where = "inside the inflated obstacle(s) " + ", ".join(repr(name) for name in names)
            margins = (getattr(grid, "margin_xy", None), getattr(grid, "margin_z", None))
            if None not in margins:
                where += f" (margins {margins[0]:g} m in x-y, {margins[1]:g} m in z)"
        else:
            lower = grid.bounds_min + np.asarray(index) * grid.resolution
            upper = lower + grid.resolution
            if np.any(lower < grid.bounds_min) or np.any(upper > grid.bounds_max):
                where = "in a cell that extends past the bounds " + _bounds_text(grid)
            else:
                where = "in a cell marked occupied in the occupancy array"
        raise PointError(f"{which} {_format_point(point)} lies in occupied cell {index}, {where}")
    return point, index


def _polyline_length(path):
    if len(path) < 2:
        return 0.0
    return float(np.sqrt((np.diff(path, axis=0) ** 2).sum(axis=1)).sum())


def _drop_repeated_points(path):
    keep = np.ones(len(path), dtype=bool)
    keep[1:] = np.any(path[1:] != path[:-1], axis=1)
    return path[keep]


def _padded_free(occupied):
    """uint8 free mask with one blocked cell added on every side, flattened in C order."""
    nx, ny, nz = occupied.shape
    free = np.zeros((nx + 2, ny + 2, nz + 2), dtype=np.uint8)
    np.logical_not(occupied, out=free[1:-1, 1:-1, 1:-1].view(bool))
    return free.reshape(-1), (ny + 2) * (nz + 2), nz + 2


def find_path(grid, start, goal, planner="astar"):
    """Shortest 26-connected path through the free cells of `grid`.

    Args:
      grid: an OccupancyGrid (bounds_min, bounds_max, resolution (3,) m, occupied (nx, ny, nz)).
      start, goal: points (3,) in metres, world frame.
      planner: "astar" (Euclidean heuristic) or "dijkstra".

    Returns:
      SearchResult; its length is optimal over grid paths (plus the exact end segments).

    Raises:
      ValueError: unknown planner.
      PointError: start or goal outside the bounds or in an occupied cell.
      NoPathError: the goal cell is not reachable from the start cell.
    """
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r}; expected one of {', '.join(PLANNERS)}")
    start, start_index = _check_point(grid, start, "start")
    goal, goal_index = _check_point(grid, goal, "goal")
    if np.array_equal(start, goal):
        return SearchResult(start[None, :].copy(), 0.0, 0, planner, np.array([start_index]))
    if start_index == goal_index:
        path = np.stack([start, goal])
        return SearchResult(path, _polyline_length(path), 1, planner, np.array([start_index]))

    occupied = np.asarray(grid.occupied, dtype=bool)
    resolution = np.asarray(grid.resolution, dtype=np.float64).reshape(3)
    if np.prod(np.asarray(occupied.shape, dtype=np.int64) + 2) >= np.iinfo(np.int32).max:
        raise ValueError(f"grid of shape {occupied.shape} is too large for int32 parent indices")
    free, stride_i, stride_j = _padded_free(occupied)
    start_flat = (start_index[0] + 1) * stride_i + (start_index[1] + 1) * stride_j + start_index[2] + 1
    goal_flat = (goal_index[0] + 1) * stride_i + (goal_index[1] + 1) * stride_j + goal_index[2] + 1
    offsets, costs = neighbour_offsets(resolution)
    goal_ijk = np.asarray(goal_index, dtype=np.int64) + 1
    found, nodes_expanded, _, flat_path, _ = _search_kernel(
        free, stride_i, stride_j, start_flat, goal_flat, goal_ijk, resolution, offsets, costs,
        planner == "astar",
    )
    if not found:
        raise NoPathError(
            f"no path from start {_format_point(start)} to goal {_format_point(goal)}: the "
            f"{planner} search explored all {nodes_expanded} free cells reachable from the start "
            f"cell {start_index} without reaching the goal cell {goal_index}"
        )
    i, remainder = np.divmod(flat_path, stride_i)
    j, k = np.divmod(remainder, stride_j)
    cells = np.stack([i - 1, j - 1, k - 1], axis=1)
    centres = np.asarray(grid.bounds_min, dtype=np.float64) + (cells + 0.5) * resolution
    path = _drop_repeated_points(np.vstack([start, centres, goal]))
    return SearchResult(path, _polyline_length(path), int(nodes_expanded), planner, cells)
