"""Loop-closure search: a new keyframe against submaps of older keyframes near it, each in a
window as large as the pose graph's own uncertainty between them, with the fitness,
free-space, χ² and confirmation gates (docs/mapping.md, "Loop closures").

A submap is a run of consecutive keyframes (one pass through a place), so it is internally
consistent; matching against all old keyframes at once would mix passes that disagree by
the very drift the closure is meant to remove. The search keeps the recent hypotheses
(matches waiting for a confirming partner) and the keyframe of the last closure (cooldown);
:meth:`LoopClosureSearch.checkpoint` / :meth:`restore` let the mapper roll them back.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from semantic_nav.geometry import wrap_angle
from semantic_nav.mapping.config import MappingConfig
from semantic_nav.mapping.graph_files import between, compose
from semantic_nav.mapping.keyframes import Keyframe
from semantic_nav.mapping.pose_graph import PoseGraph, sigmas_information
from semantic_nav.mapping.scan_matching import (
    MatchResult,
    ReferenceCloud,
    free_space_violation,
    match,
    submap_points,
    transform,
)
from semantic_nav.mapping.sequential import match_gates


@dataclass
class LoopHypothesis:
    """A loop-closure match waiting for (or having) confirmation."""

    keyframe: int
    other: int
    result: MatchResult
    information: np.ndarray
    guess: np.ndarray
    added: bool = False

    def corrected(self, poses: np.ndarray) -> np.ndarray:
        """Where this match puts ``keyframe`` in the map frame: x_other ⊕ z."""
        return compose(poses[self.other], self.result.pose)

    def agrees(self, other: LoopHypothesis, poses: np.ndarray, distance: float,
               angle: float) -> bool:
        """Do both matches imply the same correction of the current estimate? Compared at
        ``other``'s keyframe: this correction carried there by the estimate between them."""
        if other.keyframe == self.keyframe:
            return False  # a second view of the same scan is not independent evidence
        here = compose(self.corrected(poses), between(poses[self.keyframe],
                                                      poses[other.keyframe]))
        there = other.corrected(poses)
        return (math.hypot(here[0] - there[0], here[1] - there[1]) <= distance
                and abs(wrap_angle(here[2] - there[2])) <= angle)


