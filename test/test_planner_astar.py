"""The A* core: optimality against an exhaustive Dijkstra, the API, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from semantic_nav.planning.astar import (
    NoPathError,
    PlanningError,
    astar_route,
    astar_search,
    nearest_route,
    path_cost,
)

MOVES = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


def grid_graph(factors: np.ndarray, corner_cutting: bool):
    """The planner's graph built independently as a sparse matrix (one edge per move)."""
    h, w = factors.shape
    rows, cols, weights = [], [], []
    ok = np.isfinite(factors)
    for r in range(h):
        for c in range(w):
            if not ok[r, c]:
                continue
            for dr, dc in MOVES:
                rr, cc = r + dr, c + dc
                if not (0 <= rr < h and 0 <= cc < w) or not ok[rr, cc]:
                    continue
                if dr and dc and not corner_cutting and not ok[r + dr, c] \
                        and not ok[r, c + dc]:
                    continue
                length = math.sqrt(2.0) if dr and dc else 1.0
                rows.append(r * w + c)
                cols.append(rr * w + cc)
                weights.append(length * 0.5 * (factors[r, c] + factors[rr, cc]))
    return coo_matrix((weights, (rows, cols)), shape=(h * w, h * w)).tocsr()


def random_grid(rng: np.random.Generator, h: int, w: int, lethal: float) -> np.ndarray:
    factors = rng.choice([1.0, 1.5, 2.0, 5.0, 20.0], size=(h, w)) * \
        rng.uniform(1.0, 1.3, size=(h, w))
    factors[rng.random((h, w)) < lethal] = np.inf
    return factors


def check_path(factors, path, start, goal, corner_cutting=False):
    path = np.asarray(path)
    assert tuple(path[0]) == tuple(start) and tuple(path[-1]) == tuple(goal)
    assert np.all(np.isfinite(factors[path[:, 0], path[:, 1]]))
    steps = np.diff(path, axis=0)
    assert np.all(np.abs(steps) <= 1) and np.all(np.abs(steps).sum(axis=1) > 0)
    if not corner_cutting:
        for (r, c), (dr, dc) in zip(path[:-1], steps):
            if dr and dc:
                assert np.isfinite(factors[r + dr, c]) or np.isfinite(factors[r, c + dc])


@pytest.mark.parametrize('corner_cutting', [False, True])
def test_optimal_against_exhaustive_dijkstra_on_random_grids(corner_cutting):
    rng = np.random.default_rng(7)
    compared = 0
    for trial in range(40):
        h, w = rng.integers(5, 28, size=2)
        factors = random_grid(rng, h, w, lethal=rng.uniform(0.0, 0.35))
        free = np.argwhere(np.isfinite(factors))
        if len(free) < 2:
            continue
        start, goal = (tuple(free[i]) for i in rng.choice(len(free), 2, replace=False))
        dist = dijkstra(grid_graph(factors, corner_cutting), indices=start[0] * w + start[1])
        best = dist[goal[0] * w + goal[1]]
        if not np.isfinite(best):
            with pytest.raises(NoPathError):
                astar_route(factors, start, goal, allow_corner_cutting=corner_cutting)
            continue
        path, cost = astar_route(factors, start, goal, allow_corner_cutting=corner_cutting)
        assert cost == pytest.approx(best, rel=1e-9), f'trial {trial}'
        check_path(factors, path, start, goal, corner_cutting)
        assert path_cost(factors, path) == pytest.approx(cost, rel=1e-12)
        compared += 1
    assert compared >= 25


def test_nearest_target_against_exhaustive_dijkstra():
    rng = np.random.default_rng(11)
    for _ in range(25):
        h, w = rng.integers(6, 26, size=2)
        factors = random_grid(rng, h, w, lethal=0.2)
        targets = rng.random((h, w)) < 0.05
        free = np.argwhere(np.isfinite(factors) & ~targets)
        if not len(free) or not (targets & np.isfinite(factors)).any():
            continue
        start = tuple(free[rng.integers(len(free))])
        dist = dijkstra(grid_graph(factors, False), indices=start[0] * w + start[1])
        best = np.min(np.where(targets.ravel() & np.isfinite(factors.ravel()), dist, np.inf))
        if not np.isfinite(best):
            with pytest.raises(NoPathError):
                nearest_route(factors, start, targets)
            continue
        path, cost = nearest_route(factors, start, targets)
        assert cost == pytest.approx(best, rel=1e-9)
        end = tuple(path[-1])
        assert targets[end] and dist[end[0] * w + end[1]] == pytest.approx(best, rel=1e-9)
        check_path(factors, path, start, end)
        assert not targets[tuple(path[:-1].T)].any()  # stops at the first target it meets


