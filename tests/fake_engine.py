"""A stand-in for volserve.render.engine.Engine: no GL, solid-colour frames, configurable slowness.

Used by the protocol, gateway and client tests through
``RenderWorker(engine_factory="fake_engine:FakeEngine")`` (a spawned child imports it by
name, so this file sits on sys.path as a top-level module) or in-process via
:class:`InlineBackend`. It checks that every request carries the full contract, so a
gateway that forgot a field fails here rather than in the real engine.

Triggers (scene content the fake reacts to, for error-path tests):
* ``render.seed == 666``: raises a ValueError with ``path = "/render/seed"``;
* ``render.seed == 999``: the process exits hard (a crash on every attempt);
* ``render.seed == 777``: raises a RuntimeError (an engine bug);
* ``describe`` of a file whose name starts with ``hang``: never returns (a stuck read).

``describe`` reads the volume for real (numpy histogram, no GL or OpenCL), in an ``io``
lane beside the ``main`` one, as the real engine does.
"""

from __future__ import annotations

import asyncio
import os
import struct
import time
import zlib

import numpy as np

REQUIRED = ("scene_id", "volume", "scene", "versions", "width", "height", "format", "quality", "interactive")


class SceneRefused(ValueError):
    def __init__(self, message: str, path: str) -> None:
        super().__init__(message)
        self.path = path


def _png(rgba8: np.ndarray) -> bytes:
    h, w, _ = rgba8.shape
    raw = b"".join(b"\x00" + rgba8[y].tobytes() for y in range(h))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def load_volume(spec: dict):
    """The engine's spec -> Volume (render/engine.py), without importing the GL stack."""
    from pathlib import Path
    if "path" in spec:
        from volserve.volume.readers import open_volume
        from volserve.volume.specs import open_options
        return open_volume(Path(spec["path"]), **open_options(spec))
    if "synthetic" in spec:
        from volserve.volume.synthetic import make_synthetic
        return make_synthetic(spec["synthetic"])
    from volserve.volume.readers import read_raw
    r = spec["raw"]
    return read_raw(Path(r["path"]), dims=tuple(r["dims"]), dtype=r["dtype"], endian=r.get("endian", "little"),
                    spacing=tuple(r.get("spacing", (1, 1, 1))))


