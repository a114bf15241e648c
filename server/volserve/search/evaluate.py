"""The candidate evaluator: unit-cube points → single-colour TFs → N rendered views → VDE metric (thesis Fig. 3.3).

The search decides opacity only (thesis 3.7), so a candidate renders in one
colour (white) with the basis opacity sampled into the 8-bit TF of
:data:`.space.TF_ENTRIES` entries at the volume's value range. Views sit on a
Fibonacci sphere around the volume (any N spreads evenly and no view looks
along the camera's up axis), each framed like the server's default camera.

**Shading.** Off by default during the search: the thesis rates opacity, and
an unlit single-colour image is then a pure function of the accumulated
opacity. What turning it on changes, measured with ``python -m
volserve.search.evaluate DATASETS --sizes 64 --count 40 --compare-shading``
(40 random Gaussian candidates, 6 views at 64², 2-core llvmpipe; measured before the data footprint
and the 64² noise term below changed the ratings): lit
evaluations take 1.3× (neghip) to 2.4× (engine) as long; the ratings' rank
correlation lit vs unlit is 0.95 on engine and 1.00 on aneurism but −0.25 on
neghip, whose smooth blobs get their structure only from the lighting. Jitter is always off: the per-pixel hash
jitter is deterministic but adds pixel noise that the entropy rewards and
the noise term penalises, neither of which is a property of the TF.

**Empty space is the dataset's.** The metric leaves empty pixels out of the
entropy and counts non-empty ones for the coverage (Eqs. 3.5, 3.16). A pixel is
empty here when it is transparent *or* its ray meets no voxel above the
dataset's background — values in the lowest :data:`BACKGROUND_FRACTION` (4 %)
of the value range: the air of a scan, the zero of a simulation (73 % of
neghip's voxels are below 10 of 255; the phantoms' background is 0 plus
noise). That *data footprint* is rendered once per evaluator (a TF opaque
above the background, :attr:`CandidateEvaluator.footprint`). Why: a TF whose
tails reach the background value fills the volume's box with fog, and with
only transparency deciding what is empty, the box's silhouette differing from
view to view rated ~6.7 bits — above any structure — so that every one of a
Gaussian search's top 20 on neghip and on the phantoms was such a box (thesis
3.3 observes the opposite). Measured with ``volserve bench search --parts
phantoms``: 0 of 8 phantom materials isolated by a top-20 result with
transparency alone, all of them with the data footprint (docs/BENCHMARKS.md).
Haze over the background is still rendered (and shown in a result); it just
earns nothing.

Only :func:`render_views` touches the render core (``Renderer().render`` and
``Scene.from_json``): the render core is being refactored, and a rename must
be absorbed in that one function.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..volume import Volume
from .metric import VdeParams, gray8, vde_scores
from .space import TF_ENTRIES, ParameterSpace, space as space_of

#: Thesis Table 3.1: number of viewpoints.
DEFAULT_VIEWS = 6
#: Search resolution (square images); the issue's target budget is met at 64² on 2 cores.
DEFAULT_SIZE = 64
#: Data values in this lowest fraction of the value range are the dataset's background (see above).
BACKGROUND_FRACTION = 0.04


@dataclass
class RenderCore:
    """Holds the render core's renderer (one GL context), created on first use by :func:`render_views`."""

    renderer: Any = None


def render_views(core: RenderCore, volume: Volume, tf: dict, cameras: list[dict], size: int,
                 render: dict, one_pass: bool = True) -> np.ndarray:
    """Premultiplied RGBA views (V, size, size, 4) of ``volume`` with scene JSON parts ``tf`` and ``render``.

    The one adapter to the render core (see the module docstring). ``one_pass``: every view in one plan
    and one read-back (:mod:`.views`); False renders them as separate frames (the measured baseline).
    """
    return render_candidates(core, volume, [tf], cameras, size, render, one_pass)[0]


