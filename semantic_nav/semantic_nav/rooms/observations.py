"""The place observations of a mapping session: where each integrated posterior was taken.

Every posterior the mapper integrates is a semantic event in its observation store, anchored
to the scan it was associated with (keyframe index + sensor pose in that keyframe's frame) and
stored as the evidence vector e_k = logit(p_k) − logit(prior_k). On the current pose-graph
estimate this gives back the sensor position in the map frame and the filter's probabilities
p_k = sigmoid(e_k + logit(prior_k)) (clipped by the mapper's ``probability_floor``), so room
labels follow loop closures like the grids do.
"""

from __future__ import annotations

import numpy as np

from semantic_nav.mapping.graph_files import compose
from semantic_nav.rooms.labels import PlaceObservations
from semantic_nav.semantic_map import logit, sigmoid


def mapper_observations(mapper) -> PlaceObservations:
    """The :class:`PlaceObservations` of a :class:`~semantic_nav.mapping.mapper.SemanticMapper`
    on its current estimate (positions [m] in the map frame, classes in the map's order)."""
    store = mapper.store
    k = len(mapper.labels)
    semantic = store.ev_sem.view >= 0
    if not np.any(semantic) or mapper.num_keyframes == 0:
        return PlaceObservations.empty(k)
    scans = store.ev_scan.view[semantic]
    vectors = store.sem_vec.view[store.ev_sem.view[semantic]][:, :k].astype(np.float64)
    estimate = mapper.keyframe_poses()
    keyframes = store.scan_kf.view[scans]
    known = keyframes < len(estimate)
    poses = compose(estimate[keyframes[known]], store.scan_rel.view[scans[known]])
    prior = np.asarray(mapper.labels.prior, dtype=np.float64)
    possible = prior > 0
    probabilities = np.zeros((len(poses), k))
    probabilities[:, possible] = sigmoid(vectors[known][:, possible]
                                         + logit(prior[possible])[None, :])
    return PlaceObservations(poses[:, :2], probabilities)
