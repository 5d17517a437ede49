"""Drift recovery on a real building: the corrected ACES log with drift added to its poses
(heading bias, scale error and noise, fixed seed) comes back to within a few decimetres of
the original poses."""

from __future__ import annotations

import numpy as np
import pytest
from mapping_helpers import DATA

from semantic_nav.mapping.carmen import read_carmen_log
from semantic_nav.mapping.commands import carmen_config, compare_with_reference, feed_carmen
from semantic_nav.mapping.config import load_mapping_config
from semantic_nav.mapping.mapper import SemanticMapper
from semantic_nav.mapping.synthetic import drifted_log
from semantic_perception.common.labels import load_label_set


@pytest.mark.slow
def test_aces_with_added_drift_comes_back_to_the_corrected_poses():
    log = read_carmen_log(DATA / 'carmen' / 'aces-corrected.log.gz')
    drifted = drifted_log(log, heading_bias=0.01, scale=1.02, noise=(0.005, 0.002),
                          rng=np.random.default_rng(7))
    mapper = SemanticMapper(carmen_config(load_mapping_config(), log), load_label_set())
    feed_carmen(mapper, drifted)
    odometry, estimate, pairs = compare_with_reference(drifted, log,
                                                       mapper.scan_trajectory()[1])
    assert pairs == len(log.scans)
    assert odometry.rms > 15.0 and odometry.max > 40.0     # 18 m rms, 47 m at worst
    # measured 0.202 m rms, 0.47 m max (bench/mapping.py prints the Intel runs too)
    assert estimate.rms < 0.25 and estimate.max < 0.7
    assert len(mapper.loop_closures) >= 15
    # the gates after the match are counted by name too (the node publishes them)
    stats = mapper.stats
    assert stats.match_refused['loop/free_space'] > 0
    # the corridors' degenerate sequential matches keep heading and cross-track factors
    assert 0 < stats.sequential_constrained <= stats.match_refused['sequential/degenerate']
