"""Slice views of the desktop viewer (issue 11 item 2): axial, coronal and sagittal, linked by one crosshair.

Thin, like the page's js/slices.js: each view is a scene on the open volume with the renderer
server.hello names in ``capabilities.slices`` (``render.slice``, ``render.window``) and an orthographic camera facing its
plane, streamed by its own subscription; the views' directions are server.hello's standard
views (``capabilities.orientation.views``: axial from below, coronal from the front,
sagittal from the patient's left). World space is LPS centred on the volume.

:class:`SliceLink` runs on the viewer's asyncio loop and reports ``("slice", name, ppm,
header)`` events; :class:`SlicePanel` is the Tk side: three canvases where a click moves the
crosshair, the wheel moves through slices and a right-drag changes the window.
"""

from __future__ import annotations

import asyncio
import math
from typing import Any, Callable

import numpy as np

#: (view name, standard view it looks from, colour of its crosshair line)
PLANES = (("axial", "inferior", "#e8574f"), ("coronal", "anterior", "#52c46b"), ("sagittal", "left", "#e8c547"))
VIEW_SIZE = (220, 200)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


class Geometry:
    """The volume's box in world space from ``volume.info`` (dims, spacing, orientation.direction)."""

    def __init__(self, info: dict[str, Any]) -> None:
        self.dims = np.asarray(info.get("dims", [2, 2, 2]), dtype=np.float64)
        self.spacing = np.asarray(info.get("spacing", [1, 1, 1]), dtype=np.float64)
        o = info.get("orientation") or {}
        self.direction = np.asarray(o.get("direction") or np.eye(3), dtype=np.float64)
        self.extent = (self.dims - 1) * self.spacing
        bits = (np.arange(8)[:, None] >> np.arange(3)[None, :]) & 1
        self.corners = (np.where(bits == 1, 0.5, -0.5) * self.extent) @ self.direction.T
        lo, hi = info.get("value_range", [0.0, 1.0])
        self.value_range = (float(lo), float(hi))

    def clamp(self, p: np.ndarray) -> np.ndarray:
        q = np.clip(self.direction.T @ p, -0.5 * self.extent, 0.5 * self.extent)
        return self.direction @ q


class SliceView:
    """One plane: its basis (normal towards the camera, screen right and up) and camera JSON."""

    def __init__(self, name: str, view: dict[str, Any], geom: Geometry, size: tuple[int, int]) -> None:
        self.name = name
        self.n = _unit(view["direction"])
        up = _unit(view["up"])
        fwd = -self.n
        self.right = _unit(np.cross(fwd, up))
        self.up = np.cross(self.right, fwd)
        self.geom = geom
        self.size = size
        self.scene_id: str | None = None
        self.sub: Any = None

    @property
    def height(self) -> float:
        w, h = self.size
        xs = np.abs(self.geom.corners @ self.right).max()
        ys = np.abs(self.geom.corners @ self.up).max()
        return float(1.04 * max(2 * ys, 2 * xs / (w / h), 1e-6))

    def camera(self) -> dict[str, Any]:
        dist = 2 * max(1.0, float(np.linalg.norm(self.geom.extent)))
        return {"position": list(self.n * dist), "target": [0.0, 0.0, 0.0], "up": list(self.up),
                "projection": "orthographic", "height": self.height}

    def world_at(self, u: float, v: float, cursor: np.ndarray) -> np.ndarray:
        """World point at view coordinates u, v in [-1, 1] (right, up), on the plane through ``cursor``."""
        w, h = self.size
        p = self.right * u * 0.5 * self.height * (w / h) + self.up * v * 0.5 * self.height
        return p + self.n * float((cursor - p) @ self.n)

    def view_of(self, p: np.ndarray) -> tuple[float, float]:
        w, h = self.size
        return (float(p @ self.right) / (0.5 * self.height * (w / h)), float(p @ self.up) / (0.5 * self.height))

    def step(self) -> float:
        """One voxel step along the normal: the spacing of the voxel axis closest to it."""
        a = int(np.argmax(np.abs(self.geom.direction.T @ self.n)))
        return float(self.geom.spacing[a])


