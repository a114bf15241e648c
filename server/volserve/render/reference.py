"""Float64 reference integrator: the ground truth for every error figure.

Same camera rays as the shaders, the TF evaluated exactly at every sample (never the
renderers' table: render/transfer.py's ``exact_classification``), exact trilinear
reconstruction in double precision, the compositing forms of ``raycast.frag`` — vectorised
over batches of rays. With the scene's own step and jitter it places samples where the GL
loop does (segment midpoints, or jittered around them), so GL and reference differ by
rounding, filtering and the table's stated error; with a fine step it converges (second
order) to the continuous volume rendering integral (thesis Eq. 2.19), and
:func:`converged_reference` halves the step until it has, for the error being measured.
"""

from __future__ import annotations

import numpy as np

from ..volume import Volume
from .geometry import box_bounds, unit_plane
from .lighting import WorldLight, world_lights
from .scene import Scene
from .transfer import exact_classification, reference_step

#: Samples per batch: bounds memory at ~ 8 arrays x 8 bytes x this.
_BATCH_SAMPLES = 2_000_000


def pcg_hash(v: np.ndarray) -> np.ndarray:
    """The PCG hash of rays.glsl in uint32 arithmetic."""
    v = v.astype(np.uint32)
    with np.errstate(over="ignore"):
        state = v * np.uint32(747796405) + np.uint32(2891336453)
        word = ((state >> ((state >> np.uint32(28)) + np.uint32(4))) ^ state) * np.uint32(277803737)
        return (word >> np.uint32(22)) ^ word


def jitter_offsets(pixels: np.ndarray, width: int, seed: int) -> np.ndarray:
    """Per-pixel ray start offsets in [0, 1), bit-identical inputs to the shader's hash."""
    idx = pixels[:, 0].astype(np.uint64) + pixels[:, 1].astype(np.uint64) * np.uint64(width)
    h = pcg_hash((idx + pcg_hash(np.array([seed & 0xFFFFFFFF], dtype=np.uint32))[0].astype(np.uint64))
                 .astype(np.uint64) & np.uint64(0xFFFFFFFF))
    return h.astype(np.float32).astype(np.float64) / 4294967296.0


def all_pixels(width: int, height: int) -> np.ndarray:
    rows, cols = np.mgrid[0:height, 0:width]
    return np.stack([cols.ravel(), rows.ravel()], axis=1)


