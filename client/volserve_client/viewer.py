"""Thin desktop viewer of a volserve server (Tkinter).

    python -m volserve_client.viewer ws://127.0.0.1:8765/ws [--token T] [--dataset PATH|synthetic:KIND]

The network side is the client library's :class:`~volserve_client.AsyncClient` running
on an asyncio loop in a background thread (:class:`Link`); it decodes frames there and
hands them, with every other result and error, to Tk through a :class:`queue.Queue`
that :class:`ViewerApp` polls with ``after()``. The Tk main loop never waits on the
network. Left-drag orbits (the turntable of ``client/web/js/camera.js``), right-drag
pans, the wheel zooms; ``s`` saves a PNG screenshot at twice the canvas size.

Thin by design: the renderers, the compositing forms each supports, the presets and the
default render options come from ``server.hello`` (and ``tf.presets``); the panel shows the
scene as the server normalised it. Nothing here knows a default of its own.
"""

from __future__ import annotations

import argparse
import asyncio
import copy
import math
import queue
import threading
import time
import tkinter as tk
from collections import deque
from concurrent.futures import Future
from pathlib import Path
from tkinter import ttk
from typing import Any, Coroutine

import numpy as np

from .client import AsyncClient, Hello, Preset, SceneVersion, Subscription
from .frames import Frame
from .slices import SliceLink, SlicePanel

#: The canvas colour; frames with alpha (PNG) are composited over it.
BACKGROUND = (16, 16, 20)
#: The render options the side panel edits (their choices and defaults come from server.hello).
PANEL_RENDER = ("renderer", "compositing", "step", "shading", "illumination", "output")
POLL_MS = 15
RESIZE_DEBOUNCE_MS = 250
Size = tuple[int, int]
Vec = tuple[float, float, float]

# -- turntable camera (a port of client/web/js/camera.js) --------------------------------------

_DEG = math.pi / 180.0
_MAX_ELEVATION = 89 * _DEG


def _norm(a: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(a))
    return a / n if n > 0 else np.zeros(3)