def render_candidates(core: RenderCore, volume: Volume, tfs: list[dict], cameras: list[dict], size: int,
                      render: dict, one_pass: bool = True) -> np.ndarray:
    """Views (B, V, size, size, 4) of B candidate TFs; with ``one_pass`` all B·V views are one plan
    (a row of views per candidate) read back once."""
    from ..render.plan import VolumeMeta
    from ..render.renderer import Renderer
    from ..render.resources import BuildContext
    from ..render.scene import Scene
    from .views import split_views, views_plan

    if core.renderer is None:
        core.renderer = Renderer()
    # One scene per candidate, only its camera updated per view: the TF's resources (LUT, empty-space
    # map) are keyed by the TF version and built once per candidate, not once per view.
    scenes = [Scene.from_json({"tf": tf, "render": render, "camera": cameras[0]}) for tf in tfs]
    try:
        if not one_pass:
            out = []
            for scene in scenes:
                frames = []
                for k, camera in enumerate(cameras):
                    if k:
                        scene.update({"camera": camera})
                    frames.append(core.renderer.render(scene, volume, size, size))
                out.append(np.stack(frames))
            return np.stack(out)
        meta = VolumeMeta.of(volume)
        plans = [views_plan(scene, meta, cameras, size, row=b, rows=len(scenes)) for b, scene in enumerate(scenes)]
        plan = plans[0] if len(plans) == 1 else replace(plans[0], passes=tuple(p for pl in plans for p in pl.passes))
        sources = BuildContext(core.renderer.ctx, volumes={volume.version: volume},
                               tfs={scene.versions["tf"]: scene.tf for scene in scenes})
        frame = core.renderer.run(plan, sources)
        return split_views(frame, len(cameras), size, rows=len(scenes))
    finally:
        # A candidate's TF resources (table, LUT, empty-space map, ...) are never used again: release
        # them now instead of letting thousands of them fill the cache budget (on llvmpipe a 1.5 GiB
        # budget of textures grew a job worker's RSS by ~0.7 MiB per candidate, several GiB a search).
        done = {scene.versions["tf"] for scene in scenes}
        core.renderer.cache.drop(lambda node: getattr(node, "tf", None) in done)


def search_step(volume: Volume, size: int) -> float:
    """Ray step (voxels) for ``size``² views: a third of a pixel's width in voxels, between 1 and 4.

    The views fit the volume's bounding sphere, so a pixel spans about diagonal/size voxels: 64² views of a
    256³ volume have pixels 7 voxels wide, and a 1-voxel step resolves depth 7 times finer than the image
    resolves width. Measured on aneurism (64², 16 random Gaussian candidates): step 2 takes 2.1x less CPU
    than step 1 at a rank correlation of 0.98 of the ratings; ``volserve bench search`` (accuracy) compares
    the fast settings with a 256², step 0.5 reference.
    """
    return float(min(4.0, max(1.0, round(volume_depth(volume) / size / 3.0 * 2) / 2)))


def volume_depth(volume: Volume) -> float:
    """The volume's diagonal in reference steps (its smallest voxel spacing): the longest ray through it."""
    return float(np.linalg.norm(np.asarray(volume.extent, dtype=np.float64)) / min(volume.spacing)) + 1.0


def sphere_directions(n: int) -> np.ndarray:
    """``n`` unit vectors spread on a sphere (Fibonacci spiral about +y), shape (n, 3)."""
    k = np.arange(n, dtype=np.float64)
    y = 1.0 - (2.0 * k + 1.0) / n
    r = np.sqrt(1.0 - y * y)
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([r * np.cos(phi), y, r * np.sin(phi)], axis=1)


def view_cameras(volume: Volume, n: int, fov: float = 30.0) -> list[dict]:
    """Camera JSON for ``n`` views around ``volume``, each fitting the volume's bounding sphere."""
    radius = 0.5 * float(np.linalg.norm(volume.extent))
    dist = radius / math.sin(math.radians(fov) * 0.5) * 1.05
    return [{"position": [float(c) for c in d * dist], "target": [0.0, 0.0, 0.0], "up": [0.0, 1.0, 0.0],
             "projection": "perspective", "fov": fov} for d in sphere_directions(n)]