def sample_pixels(width: int, height: int, count: int, seed: int = 1234) -> np.ndarray:
    """A seeded random subset of pixels (column, row), for images too big to integrate whole."""
    rng = np.random.default_rng(seed)
    flat = rng.choice(width * height, size=min(count, width * height), replace=False)
    return np.stack([flat % width, flat // width], axis=1)


def trilinear(data: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """Exact trilinear interpolation at continuous voxel indices xi[..., (x, y, z)], clamped to the grid."""
    nz, ny, nx = data.shape
    n = np.array([nx, ny, nz], dtype=np.float64)
    xi = np.clip(xi, 0.0, n - 1.0)
    i0 = np.minimum(np.floor(xi), n - 2).astype(np.intp)
    f = xi - i0
    x0, y0, z0 = i0[..., 0], i0[..., 1], i0[..., 2]
    fx, fy, fz = f[..., 0], f[..., 1], f[..., 2]
    d = data
    c00 = d[z0, y0, x0] * (1 - fx) + d[z0, y0, x0 + 1] * fx
    c10 = d[z0, y0 + 1, x0] * (1 - fx) + d[z0, y0 + 1, x0 + 1] * fx
    c01 = d[z0 + 1, y0, x0] * (1 - fx) + d[z0 + 1, y0, x0 + 1] * fx
    c11 = d[z0 + 1, y0 + 1, x0] * (1 - fx) + d[z0 + 1, y0 + 1, x0 + 1] * fx
    return (c00 * (1 - fy) + c10 * fy) * (1 - fz) + (c01 * (1 - fy) + c11 * fy) * fz


class ExactTf:
    """The scene's TF evaluated exactly at sample values: (straight rgb, tau·D0)."""

    def __init__(self, tf, value_range) -> None:
        self.tf, self.value_range = tf, value_range

    def __call__(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return exact_classification(self.tf, self.value_range, values)


def ray_intervals(scene: Scene, volume: Volume, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = box_bounds(volume.extent, scene.render.crop)
    with np.errstate(divide="ignore", invalid="ignore"):
        dd = np.where(np.abs(d) < 1e-30, 1e-30, d)
        ta, tb = (lo - o) / dd, (hi - o) / dd
    t0 = np.minimum(ta, tb).max(axis=1)
    t1 = np.maximum(ta, tb).min(axis=1)
    t0 = np.maximum(t0, 0.0)
    for plane in scene.render.clip_planes:
        # o, d are in the volume frame; a unit normal, so a tiny valid one is not taken as parallel
        *n, w = unit_plane(np.asarray(volume.direction, dtype=np.float64).T @ np.asarray(plane[:3], dtype=np.float64),
                           plane[3])
        n = np.asarray(n)
        nd = d @ n
        no = o @ n + w
        par = np.abs(nd) < 1e-30
        with np.errstate(divide="ignore", invalid="ignore"):
            tc = -no / nd
        t0 = np.where(~par & (nd > 0), np.maximum(t0, tc), t0)
        t1 = np.where(~par & (nd < 0), np.minimum(t1, tc), t1)
        t1 = np.where(par & (no < 0), -np.inf, t1)
    return t0, t1


def render_reference(scene: Scene, volume: Volume, width: int, height: int, *, step: float | None = None,
                     jitter: str = "scene", pixels: np.ndarray | None = None,
                     compositing: str | None = None, lit: dict | None = None) -> np.ndarray:
    """Premultiplied RGBA (float64) for ``pixels`` (N, 2) or the whole image (H, W, 4).

    Args:
        step: sample distance in voxels (default: the scene's step).
        jitter: "scene" places samples as GL does (midpoints, or the scene's seeded jitter
            around them), "midpoint" always at segment midpoints (ground truth).
        compositing: override the scene's compositing form.
        lit: resolution of the lit models' dense terms (light/frame_reference.py ``LitTerms``:
            directions, disk, step; medium=False drops the isotropic medium, for error studies).
    """
    whole = pixels is None
    if whole:
        pixels = all_pixels(width, height)
    opts = scene.render
    comp = compositing or opts.compositing
    table = ExactTf(scene.tf, volume.value_range)
    d0 = reference_step(volume)
    dt = (step if step is not None else opts.step) * d0
    if jitter == "scene" and opts.jitter:
        j_all = jitter_offsets(pixels, width, opts.seed)   # around the midpoint: 0.5 + (h - 0.5)
    else:
        j_all = np.full(len(pixels), 0.5)
    data = volume.data.astype(np.float64)
    spacing = np.array(volume.spacing)
    half_n = (np.array(volume.dims, dtype=np.float64) - 1) / 2
    o_all, d_all = scene.camera.rays(width, height, pixels)
    # Into the volume frame (world = R @ frame, R the volume's direction), as the planners do.
    rot = np.asarray(volume.direction, dtype=np.float64)
    o_all, d_all = o_all @ rot, d_all @ rot
    lights = tuple(_into_frame(lt, rot.T) for lt in world_lights(scene.lights, scene.camera))
    # The lit models' factors (AO, bleeding, shadows, spot and area), densely: light/frame_reference.py.
    from ..light.frame_reference import frame_terms
    terms = frame_terms(scene, volume, lights, **(lit or {}))
    t0_all, t1_all = ray_intervals(scene, volume, o_all, d_all)
    out = np.zeros((len(pixels), 4))
    bg = np.asarray(opts.background, dtype=np.float64)
    bg = np.array([*(bg[:3] * bg[3]), bg[3]])
    hit = t1_all > t0_all
    idx = np.nonzero(hit)[0]
    out[~hit] = bg
    if idx.size:
        k_all = np.maximum(np.ceil((t1_all[idx] - t0_all[idx]) / dt).astype(np.int64), 1)
        by_length = np.argsort(k_all)
        order, ks = idx[by_length], k_all[by_length]
        start = 0
        while start < len(order):
            # Rays sorted by sample count: grow the batch while batch size x longest ray fits the budget.
            end = start + 1
            while end < len(order) and (end - start + 1) * ks[end] <= _BATCH_SAMPLES:
                end += 1
            sel = order[start:end]
            out[sel] = _integrate(data, spacing, half_n, table, d0, dt, comp, opts, o_all[sel], d_all[sel],
                                  t0_all[sel], t1_all[sel], j_all[sel], int(ks[end - 1]), volume, lights, terms)
            start = end
        # Background behind the volume, as in the shader.
        out[idx] = out[idx] + (1.0 - out[idx, 3:4]) * bg
    return out.reshape(height, width, 4) if whole else out


def _into_frame(light: WorldLight, rot_t: np.ndarray) -> WorldLight:
    """A world light in the volume frame (its position/direction, spot beam and area edges through Rᵀ)."""
    from dataclasses import replace

    def f(v):
        return None if v is None else tuple(float(c) for c in rot_t @ np.asarray(v, dtype=np.float64))
    return replace(light, vector=f(light.vector), beam=f(light.beam), edge_u=f(light.edge_u), edge_v=f(light.edge_v))


def _integrate(data, spacing, half_n, table, d0, dt, comp, opts, o, d, t0, t1, j, kmax, volume,
               lights, terms=None) -> np.ndarray:
    k = np.arange(kmax, dtype=np.float64)[None, :]
    seg0 = t0[:, None] + k * dt
    valid = seg0 < t1[:, None]
    seg1 = np.minimum(seg0 + dt, t1[:, None])
    length = np.where(valid, seg1 - seg0, 0.0)
    ts = seg0 + j[:, None] * length      # midpoints (j = 0.5), partial last segment included
    p = o[:, None, :] + ts[..., None] * d[:, None, :]
    xi = p / spacing + half_n
    v = trilinear(data, xi)
    res = np.zeros((len(o), 4))
    if comp in ("mip", "minip", "average"):
        if table.tf.gradient_active:
            raise ValueError(f"gradient opacity has no meaning for the projection {comp!r} (render/scene.py refuses it)")
        if comp == "mip":
            val = np.where(valid, v, -np.inf).max(axis=1)
        elif comp == "minip":
            val = np.where(valid, v, np.inf).min(axis=1)
        else:
            val = (v * length).sum(axis=1) / np.maximum(length.sum(axis=1), 1e-300)
        if getattr(opts, "window", "tf") != "tf":   # render.window: grey by the window (render/window.py)
            from .window import Window, display_linear, grey, projection_window_of
            w = opts.window if isinstance(opts.window, Window) else projection_window_of(volume, comp, opts.crop)
            res[:, :3] = display_linear(grey(val, w))[:, None]
            res[:, 3] = 1.0
            return res
        rgb, tau = table(val)
        a = 1.0 - np.exp(-tau)
        res[:, :3] = rgb * a[:, None]
        res[:, 3] = a
        return res
    rgb, tau = table(v)
    grad = None
    go = table.tf.gradient_opacity
    if go is not None and go.active:
        # Gradient opacity scales tau (Eq. 2.28): f(|grad v|) of the exact gradient, data units per world length.
        grad = gradient(data, xi, spacing)
        tau = tau * go.factor(np.linalg.norm(grad, axis=-1))
    tau_len = np.where(valid, tau * length / d0, 0.0)
    if opts.shading:
        lit = None
        if terms is not None:   # dense factors where a sample can be seen (exp(-depth) bounds every form's T)
            from ..light.frame_reference import LIVE_TRANSMITTANCE, lit_factors
            live = (tau_len > 0) & (np.exp(-(np.cumsum(tau_len, axis=1) - tau_len)) > LIVE_TRANSMITTANCE)
            lit = (terms, *lit_factors(terms, lights, p, live))
        rgb = _shade(data, xi, p, rgb, d, opts, spacing, volume, lights, grad, lit)
    if comp == "extinction":
        depth_before = np.cumsum(tau_len, axis=1) - tau_len
        w = np.exp(-depth_before) * -np.expm1(-tau_len)
        res[:, :3] = (w[..., None] * rgb).sum(axis=1)
        res[:, 3] = -np.expm1(-tau_len.sum(axis=1))
    elif comp in ("alpha_first_order", "alpha_corrected"):
        # first order: alpha = tau dt (Eq. 2.25); corrected: 1 - (1 - alpha_0)^(dt/D0) = 1 - e^{-tau dt}
        a = np.minimum(tau_len, 1.0) if comp == "alpha_first_order" else -np.expm1(-tau_len)
        trans = np.cumprod(1.0 - a, axis=1)
        before = np.concatenate([np.ones((len(o), 1)), trans[:, :-1]], axis=1)
        res[:, :3] = ((before * a)[..., None] * rgb).sum(axis=1)
        res[:, 3] = 1.0 - trans[:, -1]
    else:
        raise ValueError(f"unknown compositing {comp!r}")
    return res


def gradient(data, xi, spacing) -> np.ndarray:
    """The gradient of the trilinear field by central differences at ±1 voxel per axis (include/gradient.glsl),
    data units per world length; indices clamp to the grid as the texture's edge clamp does."""
    g = np.empty(xi.shape)
    for axis in range(3):
        e = np.zeros(3)
        e[axis] = 1.0
        g[..., axis] = (trilinear(data, xi + e) - trilinear(data, xi - e)) / (2.0 * spacing[axis])
    return g


def _shade(data, xi, p, rgb, d, opts, spacing, volume, lights: tuple[WorldLight, ...],
           grad: np.ndarray | None = None, lit: tuple | None = None) -> np.ndarray:
    """Blinn–Phong summed over the lights, central differences of the trilinear field: shading.glsl.

    C·(k_a + k_d Σ I_l c_l |n·L_l|) + k_s Σ I_l c_l |n·H_l|^shininess, two-sided; point
    lights have L = normalize(p_light − p) and no distance falloff. ``grad``: :func:`gradient`, if known.
    ``lit``: (LitTerms, ambient factor (..., 3), light factors (..., n)) of a lit model
    (light/frame_reference.py): k_a is scaled by the first, light l's c_l by its factor.
    """
    from .volume_texture import value_mapping
    a, _ = value_mapping(volume)
    # In texel units per length, as the shader's on-the-fly gradient (its 1e-8 flat-region threshold).
    g = (gradient(data, xi, spacing) if grad is None else grad) / a
    length = np.linalg.norm(g, axis=-1)
    n = -g / np.maximum(length, 1e-300)[..., None]
    m = opts.material
    diff = np.zeros(rgb.shape)
    spec = np.zeros(rgb.shape)
    view = d[:, None, :]
    ambient, medium = m.ambient, np.zeros(rgb.shape)
    if lit is not None:
        ambient = m.ambient * lit[1]
    for i, light in enumerate(lights):
        if light.point:
            to = np.asarray(light.vector)[None, None, :] - p
            L = to / np.maximum(np.linalg.norm(to, axis=-1, keepdims=True), 1e-300)
        else:
            L = np.broadcast_to(np.asarray(light.vector), p.shape)
        h = L - view
        hl = np.linalg.norm(h, axis=-1)
        ndh = np.abs((n * h).sum(-1)) / np.maximum(hl, 1e-300)
        c = np.asarray(light.radiance)
        if lit is not None:
            c = c * lit[2][..., i:i + 1]
            medium += c
        diff += np.abs((n * L).sum(-1))[..., None] * c
        # A light straight behind the volume (L = view direction) has no half vector: no highlight.
        spec += np.where(hl > 1e-6, ndh ** m.shininess, 0.0)[..., None] * c
    shaded = rgb * (ambient + m.diffuse * diff) + m.specular * spec
    # No gradient: unlit, but the extinction model lights the medium isotropically (LIGHT_MEDIUM).
    flat = rgb * (ambient + m.diffuse * medium) if lit is not None and lit[0].medium else rgb
    return np.where((length < 1e-8)[..., None], flat, shaded)


#: A pixel is covered where either image's alpha exceeds this (issue 9: RMSE over content).
COVERED_ALPHA = 1e-3


def error_metrics(image: np.ndarray, reference: np.ndarray) -> dict:
    """RMSE, max abs error and PSNR (peak 1) on premultiplied RGBA, over the whole image and
    over covered pixels (either alpha > :data:`COVERED_ALPHA`); rank and compare on ``rmse_covered``.

    ``image``/``reference`` are (..., 4): whole images or (N, 4) sampled pixels.
    """
    img = np.asarray(image, dtype=np.float64)
    ref = np.asarray(reference, dtype=np.float64)
    diff = img - ref
    mse = float(np.mean(diff ** 2)) if diff.size else 0.0
    covered = (img[..., 3] > COVERED_ALPHA) | (ref[..., 3] > COVERED_ALPHA)
    n_cov = int(covered.sum())
    mse_cov = float(np.mean(diff[covered] ** 2)) if n_cov else 0.0
    return {"rmse": mse ** 0.5, "rmse_covered": mse_cov ** 0.5,
            "max_abs": float(np.abs(diff).max()) if diff.size else 0.0,
            "covered": n_cov / max(1, covered.size),
            "psnr": float("inf") if mse == 0 else float(10 * np.log10(1.0 / mse))}


def converged_reference(scene: Scene, volume: Volume, width: int, height: int, *, measured: float | None = None,
                        images: list[np.ndarray] | None = None, pixels: np.ndarray | None = None,
                        start: float = 0.25, finest: float = 1 / 64,
                        compositing: str | None = None, lit: dict | None = None) -> tuple[np.ndarray, dict]:
    """Ground truth for this scene: the midpoint reference at steps start, start/2, ... until
    one halving changes the image (covered RMSE) by less than a tenth of the error being
    measured: ``measured``, or the smallest covered RMSE of ``images`` against the newest
    truth (re-taken after each halving). Stops at ``finest`` (then ``converged`` is False).

    Returns (image, {"gt_step", "gt_change", "converged"}); the image is the finer of the last pair.
    """
    if measured is None and not images:
        raise ValueError("converged_reference needs the error it is for: measured= or images=")

    def ref(step):
        return render_reference(scene, volume, width, height, step=step, jitter="midpoint", pixels=pixels,
                                compositing=compositing, lit=lit)
    prev, step = ref(start), start
    while True:
        step /= 2
        cur = ref(step)
        change = error_metrics(prev, cur)["rmse_covered"]
        target = measured if measured is not None else min(error_metrics(i, cur)["rmse_covered"] for i in images)
        if change < 0.1 * target or step <= finest:
            return cur, {"gt_step": step, "gt_change": change, "converged": bool(change < 0.1 * target)}
        prev = cur