def _ground_axes(up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit axes perpendicular to ``up``; e2 is azimuth 0 (+Z for up = +Y)."""
    seed = np.array([0.0, 0.0, 1.0]) if abs(up[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = _norm(np.cross(up, seed))
    return e1, _norm(np.cross(e1, up))


class OrbitCamera:
    """Orbit, zoom and pan around a target; produces the protocol's camera JSON."""

    def __init__(self) -> None:
        self.target = np.zeros(3)
        self.up = np.array([0.0, 1.0, 0.0])
        self.distance = 3.0
        self.azimuth = 0.0      # radians about ``up``
        self.elevation = 0.0    # radians above the ground plane
        self.projection = "perspective"
        self.fov = 30.0
        self.height = 2.0

    @property
    def position(self) -> np.ndarray:
        e1, e2 = _ground_axes(self.up)
        ce = math.cos(self.elevation)
        d = e1 * ce * math.sin(self.azimuth) + e2 * ce * math.cos(self.azimuth) + self.up * math.sin(self.elevation)
        return self.target + d * self.distance

    def orbit(self, dx: float, dy: float, speed: float = 0.008) -> None:
        """Turntable orbit by screen-space pixel deltas."""
        self.azimuth -= dx * speed
        self.elevation = max(-_MAX_ELEVATION, min(_MAX_ELEVATION, self.elevation + dy * speed))
        self.azimuth = math.atan2(math.sin(self.azimuth), math.cos(self.azimuth))

    def zoom(self, factor: float) -> None:
        """Zoom by a factor (> 1 moves away)."""
        f = max(0.05, min(20.0, factor))
        if self.projection == "orthographic":
            self.height = max(1e-6, self.height * f)
        else:
            self.distance = max(1e-6, self.distance * f)

    def pan(self, dx: float, dy: float, viewport_height: int) -> None:
        """Move the target (and the eye with it) so the scene follows the pointer."""
        forward = _norm(self.target - self.position)
        right = _norm(np.cross(forward, self.up))
        up = np.cross(right, forward)
        h = self.height if self.projection == "orthographic" else 2 * self.distance * math.tan(self.fov * 0.5 * _DEG)
        s = h / max(1, viewport_height)
        self.target = self.target + right * (-dx * s) + up * (dy * s)

    def to_json(self) -> dict[str, Any]:
        r = lambda v: [round(float(c), 6) for c in v]  # noqa: E731
        return {"position": r(self.position), "target": r(self.target), "up": r(self.up),
                "projection": self.projection, "fov": round(self.fov, 6), "height": round(self.height, 6)}

    @classmethod
    def from_json(cls, cam: dict[str, Any] | None) -> "OrbitCamera":
        """Adopt a protocol camera; the orbit angles are recovered from position − target."""
        c = cls()
        cam = cam or {}
        c.target = np.asarray(cam.get("target", c.target), dtype=float)
        c.up = _norm(np.asarray(cam.get("up", c.up), dtype=float))
        c.projection = cam.get("projection", c.projection)
        c.fov = float(cam.get("fov", c.fov))
        c.height = float(cam.get("height", c.height))
        if "position" in cam:
            off = np.asarray(cam["position"], dtype=float) - c.target
            d = float(np.linalg.norm(off))
            if d > 0:
                e1, e2 = _ground_axes(c.up)
                u = off / d
                c.distance = d
                c.elevation = max(-_MAX_ELEVATION, min(_MAX_ELEVATION, math.asin(max(-1.0, min(1.0, float(u @ c.up))))))
                c.azimuth = math.atan2(float(u @ e1), float(u @ e2))
        return c


# -- pixels ------------------------------------------------------------------------------------

def _resize(img: np.ndarray, width: int, height: int) -> np.ndarray:
    """Bilinear resize of an (H, W, C) float image (interactive frames come smaller)."""
    h, w = img.shape[:2]
    if (w, h) == (width, height):
        return img

    def axis(n_out: int, n_in: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x = np.clip((np.arange(n_out) + 0.5) * n_in / n_out - 0.5, 0, n_in - 1)
        i0 = np.floor(x).astype(int)
        return i0, np.minimum(i0 + 1, n_in - 1), (x - i0).astype(np.float32)

    y0, y1, wy = axis(height, h)
    x0, x1, wx = axis(width, w)
    rows = img[y0] * (1 - wy)[:, None, None] + img[y1] * wy[:, None, None]
    return rows[:, x0] * (1 - wx)[None, :, None] + rows[:, x1] * wx[None, :, None]


def frame_to_ppm(frame: Frame, size: Size | None = None, background: tuple[int, int, int] = BACKGROUND) -> bytes:
    """Decode a JPEG/PNG frame (:meth:`Frame.array`: Pillow), composite it over ``background``,
    scale it to ``size`` and return binary PPM bytes for ``tk.PhotoImage(data=..., format='PPM')``."""
    px = frame.array()
    if px.shape[2] in (1, 2):                       # grey (+ alpha)
        px = np.concatenate([np.repeat(px[:, :, :1], 3, axis=2), px[:, :, 1:]], axis=2)
    rgb = px[:, :, :3]
    if px.shape[2] == 4:                            # PNG: straight alpha, sRGB values
        a = px[:, :, 3:4]
        rgb = rgb * a + (np.asarray(background, dtype=np.float32) / 255.0) * (1 - a)
    if size is not None:
        rgb = _resize(rgb, *size)
    out = (np.clip(rgb, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    return b"P6\n%d %d\n255\n" % (out.shape[1], out.shape[0]) + out.tobytes()


def describe_error(e: BaseException) -> str:
    """One line for the status bar (the library raises the server's errors by class)."""
    text = str(e) or type(e).__name__
    return text.splitlines()[0][:300]


def parse_dataset(key: str) -> dict[str, Any]:
    """``PATH`` or ``synthetic:KIND[:SIZE]`` → volume.open params."""
    if key.startswith("synthetic:"):
        parts = key.split(":")
        spec: dict[str, Any] = {"kind": parts[1]}
        if len(parts) > 2:
            spec["size"] = int(parts[2])
        return {"synthetic": spec}
    return {"path": key}


def data_preset(listed: list[dict[str, Any]], modality: dict[str, Any] | None) -> str | None:
    """The preset a new volume starts from, as the web page picks it: for CT in Hounsfield units
    (``volume.info.modality``) the first CT preset that fits; otherwise none, so the server's first
    TF from the histogram shows. ``listed`` is ``tf.presets {volume}``'s answer."""
    if not (modality and modality.get("hounsfield")):
        return None
    return next((p["name"] for p in listed if p.get("group") == "CT" and p.get("fits", True)), None)


def raw_layout(text: str) -> dict[str, Any]:
    """``"X Y Z DTYPE [little|big] [HEADER_BYTES]"`` (what the raw dialog asks) → volume.upload's ``raw``.

    Raises:
        ValueError: not that shape.
    """
    parts = text.replace(",", " ").replace("x", " ").split()
    if len(parts) < 4:
        raise ValueError("give the size and type, e.g. 256 256 128 u2 (optionally little/big and header bytes)")
    raw: dict[str, Any] = {"dims": [int(v) for v in parts[:3]], "dtype": parts[3]}
    for extra in parts[4:]:
        if extra in ("little", "big"):
            raw["endian"] = extra
        else:
            raw["offset"] = int(extra)
    return raw


def guess_raw(name: str) -> str:
    """A starting text for the raw dialog from a name like ``vol_64x64x32_uint16.raw``."""
    import re
    m = re.search(r"(\d+)[x×](\d+)[x×](\d+)", name)
    dims = " ".join(m.groups()) if m else "64 64 64"
    words = {"uint8": "u1", "u8": "u1", "uint16": "u2", "u16": "u2", "int16": "i2", "float32": "f4", "float": "f4"}
    t = next((v for k, v in words.items() if k in name.lower()), "u1")
    return f"{dims} {t}"


# -- the network side --------------------------------------------------------------------------

class Link:
    """The connection, on an asyncio loop in a daemon thread; reports go to ``events``.

    Events are tuples: ``("connected", hello, datasets, presets)``, ``("opened", key, info,
    scene, preset)``, ``("updated", scene_version, more_pending)``, ``("frame", ppm, header,
    latency_ms)``, ``("gl", text)``, ``("saved", path, frame)``, ``("progress", phase, done,
    total)`` while an upload runs, ``("cancelled", name)``, ``("error", text)``; from the slice views
    (slices.py) ``("slice", name, ppm, header)``, ``("crosshair", point)``, ``("window", window)``.
    """

    def __init__(self, url: str, token: str | None, events: queue.Queue, fmt: str = "jpeg") -> None:
        self.url, self.token, self.events, self.fmt = url, token, events, fmt
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, name="volserve-viewer", daemon=True)
        self.client: AsyncClient | None = None
        self.presets: list[Preset] = []
        self.max_side = 4096
        self.scene_id: str | None = None
        self._volume_id: str | None = None
        self._sub: Subscription | None = None
        self._size: Size = (0, 0)
        self._gen = 0
        self._lock: asyncio.Lock | None = None
        self._pending: dict[str, Any] | None = None
        self._updater: asyncio.Future | None = None
        self._probes: deque[tuple[int, float]] = deque(maxlen=16)
        self._gl_known = False
        self._stopping = False
        self._upload: Future | None = None
        #: scene version of the newest answered scene.update (frames showing it carry it)
        self.version = 0
        #: the axial, coronal and sagittal views (slices.py) and server.hello's capabilities
        self.slices = SliceLink(events, frame_to_ppm)
        self.capabilities: dict[str, Any] = {}

    # Called from the Tk thread --------------------------------------------------------------
    def start(self) -> None:
        self.thread.start()
        self.submit(self._connect(), "connecting")

    def submit(self, coro: Coroutine[Any, Any, Any], what: str) -> Future:
        """Run a coroutine on the loop; an exception becomes an ``error`` event."""
        return asyncio.run_coroutine_threadsafe(self._guard(coro, what), self.loop)

    def open(self, key: str, size: Size) -> None:
        self.submit(self._open(key, size), f"opening {key}")

    def upload(self, paths: list[Path], size: Size, raw: dict[str, Any] | None = None) -> None:
        """Upload files (one volume file, or a folder's slices) and show the volume they make."""
        self._upload = self.submit(self._upload_files(paths, size, raw), f"uploading {paths[0].name}")

    def cancel_upload(self) -> None:
        """Stop the upload in progress (the client sends volume.cancel) or the server's read of it."""
        if self._upload is not None and not self._upload.done():
            self._upload.cancel()

    def resize(self, size: Size) -> None:
        self.submit(self._resize(size), "resizing the frame stream")

    def screenshot(self, size: Size, path: Path) -> None:
        self.submit(self._screenshot(size, path), "screenshot")

    def push(self, patch: dict[str, Any]) -> None:
        """Queue a scene.update; patches merge (latest wins) and at most one is in flight."""
        self.loop.call_soon_threadsafe(self._queue_update, copy.deepcopy(patch))

    def stop(self) -> None:
        if self.thread.is_alive():
            try:
                asyncio.run_coroutine_threadsafe(self._close(), self.loop).result(5)
            except Exception:  # noqa: BLE001 - closing is best effort
                pass
            self.loop.call_soon_threadsafe(self.loop.stop)
            self.thread.join(5)

    # On the loop ------------------------------------------------------------------------------
    async def _guard(self, coro: Coroutine[Any, Any, Any], what: str) -> Any:
        try:
            return await coro
        except Exception as e:  # noqa: BLE001 - shown in the status line, not as a traceback
            self.events.put(("error", f"{what}: {describe_error(e)}"))

    async def _connect(self) -> None:
        self._lock = asyncio.Lock()
        self.client = await AsyncClient.connect(self.url, self.token)
        hello = await self.client.hello("volserve_client.viewer")
        self.max_side = int(hello.limits.get("max_image_side", self.max_side))
        self._gl_known = bool(hello.capabilities.get("gl", {}).get("renderer"))
        self.capabilities = dict(hello.capabilities)
        datasets = await self.client.list_volumes()
        self.presets = await self.client.tf_presets()
        self.events.put(("connected", hello, datasets, self.presets))

    def _clamp(self, size: Size, scale: float = 1.0) -> Size:
        w, h = max(16, int(size[0] * scale)), max(16, int(size[1] * scale))
        s = min(1.0, self.max_side / max(w, h))
        return max(16, int(w * s)), max(16, int(h * s))

    async def _open(self, key: str, size: Size) -> None:
        assert self.client is not None and self._lock is not None
        async with self._lock:
            self._gen += 1
            self._pending = None
            await self._teardown()
            vol = await self.client.open_volume(**parse_dataset(key))
            await self._show(vol, key, size)

    async def _show(self, vol: Any, key: str, size: Size) -> None:
        """A scene of a volume just opened or uploaded, from the preset that fits it (if any), streamed."""
        assert self.client is not None
        self._volume_id = vol.id
        listed = (await self.client.call("tf.presets", {"volume": vol.id}))["presets"]
        info = await self.client.call("volume.info", {"id": vol.id})
        preset = data_preset(listed, info.get("modality"))
        parts = {"preset": preset} if preset else {}   # the server expands its TF and render options
        scene = await self.client.create_scene(vol, **parts)
        self.scene_id = scene.id
        self.version = scene.version or 0
        self.events.put(("opened", key, vol.info, scene.scene, preset or ""))
        await self._subscribe(size)
        await self.slices.open(self.client, vol.id, info, self.capabilities)

    async def _upload_files(self, paths: list[Path], size: Size, raw: dict[str, Any] | None) -> None:
        assert self.client is not None and self._lock is not None
        name = paths[0].parent.name if len(paths) > 1 else paths[0].name
        async with self._lock:
            self._gen += 1
            self._pending = None
            await self._teardown()
            try:
                vol = await self.client.upload_files(
                    paths if len(paths) > 1 else paths[0], name=None if len(paths) == 1 else name, raw=raw,
                    progress=lambda phase, done, total: self.events.put(("progress", phase, done, total)))
            except asyncio.CancelledError:
                self.events.put(("cancelled", name))
                raise
            finally:
                self.events.put(("progress", "done", 0, 0))
            await self._show(vol, f"{vol.info.name} (uploaded)", size)

    async def _teardown(self) -> None:
        """Drop the old stream, scene and volume; stale ids are not worth an error."""
        assert self.client is not None
        await self.slices.close()
        steps: list[Coroutine[Any, Any, None]] = []
        if self._sub is not None:
            steps.append(self._sub.close())
        if self.scene_id is not None:
            steps.append(self.client.delete_scene(self.scene_id))
        if self._volume_id is not None:
            steps.append(self.client.close_volume(self._volume_id))
        self._sub = self.scene_id = self._volume_id = None
        for step in steps:
            try:
                await step
            except Exception:  # noqa: BLE001
                pass

    async def _subscribe(self, size: Size) -> None:
        assert self.client is not None and self.scene_id is not None
        self._size = self._clamp(size)
        self._sub = await self.client.subscribe(self.scene_id, *self._size, format=self.fmt, quality=85)
        asyncio.ensure_future(self._consume(self._sub, self._size, self._gen))

    async def _resize(self, size: Size) -> None:
        assert self._lock is not None
        async with self._lock:
            if self.scene_id is None or self._clamp(size) == self._size:
                return
            if self._sub is not None:
                await self._sub.close()
            await self._subscribe(size)

    async def _consume(self, sub: Subscription, size: Size, gen: int) -> None:
        """Frames of one subscription → decoded PPM events (skipping ones a newer frame supersedes)."""
        while True:
            try:
                frame = await sub.__anext__()      # acked by the library as it is handed out
            except StopAsyncIteration:
                if self.client is not None and self.client.closed_reason and not self._stopping:
                    self.events.put(("error", f"disconnected: {self.client.closed_reason}"))
                return
            except Exception as e:  # noqa: BLE001 - frames.error: a render failed
                self.events.put(("error", f"render: {describe_error(e)}"))
                continue
            if sub.pending() or gen != self._gen:
                continue
            now = time.perf_counter()
            latency = self._latency(frame.version, now)
            ppm = await asyncio.to_thread(frame_to_ppm, frame, size)
            self.events.put(("frame", ppm, dict(frame.header), latency))
            if not self._gl_known and self.client is not None:
                self._gl_known = True   # the worker starts lazily: ask again once it rendered
                hello = await self.client.hello("volserve_client.viewer")
                self.events.put(("gl", hello.capabilities.get("gl", {}).get("renderer", "")))

    def _latency(self, version: int | None, now: float) -> float | None:
        """Milliseconds from sending the newest scene.update this frame shows to the frame's arrival."""
        if version is None:
            return None
        shown = [t0 for v, t0 in self._probes if v <= version]
        while self._probes and self._probes[0][0] <= version:
            self._probes.popleft()
        return (now - shown[-1]) * 1e3 if shown else None

    def _queue_update(self, patch: dict[str, Any]) -> None:
        p = self._pending
        if p is None:
            self._pending = patch
        else:
            if "preset" in patch:   # a preset replaces the TF and its render options: older edits of them are moot
                p.pop("tf", None)
                p.pop("render", None)
            for k, v in patch.items():
                p[k] = {**p[k], **v} if k == "render" and k in p else v
        if self._updater is None or self._updater.done():
            self._updater = asyncio.ensure_future(self._drain_updates())

    async def _drain_updates(self) -> None:
        while self._pending is not None and self.client is not None:
            patch, self._pending = self._pending, None
            if self.scene_id is None:
                return
            gen, t0 = self._gen, time.perf_counter()
            try:
                r = await self.client.update_scene(self.scene_id, **patch)
                self._probes.append((r.version, t0))
                self.version = max(self.version, r.version)
                if gen == self._gen and r.scene:
                    self.events.put(("updated", r, self._pending is not None))
            except Exception as e:  # noqa: BLE001
                if gen == self._gen:
                    self.events.put(("error", f"scene.update: {describe_error(e)}"))
                    await self._resync(gen)

    async def _resync(self, gen: int) -> None:
        """After a refused update, show the scene the server still has (the panel must not lie)."""
        try:
            assert self.client is not None and self.scene_id is not None
            scene = await self.client.get_scene(self.scene_id)
        except Exception:  # noqa: BLE001 - the error is already in the status line
            return
        if gen == self._gen:
            self.events.put(("updated", SceneVersion(scene.id, scene.version or 0, [], scene.versions,
                                                     {"render": scene.scene.get("render", {})}),
                             self._pending is not None))

    async def _screenshot(self, size: Size, path: Path) -> None:
        assert self.client is not None
        if self.scene_id is None:
            raise RuntimeError("no scene yet")
        w, h = self._clamp(size, 2.0)
        frame = await self.client.render(self.scene_id, w, h, format="png")
        await asyncio.to_thread(frame.save, path)
        self.events.put(("saved", path, frame))

    async def _close(self) -> None:
        self._stopping = True
        try:                           # its frame tasks end before the loop does
            await asyncio.wait_for(self.slices.close(), 5)
        except Exception:  # noqa: BLE001 - a connection already gone: nothing left to tidy
            pass
        if self.client is not None:
            await self.client.close()


# -- the window --------------------------------------------------------------------------------

class ViewerApp:
    """The Tk window: frame canvas, side panel, status line. ``run()`` enters the main loop;
    tests call ``root.update()`` instead."""

    def __init__(self, url: str, token: str | None = None, dataset: str | None = None, *,
                 fmt: str = "jpeg", size: Size = (640, 480), shots_dir: Path | None = None,
                 root: tk.Tk | None = None) -> None:
        self.root = root or tk.Tk()
        self.root.title(f"volserve — {url}")
        self.root.configure(background="#202024")
        self.dataset = dataset
        self.shots_dir = shots_dir or Path.cwd()
        self.events: queue.Queue = queue.Queue()
        self.link = Link(url, token, self.events, fmt)
        self.camera = OrbitCamera()
        #: the panel's render options: server.hello's defaults, then the scene as the server normalised it
        self.render: dict[str, Any] = {}
        self.hello: Hello | None = None
        self.presets: dict[str, Preset] = {}
        self.photo: tk.PhotoImage | None = None
        self.frames_shown = 0
        self.last_header: dict[str, Any] = {}
        self.last_saved: Path | None = None
        self.gl = ""
        self._times: deque[float] = deque(maxlen=30)
        self._latency: float | None = None
        self._drag: tuple[str, int, int] | None = None
        self._wheel_job: str | None = None
        self._resize_job: str | None = None
        self._error_job: str | None = None
        self._closed = False
        self.connected = False
        self._build(size)
        self.link.start()
        self._poll_job = self.root.after(POLL_MS, self._poll)

    # UI ---------------------------------------------------------------------------------------
    def _build(self, size: Size) -> None:
        r = self.root
        r.columnconfigure(0, weight=1)
        r.rowconfigure(0, weight=1)
        bg = "#%02x%02x%02x" % BACKGROUND
        self.canvas = tk.Canvas(r, width=size[0], height=size[1], background=bg, highlightthickness=0)
        self.canvas.grid(row=0, column=0, sticky="nsew")
        self.image_item = self.canvas.create_image(size[0] // 2, size[1] // 2, anchor="center")
        side = ttk.Frame(r, padding=8)
        side.grid(row=0, column=1, sticky="ns")
        self.dataset_var, self.preset_var = tk.StringVar(), tk.StringVar()
        self.renderer_var, self.compositing_var = tk.StringVar(), tk.StringVar()
        self.step_var, self.shading_var = tk.DoubleVar(), tk.BooleanVar()
        ttk.Label(side, text="Dataset").pack(anchor="w")
        self.dataset_box = ttk.Combobox(side, textvariable=self.dataset_var, state="readonly", width=26)
        self.dataset_box.pack(fill="x", pady=(0, 8))
        self.dataset_box.bind("<<ComboboxSelected>>", lambda e: self.open_dataset(self.dataset_var.get()))
        ups = ttk.Frame(side)
        ups.pack(fill="x", pady=(0, 8))
        self.upload_file_button = ttk.Button(ups, text="Upload file…", command=self.ask_upload_file)
        self.upload_file_button.pack(side="left")
        self.upload_folder_button = ttk.Button(ups, text="Upload folder…", command=self.ask_upload_folder)
        self.upload_folder_button.pack(side="left", padx=(4, 0))
        self.progress_anchor = ttk.Frame(side)   # holds the progress line while an upload runs
        self.progress_anchor.pack(fill="x")
        self.progress_frame = ttk.Frame(self.progress_anchor)
        self.progress_var = tk.DoubleVar()
        self.progress_text = tk.StringVar()
        self.progress_bar = ttk.Progressbar(self.progress_frame, variable=self.progress_var, maximum=1.0, length=150)
        self.progress_bar.grid(row=0, column=0, sticky="ew")
        self.cancel_button = ttk.Button(self.progress_frame, text="Cancel", command=self.cancel_upload)
        self.cancel_button.grid(row=0, column=1, padx=(4, 0))
        ttk.Label(self.progress_frame, textvariable=self.progress_text, foreground="#777").grid(
            row=1, column=0, columnspan=2, sticky="w")
        self.progress_frame.columnconfigure(0, weight=1)
        ttk.Label(side, text="Preset").pack(anchor="w")
        self.preset_box = ttk.Combobox(side, textvariable=self.preset_var, state="readonly", width=26)
        self.preset_box.pack(fill="x", pady=(0, 8))
        self.preset_box.bind("<<ComboboxSelected>>", lambda e: self.apply_preset(self.preset_var.get()))
        ttk.Label(side, text="Renderer").pack(anchor="w")
        self.renderer_box = ttk.Combobox(side, textvariable=self.renderer_var, state="readonly", width=26)
        self.renderer_box.pack(fill="x", pady=(0, 8))
        self.renderer_box.bind("<<ComboboxSelected>>", lambda e: self.set_renderer(self.renderer_var.get()))
        ttk.Label(side, text="Compositing").pack(anchor="w")
        self.compositing_box = ttk.Combobox(side, textvariable=self.compositing_var, state="readonly", width=26)
        self.compositing_box.pack(fill="x", pady=(0, 8))
        self.compositing_box.bind("<<ComboboxSelected>>", lambda e: self._set_render(compositing=self.compositing_var.get()))
        ttk.Label(side, text="Step (voxels)").pack(anchor="w")
        self.step_scale = tk.Scale(side, variable=self.step_var, from_=0.1, to=4.0, resolution=0.05,
                                   orient="horizontal", command=lambda v: self._set_render(step=float(v)))
        self.step_scale.pack(fill="x", pady=(0, 8))
        ttk.Checkbutton(side, text="Shading", variable=self.shading_var,
                        command=lambda: self._set_render(shading=bool(self.shading_var.get()))).pack(anchor="w")
        # Illumination model and output (server.hello illumination_models / outputs; thesis ch. 4).
        self.model_var, self.output_var = tk.StringVar(), tk.StringVar()
        ttk.Label(side, text="Illumination").pack(anchor="w", pady=(8, 0))
        self.model_box = ttk.Combobox(side, textvariable=self.model_var, state="readonly", width=26)
        self.model_box.pack(fill="x")
        self.model_box.bind("<<ComboboxSelected>>", lambda e: self.set_illumination(self.model_var.get()))
        ttk.Label(side, text="Show").pack(anchor="w")
        self.output_box = ttk.Combobox(side, textvariable=self.output_var, state="readonly", width=26)
        self.output_box.pack(fill="x", pady=(0, 8))
        self.output_box.bind("<<ComboboxSelected>>", lambda e: self._set_render(output=self.output_var.get()))
        ttk.Label(side, text="drag: orbit · right-drag: pan\nwheel: zoom · s: screenshot\nu: upload a file",
                  foreground="#777").pack(anchor="w", pady=(16, 0))
        # The status line: stats, then messages and errors. width=1: changing text never resizes the window.
        bar = ttk.Frame(r, padding=(6, 2))
        bar.grid(row=1, column=0, columnspan=3, sticky="ew")
        # Axial, coronal and sagittal views beside the side panel (slices.py).
        self.slice_panel = SlicePanel(r, self.link.submit, self.link.slices)
        self.slice_panel.frame.grid(row=0, column=2, sticky="ns", padx=(0, 8), pady=8)
        bar.columnconfigure(0, weight=1)
        self.status_var, self.message_var = tk.StringVar(value="connecting…"), tk.StringVar()
        ttk.Label(bar, textvariable=self.status_var, width=1).grid(row=0, column=0, sticky="ew")
        self.message_label = ttk.Label(bar, textvariable=self.message_var, foreground="#c33", width=1)
        self.message_label.grid(row=1, column=0, sticky="ew")

        c = self.canvas
        c.bind("<Configure>", self._on_configure)
        for button, mode in ((1, "orbit"), (2, "pan"), (3, "pan")):
            c.bind(f"<ButtonPress-{button}>", lambda e, m=mode: self.on_press(e, m))
            c.bind(f"<B{button}-Motion>", self.on_drag)
            c.bind(f"<ButtonRelease-{button}>", self.on_release)
        c.bind("<MouseWheel>", lambda e: self.on_wheel(1 if e.delta > 0 else -1))
        c.bind("<Button-4>", lambda e: self.on_wheel(1))
        c.bind("<Button-5>", lambda e: self.on_wheel(-1))
        r.bind("<KeyPress-s>", lambda e: self.screenshot())
        r.bind("<KeyPress-u>", lambda e: self.ask_upload_file())
        r.protocol("WM_DELETE_WINDOW", self.close)

    def canvas_size(self) -> Size:
        w, h = self.canvas.winfo_width(), self.canvas.winfo_height()
        if w <= 1 or h <= 1:   # not mapped yet
            w, h = int(self.canvas["width"]), int(self.canvas["height"])
        return w, h

    def show_message(self, text: str, error: bool = True, seconds: float = 10.0) -> None:
        self.message_label.configure(foreground="#c33" if error else "#4a4")
        self.message_var.set(text)
        if self._error_job:
            self.root.after_cancel(self._error_job)
        self._error_job = self.root.after(int(seconds * 1000), lambda: self.message_var.set(""))

    # Events from the link -----------------------------------------------------------------------
    def _poll(self) -> None:
        if self._closed:
            return
        frame = None
        while True:
            try:
                ev = self.events.get_nowait()
            except queue.Empty:
                break
            if ev[0] == "frame":
                frame = ev       # only the newest of a batch is drawn
            else:
                self._handle(ev)
        if frame is not None:
            self._show_frame(*frame[1:])
        self._poll_job = self.root.after(POLL_MS, self._poll)

    def _handle(self, ev: tuple) -> None:
        kind = ev[0]
        if kind == "connected":
            hello, datasets, presets = ev[1:]
            self.connected = True
            self.hello = hello
            self.gl = hello.gl_renderer
            self.presets = {p.name: p for p in presets}
            self.preset_box.configure(values=list(self.presets))
            self.renderer_box.configure(values=[r.name for r in hello.renderers])
            self.model_box.configure(values=list(hello.capabilities.get("illumination_models", [])))
            self.output_box.configure(values=list(hello.capabilities.get("outputs", [])))
            self._adopt_render(hello.defaults.get("render") or {})
            keys = [d["path"] for d in datasets.datasets] + [f"synthetic:{s['kind']}" for s in datasets.synthetic]
            self.dataset_box.configure(values=keys)
            key = self.dataset or (keys[0] if keys else None)
            if key is None:
                self.show_message("the server offers no datasets")
            else:
                self.open_dataset(key)
            self._update_status()
        elif kind == "opened":
            key, info, scene, preset = ev[1:]
            self.dataset_var.set(key)
            self.preset_var.set(preset)
            self.camera = OrbitCamera.from_json(scene.get("camera"))
            self._adopt_render(scene.get("render") or {})
            self.root.title(f"volserve — {info.name} {'×'.join(map(str, info.dims))} {info.dtype}")
        elif kind == "updated":
            result, more_pending = ev[1:]
            # The server's normalised render options (a preset's, say) win, unless newer edits are on their way.
            if "render" in result.scene and not more_pending:
                self._adopt_render(result.scene["render"])
        elif kind == "progress":
            self._show_progress(*ev[1:])
        elif kind == "cancelled":
            self.show_message(f"upload of {ev[1]} cancelled", error=False)
        elif kind == "slice":
            self.slice_panel.show(ev[1], ev[2], ev[3])
        elif kind in ("crosshair", "window"):
            self.slice_panel.draw_crosshair()
        elif kind == "gl":
            self.gl = ev[1]
        elif kind == "saved":
            path, frame = ev[1:]
            self.last_saved = Path(path)
            self.show_message(f"saved {path} ({frame.width}×{frame.height})", error=False)
        elif kind == "error":
            if not self.connected:
                self.status_var.set("not connected")
            self.show_message(ev[1], seconds=3600 if not self.connected else 10)

    def _show_frame(self, ppm: bytes, header: dict[str, Any], latency: float | None) -> None:
        photo = tk.PhotoImage(data=ppm, format="PPM")
        self.canvas.itemconfigure(self.image_item, image=photo)
        self.photo = photo          # keep a reference, or Tk drops the image
        self.frames_shown += 1
        self.last_header = header
        self._times.append(time.perf_counter())
        if latency is not None:
            self._latency = latency
        self._update_status()

    def fps(self) -> float:
        t = [x for x in self._times if x > time.perf_counter() - 2.0]
        return (len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 and t[-1] > t[0] else 0.0

    def _update_status(self) -> None:
        h = self.last_header
        ms = lambda v: f"{v:.1f} ms" if isinstance(v, (int, float)) else "–"  # noqa: E731
        parts = [f"render {ms(h.get('render_ms'))}", f"encode {ms(h.get('encode_ms'))}", f"{self.fps():.1f} fps",
                 f"latency {ms(self._latency)}"]
        if h:
            parts.append(f"{h.get('width')}×{h.get('height')} {h.get('quality', '')}")
        parts.append(f"GL {self.gl or '?'}")
        self.status_var.set(" · ".join(parts))

    # Controls -----------------------------------------------------------------------------------
    def open_dataset(self, key: str) -> None:
        """Open ``PATH`` or ``synthetic:KIND`` and show it (replaces the current scene)."""
        self.dataset_var.set(key)
        self.link.open(key, self.canvas_size())

    # Uploads --------------------------------------------------------------------------------------
    def ask_upload_file(self) -> None:
        """A file dialog for one volume file (or several slices of a series)."""
        from tkinter import filedialog
        exts = (self.hello.capabilities.get("upload", {}).get("extensions", []) if self.hello else [])
        names = filedialog.askopenfilenames(parent=self.root, title="Upload a volume",
                                            filetypes=[("Volumes", " ".join(f"*{e}" for e in exts)), ("All files", "*")])
        if names:
            self.upload_files([Path(n) for n in names])

    def ask_upload_folder(self) -> None:
        """A folder dialog: every file of a DICOM series or image stack."""
        from tkinter import filedialog
        folder = filedialog.askdirectory(parent=self.root, title="Upload a DICOM or image folder", mustexist=True)
        if folder:
            files = sorted(p for p in Path(folder).iterdir() if p.is_file() and not p.name.startswith("."))
            if files:
                self.upload_files(files)
            else:
                self.show_message(f"{folder} holds no files")

    def upload_files(self, paths: list[Path], raw: dict[str, Any] | None = None) -> None:
        """Upload and show; a single file no reader knows asks for its raw layout first."""
        exts = self.hello.capabilities.get("upload", {}).get("extensions", []) if self.hello else []
        if len(paths) == 1 and raw is None:
            name = paths[0].name.lower()
            ext = ".nii.gz" if name.endswith(".nii.gz") else paths[0].suffix.lower()
            if ext not in exts or ext == ".raw":
                from tkinter import simpledialog
                text = simpledialog.askstring("Raw voxels", f"{paths[0].name} has no header the server reads.\n"
                                              "Size and type (X Y Z u1/u2/i2/f4 [little|big] [header bytes]):",
                                              initialvalue=guess_raw(paths[0].name), parent=self.root)
                if not text:
                    return
                try:
                    raw = raw_layout(text)
                except ValueError as e:
                    self.show_message(f"raw layout: {e}")
                    return
        self.link.upload(paths, self.canvas_size(), raw)

    def cancel_upload(self) -> None:
        self.link.cancel_upload()

    def _show_progress(self, phase: str, done: int, total: int) -> None:
        if phase == "done":
            self.progress_bar.stop()
            self.progress_frame.pack_forget()
            return
        if not self.progress_frame.winfo_ismapped():
            self.progress_frame.pack(fill="x", pady=(0, 8))
        mib = lambda n: f"{n / 1048576:.1f} MiB"  # noqa: E731
        if phase == "upload":
            self.progress_bar.configure(mode="determinate")
            self.progress_var.set(done / total if total else 0.0)
            self.progress_text.set(f"uploading {mib(done)} of {mib(total)}")
        else:
            if str(self.progress_bar.cget("mode")) != "indeterminate":
                self.progress_bar.configure(mode="indeterminate")
                self.progress_bar.start(30)
            self.progress_text.set(f"the server reads {mib(total)}…")

    def compositing_forms(self, renderer: str | None = None) -> list[str]:
        """The compositing forms ``renderer`` (default: the current one) supports, from server.hello."""
        if self.hello is None:
            return []
        name = renderer or self.render.get("renderer")
        for r in self.hello.renderers:
            if r.name == name:
                return list(r.compositing)
        return self.hello.compositing

    def _adopt_render(self, render: dict[str, Any]) -> None:
        """Show render options the server sent (hello's defaults, a normalised scene); sends nothing."""
        self.render.update({k: render[k] for k in PANEL_RENDER if k in render})
        self.renderer_var.set(self.render.get("renderer", ""))
        self.compositing_box.configure(values=self.compositing_forms())
        self.compositing_var.set(self.render.get("compositing", ""))
        if "step" in self.render:
            self.step_var.set(float(self.render["step"]))
        self.shading_var.set(bool(self.render.get("shading", False)))
        ill = self.render.get("illumination") or {}
        self.model_var.set(ill.get("model", "") if self.render.get("shading") else "none")
        self.output_var.set(self.render.get("output", "color"))

    def set_illumination(self, model: str) -> None:
        """Pick the lighting model; a lit one turns shading on (the server would too)."""
        ill = {**(self.render.get("illumination") or {}), "model": model}
        changes: dict[str, Any] = {"illumination": ill}
        if model != "none":
            changes["shading"] = True
            self.shading_var.set(True)
        self._set_render(**changes)

    def _set_render(self, **changes: Any) -> None:
        changes = {k: v for k, v in changes.items() if self.render.get(k) != v}
        if changes:
            self.render.update(changes)
            self.link.push({"render": changes})

    def set_renderer(self, name: str) -> None:
        """Switch renderer; keep the compositing form if the new one supports it, else take its first."""
        forms = self.compositing_forms(name)
        changes: dict[str, Any] = {"renderer": name}
        if forms and self.render.get("compositing") not in forms:
            changes["compositing"] = forms[0]
            self.compositing_var.set(forms[0])
        self.renderer_var.set(name)
        self.compositing_box.configure(values=forms)
        self._set_render(**changes)

    def apply_preset(self, name: str) -> None:
        """Switch to a preset: the server expands its TF and the render options it carries."""
        preset = self.presets.get(name)
        if preset is None:
            return
        self.preset_var.set(name)
        self._adopt_render(preset.render)   # at once; the update's normalised result confirms it
        self.link.push({"preset": name})

    def screenshot(self) -> None:
        """Render a still at twice the canvas size and save it as PNG in ``shots_dir``."""
        path = self.shots_dir / time.strftime("volserve-%Y%m%d-%H%M%S.png")
        self.link.screenshot(self.canvas_size(), path)
        self.show_message(f"rendering {path.name}…", error=False)

    # Mouse --------------------------------------------------------------------------------------
    def on_press(self, event: Any, mode: str) -> None:
        self._drag = (mode, event.x, event.y)

    def on_drag(self, event: Any) -> None:
        if self._drag is None:
            return
        mode, x, y = self._drag
        dx, dy = event.x - x, event.y - y
        self._drag = (mode, event.x, event.y)
        if mode == "orbit":
            self.camera.orbit(dx, dy)
        else:
            self.camera.pan(dx, dy, self.canvas_size()[1])
        self.link.push({"camera": self.camera.to_json(), "interacting": True})

    def on_release(self, event: Any) -> None:
        if self._drag is not None:
            self._drag = None
            self.link.push({"camera": self.camera.to_json(), "interacting": False})

    def on_wheel(self, clicks: int) -> None:
        self.camera.zoom(0.9 ** clicks)
        self.link.push({"camera": self.camera.to_json(), "interacting": True})
        if self._wheel_job:
            self.root.after_cancel(self._wheel_job)
        self._wheel_job = self.root.after(200, lambda: self.link.push({"interacting": False}))

    def _on_configure(self, event: Any) -> None:
        self.canvas.coords(self.image_item, event.width // 2, event.height // 2)
        if self._resize_job:
            self.root.after_cancel(self._resize_job)
        self._resize_job = self.root.after(RESIZE_DEBOUNCE_MS, lambda: self.link.resize(self.canvas_size()))

    # Lifetime -----------------------------------------------------------------------------------
    def run(self) -> None:
        self.root.mainloop()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for job in (self._poll_job, self._wheel_job, self._resize_job, self._error_job):
            if job:
                self.root.after_cancel(job)
        self.link.stop()
        self.root.destroy()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m volserve_client.viewer", description=__doc__.splitlines()[0])
    p.add_argument("url", help="ws://HOST:PORT/ws")
    p.add_argument("--token", default=None)
    p.add_argument("--dataset", default=None, help="PATH in the server's data dir, or synthetic:KIND[:SIZE]")
    p.add_argument("--format", choices=("jpeg", "png"), default="jpeg", help="frame stream format")
    p.add_argument("--size", default="640x480", help="initial canvas size WxH")
    p.add_argument("--shots", type=Path, default=None, help="folder for screenshots (default: cwd)")
    a = p.parse_args(argv)
    w, _, h = a.size.lower().partition("x")
    try:
        root = tk.Tk()
    except tk.TclError as e:   # no $DISPLAY
        p.exit(2, f"{p.prog}: cannot open a window: {e}\n")
    ViewerApp(a.url, a.token, a.dataset, fmt=a.format, size=(int(w), int(h or w)), shots_dir=a.shots,
              root=root).run()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
