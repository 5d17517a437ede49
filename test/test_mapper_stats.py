"""MapperStats: the loop-gate counter is a view of ``match_refused`` (one count, no copy)."""

from __future__ import annotations

import dataclasses

import pytest

from semantic_nav.mapping.mapper import MapperStats


def test_loop_gate_counter_reads_match_refused():
    stats = MapperStats()
    assert stats.loop_inconsistent == 0
    assert stats.match_refused == {}      # reading a missing gate adds no key
    stats.match_refused['loop/free_space'] += 3
    stats.match_refused['loop/inconsistent'] += 2
    assert stats.loop_inconsistent == 2
    with pytest.raises(AttributeError):
        stats.loop_inconsistent = 1
    names = {f.name for f in dataclasses.fields(MapperStats)}
    assert 'loop_inconsistent' not in names
