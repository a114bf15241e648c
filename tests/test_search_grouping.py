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


def test_result_rows_carry_an_applicable_tf_and_its_opacity():
    from volserve.search.results import result_rows
    from volserve.search.run import SearchConfig, SearchRun
    from volserve.search.space import space
    from volserve.tf import TransferFunction

    sp = space("gaussian")
    run = SearchRun(sp, lambda x: 6 * np.exp(-((x - 0.4) ** 2).sum(axis=1) / 0.1),
                    SearchConfig(algorithm="gradient", seed=2, max_evaluations=400))
    run.run()
    partial = result_rows(run, (0.0, 255.0), colormap="ct")
    assert partial and all(r["group"] is None for r in partial)
    thumbs = [np.full((8, 8), 10 * k, np.uint8) for k in range(len(partial))]
    rows = result_rows(run, (0.0, 255.0), colormap="ct", thumbnails=thumbs)
    assert [r["rank"] for r in rows] == list(range(1, len(rows) + 1))
    top = rows[0]
    tf = TransferFunction.from_json(top["tf"])
    assert tf.colormap == "ct" and tf.domain == (0.0, 255.0)
    assert len(top["opacity"]["values"]) == 256 and top["opacity"]["domain"] == [0.0, 255.0]
    x = np.linspace(0, 1, 256)
    assert top["opacity"]["values"] == pytest.approx(sp.opacity(np.array(run.results()[0]["unit"]), x).tolist())
    assert rows[0]["group"] == 0 and len({r["group"] for r in rows}) == len(rows)   # all thumbnails distinct
    with pytest.raises(ValueError):
        result_rows(run, (0.0, 1.0), thumbnails=thumbs[:1])


def test_groups_do_not_chain():
    """Complete linkage: x–y and y–z alike but x–z not → y joins x, z starts a group (single linkage chained)."""
    x = np.zeros((10, 10), np.uint8)
    y = x.copy()
    y[:1] = 200                                    # 10 % of the pixels moved: 0.1 from x
    z = y.copy()
    z[1:2] = 200                                   # another 10 %: 0.1 from y, 0.2 from x
    assert distances([x, y, z])[0, 2] == pytest.approx(0.2)
    assert groups([x, y, z], threshold=0.15) == [0, 0, 1]
