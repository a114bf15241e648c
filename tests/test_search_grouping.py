"""The top list's similarity filter (Eq. 3.29) and the final grouping by thumbnail histograms (Eqs. 3.30–3.31)."""

from __future__ import annotations

import numpy as np
import pytest

from volserve.search.grouping import distances, groups, histograms, similarity_indices
from volserve.search.toplist import TopList


def test_similar_results_keep_only_the_better_one():
    top = TopList(size=3, epsilon=0.05)
    p = np.array([0.5, 0.5])
    assert top.offer(p, p, 1.0, 0)
    assert not top.offer(p + 0.01, p + 0.01, 0.9, 1)            # similar and worse: dropped
    assert top.offer(p + 0.02, p + 0.02, 1.2, 2)                # similar and better: replaces
    assert [(e.score, e.evaluation) for e in top.entries] == [(1.2, 2)]
    assert top.offer(p + 0.3, p + 0.3, 0.5, 3) and top.offer(p - 0.3, p - 0.3, 0.7, 4)
    assert not top.offer(p + 0.6, p + 0.6, 0.4, 5)              # full and not better than the worst
    assert top.offer(p + 0.6, p + 0.6, 0.6, 6)                  # better than the worst: the worst goes
    assert [e.score for e in top.entries] == [1.2, 0.7, 0.6]
    # One new result similar to two listed ones replaces both only if it beats both.
    top2 = TopList(size=5, epsilon=0.05)
    top2.offer(p, p, 1.0, 0)
    top2.offer(p + 0.06, p + 0.06, 2.0, 1)
    assert not top2.offer(p + 0.03, p + 0.03, 1.5, 2)
    assert top2.offer(p + 0.03, p + 0.03, 2.5, 3) and len(top2.entries) == 1
    assert TopList.from_json(top2.to_json()) == top2


def test_similarity_index_and_groups():
    a = np.zeros((8, 8), np.uint8)                 # all background
    b = a.copy()
    b[:2] = 200                                    # a quarter bright
    c = a.copy()
    c[:2] = 201                                    # like b, another gray level
    d = np.full((4, 4), 90, np.uint8)              # all one level, smaller thumbnail
    h = histograms([a, b, c, d])
    assert h.sum(axis=1) == pytest.approx(1.0)
    dist = distances([a, b, c, d])
    assert dist[0, 1] == pytest.approx(0.25) and dist[1, 2] == pytest.approx(0.25) and dist[0, 3] == 1.0
    assert np.allclose(dist, dist.T) and np.all(np.diag(dist) == 0)
    s = similarity_indices([a, b, c, d])
    assert s[0] == pytest.approx((0.25 + 0.25 + 1.0) / 3)
    assert np.all((0 <= s) & (s <= 1))
    assert groups([a, b, c, d], threshold=0.3) == [0, 0, 0, 1]   # a–b and a–c close: one chain
    assert groups([a, b, c, d], threshold=0.2) == [0, 1, 2, 3]
    assert similarity_indices([a]).tolist() == [0.0] and groups([]) == []