class FakeEngine:
    """Renders the scene's background colour; sleeps ``base_s + sleep_per_mpix * megapixels``."""

    concurrency = {"main": 1, "io": 1}
    op_lanes = {"describe": "io", "probe": "io"}

    def __init__(self, sleep_per_mpix: float = 0.0, base_s: float = 0.0) -> None:
        self.sleep_per_mpix = sleep_per_mpix
        self.base_s = base_s
        self.renders = 0
        self.scenes: set[str] = set()
        self.volumes: set[str] = set()
        self.dropped_scenes: list[str] = []
        self.dropped_volumes: list[str] = []
        self.described: list[str] = []
        self.jobs: dict[str, float] = {}       # progressive stills in progress: seconds left
        self.parts = 0
        self.dropped_jobs: list[str] = []

    def info(self) -> dict:
        return {"renderer": "fake", "vendor": "volserve tests", "version": "0.0"}

    def render(self, req: dict) -> tuple[dict, bytes]:
        missing = [k for k in REQUIRED if k not in req]
        assert not missing, f"render request lacks {missing}"
        assert set(req["volume"]) == {"key", "spec"}, req["volume"]
        assert "volume" not in req["scene"], "scene JSON must come without its volume id"
        render = req["scene"].get("render", {})
        seed = render.get("seed")
        if seed == 666:
            raise SceneRefused("the fake engine refuses seed 666", "/render/seed")
        if seed == 777:
            raise RuntimeError("fake engine bug")
        if seed == 999:
            os._exit(3)
        w, h = int(req["width"]), int(req["height"])
        if req["interactive"]:
            scale = render.get("interactive", {}).get("scale", 0.5)
            w, h = max(1, int(w * scale)), max(1, int(h * scale))
        t0 = time.perf_counter()
        cost = self.base_s + self.sleep_per_mpix * w * h / 1e6
        part = req.get("part") if not req["interactive"] else None
        preview: dict | None = None
        if part is not None:
            # A progressive still (render/stills.py): sleep one budget's worth per part until done.
            job = str(part["job"])
            if part.get("preview") and job not in self.jobs and cost > float(part["budget_ms"]) / 1e3:
                # The real engine's preview (render/engine.py): a coarse frame first, the still after.
                self.jobs[job] = cost
                preview = {"preview": True, "lod": {"rung": 12},
                           "part": {"job": job, "rows_done": 0, "rows": h, "done": False}}
                w, h = max(1, w // 4), max(1, h // 4)
                part = None
        if part is not None:
            job = str(part["job"])
            left = self.jobs.get(job, cost)
            spend = min(left, max(0.0, float(part["budget_ms"]) / 1e3))
            time.sleep(spend)
            self.parts += 1
            if left - spend > 1e-9:
                self.jobs[job] = left - spend
                done_rows = int(h * (1 - (left - spend) / cost)) if cost > 0 else h
                return {"width": w, "height": h, "format": req["format"],
                        "part": {"job": job, "rows_done": done_rows, "rows": h, "done": False},
                        "render_ms": round(spend * 1e3, 3), "readback_ms": 0.0, "encode_ms": 0.0}, b""
            self.jobs.pop(job, None)
        elif preview is None:
            time.sleep(cost)
        colour = np.asarray(render.get("background", [0.25, 0.5, 0.75, 1.0]), dtype=np.float32)
        img = np.empty((h, w, 4), dtype=np.float32)
        img[...] = colour
        t1 = time.perf_counter()
        fmt = req["format"]
        if fmt == "raw":
            payload, dtype = img.astype("<f4").tobytes(), "float32"
        elif fmt == "png":
            payload, dtype = _png((np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)), "uint8"
        else:
            payload, dtype = f"fake-{fmt}:{w}x{h}".encode(), "uint8"
        self.renders += 1
        self.scenes.add(req["scene_id"])
        self.volumes.add(req["volume"]["key"])
        header = {"width": w, "height": h, "format": fmt, "channels": 4, "dtype": dtype,
                  "render_ms": round((t1 - t0) * 1e3, 3), "readback_ms": 0.0,
                  "encode_ms": round((time.perf_counter() - t1) * 1e3, 3), **(preview or {})}
        return header, payload

    def describe(self, volume: dict) -> dict:
        from volserve.volume.description import describe_volume, numpy_histogram_counts, read_errors
        spec = volume["spec"]
        if os.path.basename(spec.get("path", "")).startswith("hang"):
            time.sleep(1e9)
        with read_errors():
            vol = load_volume(spec)
        self.described.append(volume["key"])
        return describe_volume(vol, counts=numpy_histogram_counts(vol))

    def probe(self, req: dict) -> dict:
        from volserve.volume.probe import probe
        return probe(load_volume(req["volume"]["spec"]), req["points"], req.get("interpolation", "linear"))

    def drop_scene(self, scene_id: str) -> None:
        self.scenes.discard(scene_id)
        self.dropped_scenes.append(scene_id)

    def drop_volume(self, key: str) -> None:
        self.volumes.discard(key)
        self.dropped_volumes.append(key)

    def drop_job(self, job_id: str) -> bool:
        self.dropped_jobs.append(job_id)
        return self.jobs.pop(job_id, None) is not None

    def stats(self) -> dict:
        return {"renders": self.renders, "scenes": sorted(self.scenes), "volumes": sorted(self.volumes),
                "dropped_scenes": list(self.dropped_scenes), "dropped_volumes": list(self.dropped_volumes),
                "described": list(self.described), "pid": os.getpid(), "parts": self.parts,
                "jobs": sorted(self.jobs), "dropped_jobs": list(self.dropped_jobs)}


class InlineBackend:
    """The RenderBackend interface over an in-process FakeEngine (no child process), for sans-socket tests.

    Engine exceptions are translated the way the worker proxy translates them.
    """

    def __init__(self, engine: FakeEngine | None = None) -> None:
        self.engine = engine or FakeEngine()
        self.info = self.engine.info()
        self.alive = True

    async def render(self, request: dict) -> tuple[dict, bytes]:
        from volserve.render.worker import EngineFailure, EngineValueError
        try:
            return self.engine.render(request)
        except ValueError as e:
            raise EngineValueError(str(e), getattr(e, "path", None), type(e).__name__) from None
        except Exception as e:
            raise EngineFailure(f"{type(e).__name__}: {e}", "") from None

    async def describe(self, volume: dict, timeout: float | None = None) -> dict:
        from volserve.render.worker import EngineValueError
        try:
            return self.engine.describe(volume)
        except ValueError as e:
            raise EngineValueError(str(e), getattr(e, "path", None), type(e).__name__) from None

    async def probe(self, request: dict) -> dict:
        return self.engine.probe(request)

    async def drop_scene(self, scene_id: str) -> None:
        self.engine.drop_scene(scene_id)

    async def drop_volume(self, key: str) -> None:
        self.engine.drop_volume(key)

    async def drop_job(self, job_id: str) -> None:
        self.engine.drop_job(job_id)

    async def stats(self) -> dict:
        await asyncio.sleep(0)
        return self.engine.stats()


# -- engines for the supervisor tests (tests/test_supervisor.py) -----------------------------

from volserve.proc import with_request  # noqa: E402


class JobEngine:
    """Ops that behave like a long job, a crash, a hang: what a supervisor must survive."""

    def __init__(self, concurrency: int | dict = 1, op_lanes: dict | None = None) -> None:
        self.concurrency = concurrency
        self.op_lanes = dict(op_lanes or {})

    def info(self) -> dict:
        return {"engine": "jobs", "pid": os.getpid()}

    def echo(self, value):
        return value

    def pid(self) -> int:
        return os.getpid()

    def sleep(self, seconds: float, value=None):
        time.sleep(seconds)
        return value if value is not None else seconds

    @with_request
    def count(self, n: int, step_s: float, *, request) -> int:
        """A long job: one progress event per step, the cancel flag checked between steps."""
        for i in range(n):
            request.check_cancelled()
            time.sleep(step_s)
            request.progress(i + 1, n)
        request.log(f"counted to {n}")
        return n

    def crash(self, code: int = 3) -> None:
        os._exit(code)

    def crash_once(self, marker: str):
        """Crash the first time (no marker file yet), answer the second."""
        if not os.path.exists(marker):
            open(marker, "w").close()
            os._exit(4)
        return "survived"

    def hang(self) -> None:
        time.sleep(1e9)

    def frame(self, n: int) -> tuple[dict, bytes]:
        return {"n": n}, bytes(range(256)) * n

    def refuse(self) -> None:
        raise SceneRefused("refused on purpose", "/x")

    def bug(self) -> None:
        raise KeyError("a bug")


class FlakyStartEngine(JobEngine):
    """Fails to build ``fail_times`` times (counted in files under ``marker_dir``), then works."""

    def __init__(self, marker_dir: str, fail_times: int) -> None:
        super().__init__()
        n = len(os.listdir(marker_dir))
        with open(os.path.join(marker_dir, f"start-{n:03d}"), "w") as fh:
            fh.write(repr(time.time()))
        if n < fail_times:
            raise RuntimeError(f"flaky start {n + 1} of {fail_times}")


class SlowStartEngine(JobEngine):
    """Takes ``seconds`` to build (EGL on a cold machine, or stuck for good)."""

    def __init__(self, seconds: float) -> None:
        super().__init__()
        time.sleep(seconds)


class SlowFakeEngine(FakeEngine):
    """A FakeEngine whose frames cost ``$FAKE_SLEEP_PER_MPIX`` seconds per megapixel (default 0.5),
    for driving a real server (``--engine fake_engine:SlowFakeEngine``) into the worker-bound
    situations of issue 12 holes 4-5 without GL: a 4096² still takes ~8 s, a 128² frame ~8 ms."""

    def __init__(self) -> None:
        super().__init__(sleep_per_mpix=float(os.environ.get("FAKE_SLEEP_PER_MPIX", "0.5")))
