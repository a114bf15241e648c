"""A finished (or running) search's top list as the rows ``jobs.results`` returns (issue 7).

Each row: ``{rank, score, params, group, similarity, tf, opacity: {domain, values}}`` where ``tf`` is what
``scene.update`` accepts (the basis with the colour map the user picked, over the volume's value range) and
``opacity`` samples that TF's opacity per reference step at 256 evenly spaced data values over ``domain``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..tf import TransferFunction
from .grouping import groups, similarity_indices
from .run import SearchRun

#: Samples of the opacity curve in a result row.
OPACITY_SAMPLES = 256


def result_rows(run: SearchRun, domain: tuple[float, float], colormap: str = "grayscale",
                thumbnails: Sequence[np.ndarray] | None = None,
                color: Sequence[float] | None = None) -> list[dict[str, Any]]:
    """The run's results as JSON rows; ``thumbnails`` (8-bit gray, one per result in rank order) add groups.

    Without thumbnails (partial results while the search runs) every row has ``group`` None.
    ``color`` (straight RGB) gives single-colour TFs instead: the basis opacity as 256 control points in
    that colour (a basis TF is coloured by a colormap; a single colour has to be points).
    """
    results = run.results()
    if thumbnails is not None and len(thumbnails) != len(results):
        raise ValueError(f"{len(thumbnails)} thumbnails for {len(results)} results")
    group = groups(list(thumbnails)) if thumbnails is not None else [None] * len(results)
    sim = similarity_indices(list(thumbnails)).tolist() if thumbnails is not None else [None] * len(results)
    lo, hi = float(domain[0]), float(domain[1])
    values = np.linspace(lo, hi, OPACITY_SAMPLES)
    rows = []
    for r, g, s in zip(results, group, sim):
        if color is None:
            tf_json = run.space.tf_json(np.array(r["unit"]), colormap=colormap, domain=(lo, hi))
        else:
            from .evaluate import opacity_tf_json
            tf_json = opacity_tf_json(run.space, np.array(r["unit"]), (lo, hi), tuple(float(c) for c in color))
        alpha = TransferFunction.from_json(tf_json).evaluate(values)[:, 3]
        rows.append({"rank": r["rank"], "score": r["score"], "params": r["params"], "group": g, "similarity": s,
                     "tf": tf_json, "opacity": {"domain": [lo, hi], "values": [float(a) for a in alpha]}})
    return rows