def opacity_tf_json(space: ParameterSpace, u: np.ndarray, domain: tuple[float, float],
                    color: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> dict:
    """A single-colour points TF: the basis opacity at :data:`TF_ENTRIES` evenly spaced data values.

    A points TF because the colormaps colour by data value and the search must
    not: one colour, opacity from the basis.
    """
    lo, hi = float(domain[0]), float(domain[1])
    x = np.linspace(0.0, 1.0, TF_ENTRIES)
    alpha = space.opacity(u, x)
    return {"points": [{"x": lo + (hi - lo) * float(t), "rgba": [*color, float(a)]} for t, a in zip(x, alpha)],
            "domain": [lo, hi]}


@dataclass
class CandidateEvaluator:
    """Rates unit-cube points of ``space`` on ``volume``: the search's objective (a batch → scores callable)."""

    volume: Volume
    space: ParameterSpace
    views: int = DEFAULT_VIEWS
    size: int = DEFAULT_SIZE
    shading: bool = False
    #: ray step in voxels; "auto": :func:`search_step` (matched to the views' pixel size); None: the default
    step: float | str | None = "auto"
    #: None: :meth:`VdeParams.for_resolution` of ``size`` (the literal Table 3.1 noise term rates every
    #: render 0 at search resolution; see there).
    metric: VdeParams | None = None
    core: RenderCore = field(default_factory=RenderCore)
    evaluations: int = 0
    #: all views of a candidate in one plan and one read-back (:mod:`.views`); False: a frame per view
    one_pass: bool = True
    #: candidates rendered together (rows of one target) when the search hands over several points
    batch: int = 1

    def __post_init__(self) -> None:
        lo, hi = self.volume.value_range
        self.domain = (lo, hi) if hi > lo else (lo - 0.5, hi + 0.5)
        # Offsets are hazes across the volume (space.py): scaled to its diagonal in reference steps.
        self.space = self.space.for_depth(volume_depth(self.volume))
        self.cameras = view_cameras(self.volume, self.views)
        if self.metric is None:
            self.metric = VdeParams.for_resolution(self.size)

    def render_options(self) -> dict:
        opts: dict[str, Any] = {"shading": self.shading, "jitter": False}
        if self.step == "auto":
            opts["step"] = search_step(self.volume, self.size)
        elif self.step is not None:
            opts["step"] = float(self.step)
        return opts

    def images(self, u: np.ndarray, size: int | None = None) -> np.ndarray:
        """The candidate's views, (V, H, W, 4) premultiplied RGBA."""
        tf = opacity_tf_json(self.space, np.asarray(u, dtype=np.float64), self.domain)
        return render_views(self.core, self.volume, tf, self.cameras, size or self.size, self.render_options(),
                            self.one_pass)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
        scores = np.empty(len(pts))
        step = max(1, self.batch) if self.one_pass else 1
        foot = self.footprint
        for i in range(0, len(pts), step):
            tfs = [opacity_tf_json(self.space, u, self.domain) for u in pts[i:i + step]]
            views = render_candidates(self.core, self.volume, tfs, self.cameras, self.size, self.render_options(),
                                      self.one_pass)
            gray, ne = gray8(views)
            ne &= foot[None]
            scores[i:i + step] = vde_scores(gray, ne, self.metric).m
        self.evaluations += len(pts)
        return scores

    @property
    def footprint(self) -> np.ndarray:
        """(V, size, size) bool: the pixels whose ray meets a voxel above the background (module docstring)."""
        if getattr(self, "_footprint", None) is None:
            lo, hi = self.domain
            t = lo + BACKGROUND_FRACTION * (hi - lo)
            edge = t + 1e-6 * (hi - lo)
            tf = {"points": [{"x": lo, "rgba": [1, 1, 1, 0]}, {"x": t, "rgba": [1, 1, 1, 0]},
                             {"x": edge, "rgba": [1, 1, 1, 1]}, {"x": hi, "rgba": [1, 1, 1, 1]}], "domain": [lo, hi]}
            views = render_views(self.core, self.volume, tf, self.cameras, self.size, self.render_options(),
                                 self.one_pass)
            self._footprint = views[..., 3] >= 0.5
        return self._footprint

    def thumbnail(self, u: np.ndarray, size: int = 64) -> np.ndarray:
        """8-bit gray thumbnail of the first view (for the grouping of Eqs. 3.30–3.31)."""
        gray, _ = gray8(self.images(u, size)[:1])
        return gray[0]

    def thumbnail_image(self, u: np.ndarray, size: int = 96) -> tuple[np.ndarray, bytes]:
        """The first view at ``size``²: its 8-bit gray image (grouping) and a PNG of it over black (gallery)."""
        from ..render.encode import encode_frame
        img = self.images(u, size)[0]
        gray, _ = gray8(img[None])
        over_black = img.copy()
        over_black[..., 3] = 1.0          # premultiplied colour over black is the colour itself
        return gray[0], encode_frame(over_black, "png")


# -- measurement: evaluations per second -----------------------------------------------------------------------

def measure(paths: list[str], sizes: list[int], views: int, count: int, shading: bool, seed: int) -> list[dict]:
    """Evaluations/second of random Gaussian candidates (after one warm-up evaluation)."""
    from ..volume.readers import open_volume

    rng = np.random.default_rng(seed)
    rows = []
    for path in paths:
        vol = open_volume(path)
        for s in sizes:
            ev = CandidateEvaluator(vol, space_of("gaussian"), views=views, size=s, shading=shading)
            pts = rng.random((count, ev.space.dim))
            ev(pts[:1])
            t = time.perf_counter()
            scores = ev(pts)
            dt = time.perf_counter() - t
            rows.append({"dataset": vol.name, "size": s, "views": views, "shading": shading,
                         "evals_per_s": count / dt, "ms_per_eval": 1e3 * dt / count,
                         "mean_score": float(scores.mean())})
    return rows


def _ranks(v: np.ndarray) -> np.ndarray:
    """Ranks with ties averaged (for Spearman's ρ)."""
    order = np.argsort(v, kind="stable")
    r = np.empty(len(v))
    r[order] = np.arange(len(v), dtype=np.float64)
    for value in np.unique(v):
        tie = v == value
        r[tie] = r[tie].mean()
    return r


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    ra, rb = _ranks(np.asarray(a)), _ranks(np.asarray(b))
    if ra.std() == 0 or rb.std() == 0:
        return float("nan")
    return float(np.corrcoef(ra, rb)[0, 1])


def compare_shading(path: str, size: int, count: int, seed: int, views: int = DEFAULT_VIEWS) -> dict:
    """What shading changes in the ratings: the same random Gaussian candidates rated unlit and lit."""
    from ..volume.readers import open_volume

    vol = open_volume(path)
    pts = np.random.default_rng(seed).random((count, 4))
    out: dict[str, Any] = {"dataset": vol.name, "size": size, "views": views, "candidates": count}
    scores = {}
    core = RenderCore()
    for shading in (False, True):
        ev = CandidateEvaluator(vol, space_of("gaussian"), views=views, size=size, shading=shading, core=core)
        ev(pts[:1])
        t = time.perf_counter()
        scores[shading] = ev(pts)
        out[f"ms_per_eval_{'lit' if shading else 'unlit'}"] = 1e3 * (time.perf_counter() - t) / count
    off, on = scores[False], scores[True]
    k = max(1, count // 10)
    out.update({"spearman": spearman(off, on), "mean_unlit": float(off.mean()), "mean_lit": float(on.mean()),
                f"top{k}_overlap": len(set(np.argsort(-off)[:k]) & set(np.argsort(-on)[:k])) / k,
                "zero_unlit": int((off == 0).sum()), "zero_lit": int((on == 0).sum())})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description="Measure candidate evaluations per second of the TF search.")
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--sizes", default="64,128,256")
    ap.add_argument("--views", type=int, default=DEFAULT_VIEWS)
    ap.add_argument("--count", type=int, default=10)
    ap.add_argument("--shading", action="store_true")
    ap.add_argument("--compare-shading", action="store_true",
                    help="rate the same candidates unlit and lit (rank correlation, top-10%% overlap)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    if args.compare_shading:
        rows = [compare_shading(p, s, args.count, args.seed, args.views) for p in args.datasets for s in sizes]
    else:
        rows = measure(args.datasets, sizes, args.views, args.count, args.shading, args.seed)
    print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
