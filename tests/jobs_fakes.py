"""A GL-free evaluator for job tests: a smooth multi-modal objective over the Gaussian basis's unit cube.

``synthetic_evaluator`` has the signature of an evaluator factory
(:data:`volserve.jobs.runner.EvaluatorFactory`); worker processes load it by
``"jobs_fakes:synthetic_evaluator"``. ``VOLSERVE_FAKE_EVAL_S`` makes each
evaluation sleep (so a job lasts long enough to watch, cancel or kill).
"""

from __future__ import annotations

import os
import time

import numpy as np

from volserve.search.space import space

#: Peaks of the objective in the unit cube (mu, sigma, a, b axes), heights in bits like the VDE metric.
PEAKS = np.array([[0.2, 0.3, 0.5, 0.1], [0.7, 0.2, 0.8, 0.2], [0.45, 0.8, 0.3, 0.6]])
HEIGHTS = np.array([6.0, 7.0, 5.0])


def objective(points: np.ndarray) -> np.ndarray:
    p = np.atleast_2d(points)
    d2 = ((p[:, None, :] - PEAKS[None]) ** 2).sum(axis=2)
    return (HEIGHTS[None] * np.exp(-d2 / 0.02)).max(axis=1)


class SyntheticEvaluator:
    def __init__(self, delay_s: float = 0.0, basis: str = "gaussian") -> None:
        self.space = space(basis)
        self.domain = (0.0, 255.0)
        self.delay_s = delay_s
        self.calls = 0

    def __call__(self, points: np.ndarray) -> np.ndarray:
        pts = np.atleast_2d(points)
        if self.delay_s:
            time.sleep(self.delay_s * len(pts))
        self.calls += len(pts)
        if pts.shape[1] != 4:
            return objective(pts[:, :4])
        return objective(pts)

    def thumbnail_image(self, u: np.ndarray, size: int) -> tuple[np.ndarray, bytes]:
        from volserve.render.encode import encode_frame
        y, x = np.mgrid[0:size, 0:size] / max(1, size - 1)
        u = np.asarray(u, dtype=np.float64)
        g = np.clip(255 * np.exp(-((x - u[0]) ** 2 + (y - u[1 % len(u)]) ** 2) / (0.05 + u[2 % len(u)] * 0.2)), 0, 255)
        gray = g.astype(np.uint8)
        rgba = np.zeros((size, size, 4), np.float32)
        rgba[..., :3] = (gray / 255.0)[..., None]
        rgba[..., 3] = 1.0
        return gray, encode_frame(rgba, "png")


def synthetic_evaluator(job, volume_spec: dict) -> SyntheticEvaluator:
    """Factory: the job's basis, the volume spec checked like the real one would (a missing file raises)."""
    if "path" in volume_spec and not os.path.exists(volume_spec["path"]):
        raise FileNotFoundError(f"dataset {volume_spec['path']!r} is gone")
    return SyntheticEvaluator(float(os.environ.get("VOLSERVE_FAKE_EVAL_S", "0")), job.basis)


def finished_job(service, evaluations: int = 300) -> str:
    """A finished job with results and thumbnails in ``service``'s store (the vectors' ``$job``), run in-process."""
    from volserve.jobs.runner import run_search_job
    from volserve.jobs.spec import SearchJob
    store = service.store
    params = SearchJob.from_json({"kind": "tf_search", "synthetic": {"kind": "sphere", "size": 16},
                                  "budget": {"evaluations": evaluations}}).to_json()
    job = store.submit("tf_search", params, priority=1 << 30)  # ahead of anything the vectors queued
    claimed = store.claim("vectors", 10.0)
    assert claimed is not None and claimed.id == job.id, "a job worker took the fake job: run with workers=0"
    run_search_job(store, claimed, ".", lambda j, v: SyntheticEvaluator(0.0, j.basis))
    return job.id