class SliceLink:
    """The three slice scenes and streams, on the viewer's loop; events go to ``events``."""

    def __init__(self, events: Any, to_ppm: Callable[[Any, tuple[int, int]], bytes]) -> None:
        self.events = events
        self.to_ppm = to_ppm
        self.client: Any = None
        self.views: dict[str, SliceView] = {}
        self.geom: Geometry | None = None
        self.cursor = np.zeros(3)
        self.window = {"center": 0.5, "width": 1.0}
        self.tasks: list[asyncio.Future] = []
        self.caps: dict[str, Any] = {}

    def _render(self, view: SliceView) -> dict[str, Any]:
        sc = self.caps.get("slices") or {}
        return {"renderer": sc.get("renderer"), "compositing": (sc.get("compositing") or [None])[0],
                "window": dict(self.window),
                "slice": {"origin": [float(c) for c in self.cursor], "normal": [float(c) for c in view.n], "axis": None},
                "interactive": {"scale": 1.0}, "background": [0, 0, 0, 1]}

    async def open(self, client: Any, volume_id: str, info: dict[str, Any], capabilities: dict[str, Any],
                   size: tuple[int, int] = VIEW_SIZE) -> None:
        """Three scenes on the volume; nothing when server.hello names no plane renderer (capabilities.slices)."""
        await self.close()
        self.client = client
        self.caps = capabilities
        if not (capabilities.get("slices") or {}).get("renderer"):
            return
        self.geom = Geometry(info)
        self.cursor = np.zeros(3)
        lo, hi = self.geom.value_range
        self.window = {"center": 0.5 * (lo + hi), "width": max(hi - lo, 1e-6)}
        views = (capabilities.get("orientation") or {}).get("views") or {}
        for name, look, _ in PLANES:
            if look not in views:
                continue
            v = SliceView(name, views[look], self.geom, size)
            scene = await client.create_scene(volume_id, camera=v.camera(), render=self._render(v))
            v.scene_id = scene.id
            v.sub = await client.subscribe(scene.id, *size, format="png")
            self.views[name] = v
            self.tasks.append(asyncio.ensure_future(self._consume(v)))

    async def close(self) -> None:
        for t in self.tasks:
            t.cancel()
        # Wait for them to end (one may be converting a frame in a thread): a task left pending
        # when the loop closes is "destroyed but pending".
        await asyncio.gather(*self.tasks, return_exceptions=True)
        self.tasks = []
        for v in self.views.values():
            for step in (v.sub.close() if v.sub else None, self.client.delete_scene(v.scene_id) if v.scene_id else None):
                if step is None:
                    continue
                try:
                    await step
                except Exception:  # noqa: BLE001 - ids die with the volume anyway
                    pass
        self.views = {}

    async def _consume(self, v: SliceView) -> None:
        async for frame in v.sub:
            if v.sub.pending():
                continue
            ppm = await asyncio.to_thread(self.to_ppm, frame, v.size)
            self.events.put(("slice", v.name, ppm, dict(frame.header)))

    async def _update(self, names, **parts: Any) -> None:
        for name in names:
            v = self.views.get(name)
            if v is not None and v.scene_id is not None:
                await self.client.update_scene(v.scene_id, **({"render": self._render(v)} | parts))

    # Gestures (on the loop) -----------------------------------------------------------------------
    async def move_cursor(self, name: str, u: float, v: float) -> None:
        view = self.views[name]
        assert self.geom is not None
        self.cursor = self.geom.clamp(view.world_at(u, v, self.cursor))
        await self._update([n for n in self.views if n != name])
        self.events.put(("crosshair", self.cursor.tolist()))

    async def step(self, name: str, steps: int) -> None:
        view = self.views[name]
        assert self.geom is not None
        d = self.geom.corners @ view.n
        t = float(np.clip(self.cursor @ view.n + steps * view.step(), d.min(), d.max()))
        self.cursor = self.cursor + view.n * (t - float(self.cursor @ view.n))
        await self._update([name])
        self.events.put(("crosshair", self.cursor.tolist()))

    async def set_window(self, center: float, width: float) -> None:
        self.window = {"center": float(center), "width": max(float(width), 1e-6)}
        await self._update(list(self.views))
        self.events.put(("window", dict(self.window)))


