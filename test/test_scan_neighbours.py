"""The compiled nearest-neighbour buckets and ICP loop against scipy's k-d tree and a
literal numpy implementation of the same point-to-line ICP."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from semantic_nav.mapping import scan_matching as sm
from semantic_nav.mapping.scan_matching import (
    NeighbourBuckets,
    ReferenceCloud,
    icp,
    nearest_distances,
    transform,
)


def _cloud(rng, n=800, extent=20.0):
    """Points along random segments (laser-like: lines, not a uniform blob)."""
    starts = rng.uniform(-extent, extent, size=(n // 40, 2))
    dirs = rng.normal(size=(n // 40, 2))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    t = rng.uniform(0, 4.0, size=(n // 40, 40, 1))
    return (starts[:, None, :] + t * dirs[:, None, :]).reshape(-1, 2)


def _kd_nearest(points, query, bound):
    dist, idx = cKDTree(points).query(query, distance_upper_bound=bound)
    return dist, idx


@pytest.mark.parametrize('seed', range(6))
@pytest.mark.parametrize('bound', [0.05, 0.3, 1.0])
def test_buckets_find_the_k_d_trees_neighbour(seed, bound):
    rng = np.random.default_rng(seed)
    reference = ReferenceCloud(_cloud(rng), 0.05)
    near = reference.points + rng.normal(scale=bound / 2, size=reference.points.shape)
    query = np.concatenate([near, rng.uniform(-30, 30, size=(300, 2))])  # also far outside
    pose = rng.uniform(-0.01, 0.01, size=3)
    dist = nearest_distances(query, reference, pose, bound)
    want, _ = _kd_nearest(reference.points, transform(query, pose), bound)
    assert np.isfinite(want).sum() > 100          # the case tests something
    np.testing.assert_array_equal(np.isfinite(dist), np.isfinite(want))
    np.testing.assert_allclose(dist[np.isfinite(want)], want[np.isfinite(want)], rtol=0,
                               atol=1e-12)


def test_a_wide_sparse_reference_gets_coarser_cells_with_the_same_answers(monkeypatch):
    monkeypatch.setattr(sm, 'MAX_BUCKET_CELLS', 50)
    rng = np.random.default_rng(1)
    points = np.concatenate([_cloud(rng, 400, 5.0), _cloud(rng, 400, 5.0) + 3000.0])
    reference = ReferenceCloud(points, 0.05)
    buckets = reference.buckets(0.3)
    assert buckets.cell > 0.3 and buckets.shape[0] * buckets.shape[1] <= 2 * 50
    query = reference.points + rng.normal(scale=0.2, size=reference.points.shape)
    dist = nearest_distances(query, reference, np.zeros(3), 0.3)
    want, _ = _kd_nearest(reference.points, query, 0.3)
    np.testing.assert_array_equal(np.isfinite(dist), np.isfinite(want))
    np.testing.assert_allclose(dist[np.isfinite(want)], want[np.isfinite(want)], atol=1e-12)


def test_non_finite_queries_have_no_neighbour():
    reference = ReferenceCloud(_cloud(np.random.default_rng(2)), 0.05)
    query = np.array([[np.nan, 0.0], [0.0, np.inf], [-np.inf, np.nan], [1e300, -1e300]])
    assert np.all(np.isinf(nearest_distances(query, reference, np.zeros(3), 0.3)))


def test_buckets_are_rebuilt_only_for_a_larger_radius():
    reference = ReferenceCloud(_cloud(np.random.default_rng(3)), 0.05)
    first = reference.buckets(0.3)
    assert reference.buckets(0.1) is first            # a smaller radius fits the cells
    assert reference.buckets(0.5) is not first and reference.buckets(0.5).cell >= 0.5
    empty = NeighbourBuckets(np.zeros((0, 2)), 0.3)
    assert empty.order.shape == (0,)


@pytest.mark.parametrize('radius', [0.1, 0.3, 2.0])
def test_the_clouds_buckets_on_its_kept_box_equal_standalone_ones(radius):
    reference = ReferenceCloud(_cloud(np.random.default_rng(4)), 0.05)
    kept = reference.buckets(radius)                  # laid out on the cloud's lo / hi
    alone = NeighbourBuckets(reference.points, radius)  # computes the box itself
    np.testing.assert_array_equal(kept.origin, alone.origin)
    assert (kept.cell, kept.shape) == (alone.cell, alone.shape)
    np.testing.assert_array_equal(kept.starts, alone.starts)
    np.testing.assert_array_equal(kept.order, alone.order)
    assert len(kept.kernel_args) == 8 and kept.kernel_args[3:] == alone.kernel_args[3:]


def _literal_icp(query, reference, initial, iterations, max_distance, huber, tolerance):
    """Point-to-line Gauss-Newton ICP written out in numpy (the form the compiled loop
    replaced)."""
    pose = np.asarray(initial, dtype=np.float64).copy()
    hessian = np.zeros((3, 3))
    tree = cKDTree(reference.points)
    for _ in range(iterations):
        moved = transform(query, pose)
        dist, idx = tree.query(moved, distance_upper_bound=max_distance)
        ok = np.isfinite(dist)
        if ok.sum() < 3:
            break
        q = idx[ok]
        n = reference.normals[q]
        p = moved[ok]
        residual = np.sum(n * (p - reference.points[q]), axis=1)
        jac = np.column_stack((n[:, 0], n[:, 1],
                               -n[:, 0] * (p[:, 1] - pose[1]) + n[:, 1] * (p[:, 0] - pose[0])))
        a = np.abs(residual)
        weight = np.where(a <= huber, 1.0, huber / np.maximum(a, 1e-12)) * \
            reference.planarity[q]
        hessian = (jac * weight[:, None]).T @ jac
        gradient = (jac * (weight * residual)[:, None]).sum(axis=0)
        step = -np.linalg.solve(hessian + 1e-9 * np.eye(3), gradient)
        pose += step
        if abs(step[0]) < tolerance[0] and abs(step[1]) < tolerance[0] and \
                abs(step[2]) < tolerance[1]:
            break
    pose[2] = (pose[2] + math.pi) % (2 * math.pi) - math.pi
    return pose, hessian


@pytest.mark.parametrize('seed', range(8))
def test_compiled_icp_matches_the_literal_loop(seed):
    rng = np.random.default_rng(10 + seed)
    reference = ReferenceCloud(_cloud(rng, 1200, 8.0), 0.05)
    truth = np.array([0.3, -0.2, 0.05]) * rng.uniform(0.2, 1.0)
    # the query: reference points seen from ``truth`` (in its frame), with noise
    c, s = math.cos(truth[2]), math.sin(truth[2])
    rel = reference.points - truth[:2]
    query = np.column_stack((c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]))
    query += rng.normal(scale=0.01, size=query.shape)
    for iterations, tolerance in [(30, (1e-5, 1e-6)), (3, (1e-4, 1e-4))]:
        pose, hessian = icp(query, reference, np.zeros(3), iterations, 0.3,
                            tolerance=tolerance)
        want_pose, want_hessian = _literal_icp(query, reference, np.zeros(3), iterations,
                                               0.3, 0.05, tolerance)
        # summation order differs from the vectorised literal form: rounding only
        np.testing.assert_allclose(pose, want_pose, rtol=0, atol=1e-9)
        np.testing.assert_allclose(hessian, want_hessian, rtol=1e-9)
    np.testing.assert_allclose(pose, truth, atol=0.02)