def test_route_through_array_doc_example_and_trivial_cases():
    path, cost = astar_route(np.array([[1.0, 3.0], [10.0, 12.0]]), (0, 0), (1, 1))
    assert path.tolist() == [[0, 0], [1, 1]]
    assert cost == pytest.approx(math.sqrt(2) * 6.5)
    path, cost = astar_route(np.ones((3, 3)), (1, 1), (1, 1))
    assert path.tolist() == [[1, 1]] and cost == 0.0
    path, cost = nearest_route(np.ones((3, 3)), (1, 1), np.eye(3, dtype=bool))
    assert path.tolist() == [[1, 1]] and cost == 0.0


def test_uniform_grid_goes_straight_and_expands_little():
    factors = np.ones((300, 300))
    result = astar_search(factors, (10, 10), (10, 290))
    assert result.cost == pytest.approx(280.0)
    assert len(result.path) == 281 and np.all(result.path[:, 0] == 10)
    assert result.expanded < 300 * 300 // 4  # goal-directed, not a flood


def test_corner_cutting_through_a_diagonal_wall():
    factors = np.ones((4, 4))
    for i in range(4):
        factors[i, 3 - i] = np.inf  # an anti-diagonal wall of cells touching at corners
    with pytest.raises(NoPathError, match='not connected'):
        astar_route(factors, (0, 0), (3, 3))
    path, cost = astar_route(factors, (0, 0), (3, 3), allow_corner_cutting=True)
    assert cost == pytest.approx(3 * math.sqrt(2))


def test_bad_input_is_a_clear_error():
    ok = np.ones((4, 5))
    with pytest.raises(PlanningError, match='outside the 4×5 grid'):
        astar_route(ok, (0, 0), (4, 0))
    with pytest.raises(PlanningError, match='start cell .* is lethal'):
        blocked = ok.copy()
        blocked[0, 0] = np.inf
        astar_route(blocked, (0, 0), (3, 3))
    with pytest.raises(PlanningError, match='NaN'):
        bad = ok.copy()
        bad[1, 1] = np.nan
        astar_route(bad, (0, 0), (3, 3))
    with pytest.raises(PlanningError, match='> 0'):
        astar_route(-ok, (0, 0), (3, 3))
    with pytest.raises(PlanningError, match='empty'):
        astar_route(np.ones((0, 3)), (0, 0), (0, 1))
    with pytest.raises(PlanningError, match='2-D'):
        astar_route(np.ones(5), (0, 0), (0, 1))
    with pytest.raises(PlanningError, match='the target set is empty'):
        nearest_route(ok, (0, 0), np.zeros((4, 5), bool))
    with pytest.raises(PlanningError, match='span'):
        wide = ok.copy()
        wide[0, 1] = 1e9
        astar_route(wide, (0, 0), (3, 3))


def test_pool_retry_gives_the_same_answer(monkeypatch):
    from semantic_nav.planning import astar

    rng = np.random.default_rng(3)
    factors = random_grid(rng, 60, 60, 0.1)
    factors[0, 0] = factors[59, 59] = 1.0
    expected = astar_route(factors, (0, 0), (59, 59))[1]
    calls = []
    real = astar._search

    def tiny_pool(*args):
        calls.append(args[-1])
        return real(*args[:-1], 4 if len(calls) == 1 else args[-1])

    monkeypatch.setattr(astar, '_search', tiny_pool)
    assert astar_route(factors, (0, 0), (59, 59))[1] == pytest.approx(expected, rel=1e-12)
    assert len(calls) == 2