class SlicePanel:
    """The Tk side: a column of three canvases with their crosshair lines and labels."""

    def __init__(self, parent: Any, submit: Callable[[Any, str], Any], link: SliceLink) -> None:
        import tkinter as tk
        from tkinter import ttk
        self.link = link
        self.submit = submit
        self.frame = ttk.Frame(parent)
        self.canvases: dict[str, Any] = {}
        self.photos: dict[str, Any] = {}
        self.items: dict[str, int] = {}
        self.frames_shown: dict[str, int] = {}
        #: header of the frame each view shows (quality still/interactive, version)
        self.headers: dict[str, dict[str, Any]] = {}
        self._drag: tuple[str, int, int, dict] | None = None
        w, h = VIEW_SIZE
        for name, _, colour in PLANES:
            ttk.Label(self.frame, text=name.capitalize(), foreground=colour).pack(anchor="w")
            c = tk.Canvas(self.frame, width=w, height=h, background="#000", highlightthickness=0)
            c.pack(pady=(0, 4))
            self.items[name] = c.create_image(w // 2, h // 2, anchor="center")
            c.bind("<ButtonPress-1>", lambda e, n=name: self._click(n, e))
            c.bind("<B1-Motion>", lambda e, n=name: self._click(n, e))
            c.bind("<ButtonPress-3>", lambda e, n=name: self._press3(n, e))
            c.bind("<B3-Motion>", lambda e, n=name: self._drag3(e))
            c.bind("<MouseWheel>", lambda e, n=name: self.wheel(n, 1 if e.delta > 0 else -1))
            c.bind("<Button-4>", lambda e, n=name: self.wheel(n, 1))
            c.bind("<Button-5>", lambda e, n=name: self.wheel(n, -1))
            self.canvases[name] = c
            self.frames_shown[name] = 0
        self.window_var = tk.StringVar()
        ttk.Label(self.frame, textvariable=self.window_var, foreground="#777").pack(anchor="w")

    def _uv(self, name: str, e: Any) -> tuple[float, float]:
        w, h = VIEW_SIZE
        return 2 * e.x / w - 1, 1 - 2 * e.y / h

    def _click(self, name: str, e: Any) -> None:
        if name in self.link.views:
            self.submit(self.link.move_cursor(name, *self._uv(name, e)), "moving the crosshair")

    def wheel(self, name: str, clicks: int) -> None:
        if name in self.link.views:
            self.submit(self.link.step(name, clicks), "moving the slice")

    def _press3(self, name: str, e: Any) -> None:
        self._drag = (name, e.x, e.y, dict(self.link.window))

    def _drag3(self, e: Any) -> None:
        if self._drag is None:
            return
        _, x0, y0, w0 = self._drag
        width = w0["width"] * math.exp((e.x - x0) * 0.006)
        self.submit(self.link.set_window(w0["center"] - (e.y - y0) * w0["width"] * 0.004, width), "window/level")

    def show(self, name: str, ppm: bytes, header: dict[str, Any] | None = None) -> None:
        import tkinter as tk
        self.headers[name] = dict(header or {})
        photo = tk.PhotoImage(data=ppm, format="PPM")
        self.canvases[name].itemconfigure(self.items[name], image=photo)
        self.photos[name] = photo
        self.frames_shown[name] += 1
        self.draw_crosshair()

    def draw_crosshair(self) -> None:
        w, h = VIEW_SIZE
        colours = {n: c for n, _, c in PLANES}
        for name, c in self.canvases.items():
            c.delete("crosshair")
            view = self.link.views.get(name)
            if view is None:
                continue
            u, v = view.view_of(self.link.cursor)
            x, y = (u + 1) / 2 * w, (1 - v) / 2 * h
            for other, ov in self.link.views.items():
                if other == name:
                    continue
                # The other plane cuts this one along the line through the cursor perpendicular to its normal.
                dr, du = float(ov.n @ view.up), -float(ov.n @ view.right)
                c.create_line(x - dr * (w + h), y + du * (w + h), x + dr * (w + h), y - du * (w + h),
                              fill=colours[other], tags="crosshair")
        win = self.link.window
        self.window_var.set(f"W {win['width']:.4g}  L {win['center']:.4g}")