class LoopClosureSearch:
    """See the module docstring. ``stats`` has the counters ``loop_attempts`` and
    ``match_refused`` (the mapper's :class:`~semantic_nav.mapping.mapper.MapperStats`, whose
    ``loop_inconsistent`` reads ``match_refused``)."""

    def __init__(self, config: MappingConfig, stats, log: Callable[[str], None]):
        self.config = config
        self.stats = stats
        self._log = log
        self.hypotheses: list[LoopHypothesis] = []
        self.last_closure_keyframe = -10**9

    def checkpoint(self) -> tuple:
        return ([(h, h.added) for h in self.hypotheses], self.last_closure_keyframe)

    def restore(self, checkpoint: tuple) -> None:
        kept, self.last_closure_keyframe = checkpoint
        self.hypotheses = [h for h, _ in kept]
        for h, added in kept:
            h.added = added

    def search(self, key: int, poses: np.ndarray, keyframes: list[Keyframe],
               graph: PoseGraph, beams: tuple[np.ndarray, np.ndarray]
               ) -> list[LoopHypothesis]:
        """The confirmed hypotheses to add as closures (empty if none) for keyframe ``key``
        on the estimate ``poses`` (≥ key+1, 3); ``beams`` (angles, lengths) of its scan for
        the free-space check."""
        lc = self.config.loop_closure
        self.hypotheses = [h for h in self.hypotheses
                           if key - h.keyframe <= lc.confirm_keyframes]
        if key - self.last_closure_keyframe < lc.cooldown_keyframes:
            return []
        travel_now = keyframes[key].travel
        travel = np.array([k.travel for k in keyframes[:key]])
        cand = np.flatnonzero(travel_now - travel >= lc.min_travel)
        if cand.size == 0:
            return []
        dist = np.hypot(poses[cand, 0] - poses[key, 0], poses[cand, 1] - poses[key, 1])
        sigma_xy, _ = _relative_sigmas(graph, int(cand[np.argmin(dist)]), key)
        near = np.sort(cand[dist <= lc.search_radius + lc.uncertainty_sigmas * sigma_xy])
        if near.size == 0:
            return []
        runs = np.split(near, np.flatnonzero(np.diff(near) > 1) + 1)
        distance = dict(zip(cand.tolist(), dist.tolist()))
        anchors = sorted((min(run.tolist(), key=distance.get) for run in runs),
                         key=distance.get)[:lc.max_candidates]
        last_eligible = int(cand[-1])
        for anchor in anchors:
            sigma_xy, sigma_t = _relative_sigmas(graph, anchor, key)
            if distance[anchor] > lc.search_radius + lc.uncertainty_sigmas * sigma_xy:
                continue
            spread = lc.uncertainty_sigmas
            window = (float(np.clip(spread * sigma_xy, lc.window[0], lc.max_window[0])),
                      float(np.clip(spread * sigma_xy, lc.window[1], lc.max_window[1])),
                      float(np.clip(spread * sigma_t, lc.window[2], lc.max_window[2])))
            submap = np.arange(max(0, anchor - lc.submap_keyframes),
                               min(last_eligible, anchor + lc.submap_keyframes) + 1)
            hypothesis = self._try(anchor, submap, key, poses, window, keyframes, graph, beams)
            if hypothesis is None:
                continue
            partners = [h for h in self.hypotheses if h.agrees(hypothesis, poses,
                                                              lc.confirm_distance,
                                                              lc.confirm_angle)]
            self.hypotheses.append(hypothesis)
            if len(partners) < lc.confirmations:
                return []
            self.last_closure_keyframe = key
            return [h for h in (*partners, hypothesis) if not h.added]
        return []

    def _try(self, anchor: int, reference_keyframes: np.ndarray, key: int, poses: np.ndarray,
             window: tuple[float, float, float], keyframes: list[Keyframe], graph: PoseGraph,
             beams: tuple[np.ndarray, np.ndarray]) -> LoopHypothesis | None:
        """Scan-match keyframe ``key`` against the map of ``reference_keyframes`` (in
        ``anchor``'s frame); the hypothesis — tied to the reference keyframe nearest to the
        matched pose — if it passes the fitness gates and the χ² consistency gate."""
        lc, sm = self.config.loop_closure, self.config.scan_matching
        self.stats.loop_attempts += 1
        idx = [int(i) for i in reference_keyframes]
        reference = ReferenceCloud(submap_points([keyframes[i].points for i in idx],
                                                 poses[idx], poses[anchor]), sm.point_spacing)
        guess = between(poses[anchor], poses[key])
        result = match(keyframes[key].points, reference, guess, window,
                       lc.coarse_resolution, lc.angle_step, sm.icp_iterations,
                       sm.icp_max_distance, match_gates(self.config, loop=True))
        if not result.accepted:
            self.stats.match_refused[f'loop/{result.kind}'] += 1
            return None
        # the reference must not lie in space the new scan saw free (aliasing check); the
        # laser sits at the mount, the check is done from there
        mount = np.asarray(self.config.laser.mount)
        sensor = compose(result.pose, mount)
        inv = between(sensor, np.zeros(3))
        local = transform(reference.points, inv)
        violation, _ = free_space_violation(*beams, local)
        if violation > lc.max_free_space_violation:
            self.stats.match_refused['loop/free_space'] += 1
            return None
        matched = compose(poses[anchor], result.pose)
        near = np.asarray(idx)[np.argmin(np.hypot(poses[idx, 0] - matched[0],
                                                  poses[idx, 1] - matched[1]))]
        other = int(near)
        measurement = between(poses[other], matched)
        result = replace(result, pose=measurement)
        information = sigmas_information(lc.sigma)
        chi2 = graph.consistency(other, key, measurement, information)
        if chi2 > lc.max_chi2:
            self.stats.match_refused['loop/inconsistent'] += 1
            self._log(f'loop closure {other} -> {key} rejected: inconsistent with the graph '
                      f'(χ² {chi2:.1f} > {lc.max_chi2:g})')
            return None
        return LoopHypothesis(key, other, result, information, between(poses[other],
                                                                        poses[key]))


def _relative_sigmas(graph: PoseGraph, i: int, j: int) -> tuple[float, float]:
    """(position sigma [m], heading sigma [rad]) of x_i⁻¹ ⊕ x_j from iSAM2's marginals."""
    cov = graph.relative_covariance(i, j)
    return (math.sqrt(max(float(np.linalg.eigvalsh(cov[:2, :2])[-1]), 0.0)),
            math.sqrt(max(float(cov[2, 2]), 0.0)))
