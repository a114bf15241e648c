"""``volserve bench serve``: what a person dragging feels, on one server.

Scenarios (``--scenario``, comma-separated; default ``orbit,drag,fair``; also ``stages``):

* ``orbit`` — N concurrent clients (``--clients``) each subscribe a 256² JPEG stream and orbit:
  a camera update with ``interacting: true``, then the first frame rendered from that version
  or newer: round-trip latency and frames/s.
* ``drag`` — issue 11 item 1: open ``--dataset`` (default aneurism) at the page's 1024×821,
  time to the first frame; then start a still (a camera change without ``interacting``) and,
  while it renders, drag for 2 s (an update every 33 ms with ``interacting: true``, as the page
  sends them): *press to first frame* and *drag frames/s*; then the time to the still after
  release. Stage medians (``render_ms``, ``readback_ms``, ``encode_ms``) of the drag frames.
* ``stages`` — in this process (GL): the frame path after the passes the old way (float
  read-back, CPU sRGB, JPEG) against the new (8-bit sRGB in a GL pass, read into the frame's
  bytes, JPEG), frame against frame; ``render_ms``/``readback_ms``/``encode_ms`` are in every
  frame header and the drag rows' medians.
* ``job`` — issue 7: one client orbits ``--dataset`` (default aneurism) at the page's 1024×821 with
  ``interacting: true`` for ``--seconds`` with no job, then with a ``tf_search`` job of the same volume
  running (server defaults, ``--job-params`` JSON over them), then cancels it; ``--repeat`` times and a
  last phase without, alternating. Per phase frames/s, latency (as ``orbit``), ``render_ms``, frame pixels
  and quality rung (the frame-time target coarsens frames under load; ``--server-limit
  frame_time_target_ms=10000`` keeps the scene's own interactive quality), the job's evaluations and
  (embedded server) each process's niceness and CPU seconds.
* ``fair`` — issue 12 hole 5: three clients loop ``scene.render`` stills (``--still-size``,
  default 2048) while a fourth orbits a 256² stream: the stream's frames/s and longest gap.

All traffic is on loopback; with ``--url`` the server is an existing one (compare builds by
starting each and pointing the same bench at it), else one is started with the shared data.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path


class FrameLog:
    """A subscription read in the background: ``frames`` = [(arrival time, header)], and waits for
    the next frame or for one matching a predicate that raise the reader's error (frames.error)
    instead of waiting silently."""

    def __init__(self, sub) -> None:
        self.frames: list[tuple[float, dict]] = []
        self._got = asyncio.Event()
        self.task = asyncio.ensure_future(self._read(sub))

    async def _read(self, sub) -> None:
        async for f in sub:
            self.frames.append((time.perf_counter(), f.header))
            self._got.set()

    async def _wait(self, timeout: float) -> bool:
        """Until a frame arrives (True) or ``timeout`` passes (False); the reader's end raises."""
        waiter = asyncio.ensure_future(self._got.wait())
        done, _ = await asyncio.wait({waiter, self.task}, timeout=max(0.0, timeout),
                                     return_when=asyncio.FIRST_COMPLETED)
        waiter.cancel()
        if self.task in done:
            self.task.result()
            raise RuntimeError("the frame stream ended")
        return bool(done)

    async def next(self, timeout: float = 600) -> None:
        """The next frame."""
        self._got.clear()
        if not await self._wait(timeout):
            raise TimeoutError(f"no frame in {timeout} s")

    async def until(self, pred, timeout: float = 600) -> None:
        """Until some frame's header satisfies ``pred``."""
        deadline = time.perf_counter() + timeout
        while not any(pred(h) for _, h in self.frames):
            self._got.clear()
            if any(pred(h) for _, h in self.frames):
                break
            if not await self._wait(deadline - time.perf_counter()):
                raise TimeoutError(f"no such frame in {timeout} s")

    def cancel(self) -> None:
        self.task.cancel()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_server(data_dir: str | None, engine: str | None = None,
                  jobs: dict | None = None, limits: list[str] = ()) -> tuple[subprocess.Popen, str]:
    """``volserve serve`` on a free port; ``engine``: ``--engine`` (tests: the fake engine); ``jobs``: the
    config file's ``[jobs]`` table (``{"workers": 1}``: job workers run; their niceness stays the default);
    ``limits``: ``NAME=VALUE`` strings passed as ``--limit``."""
    port = _free_port()
    state = tempfile.mkdtemp(prefix="volserve-bench-")
    cmd = [sys.executable, "-m", "volserve", "serve", "--host", "127.0.0.1", "--port", str(port), "--state-dir", state]
    if data_dir:
        cmd += ["--data-dir", data_dir]
    if engine:
        cmd += ["--engine", engine]
    for item in limits:
        cmd += ["--limit", item]
    if jobs:
        config = Path(state) / "volserve.json"
        config.write_text(json.dumps({"jobs": jobs}))
        cmd += ["--config", str(config)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    for _ in range(300):
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=1) as r:
                if json.loads(r.read()).get("ok"):  # /healthz without the token says only ok or not
                    return proc, f"ws://127.0.0.1:{port}/ws"
        except OSError:
            pass
        time.sleep(0.2)
    proc.kill()
    raise RuntimeError("server did not start")


async def _client(url: str, volume: dict, size: int, until: float, latencies: list[float], frames: list[int],
                  arrivals: list[float] | None = None) -> None:
    from volserve_client import AsyncClient
    async with await AsyncClient.connect(url) as c:
        vol = await c.open_volume(**volume)
        scene = await c.create_scene(vol)
        cam = scene.scene["camera"]
        r = math.hypot(cam["position"][0], cam["position"][2])
        sub = await c.subscribe(scene, size, size, format="jpeg")
        await sub.next(timeout=600)
        angle, n = 0.0, 0
        while time.monotonic() < until:
            angle += 0.1
            pos = [r * math.sin(angle), cam["position"][1], r * math.cos(angle)]
            t0 = time.perf_counter()
            v = await c.update_scene(scene, camera={**cam, "position": pos}, interacting=True)
            while True:
                f = await sub.next(timeout=600)
                n += 1
                if arrivals is not None:
                    arrivals.append(time.monotonic())
                if f.header.get("version", 0) >= v.version:
                    break
            latencies.append((time.perf_counter() - t0) * 1e3)
        frames.append(n)
        await c.unsubscribe(sub)


async def _run(url: str, clients: int, seconds: float, volume: dict, size: int) -> dict:
    latencies: list[float] = []
    frames: list[int] = []
    t0 = time.monotonic()
    until = t0 + seconds
    await asyncio.gather(*(_client(url, volume, size, until, latencies, frames) for _ in range(clients)))
    elapsed = time.monotonic() - t0
    q = statistics.quantiles(latencies, n=20) if len(latencies) >= 2 else [float("nan")] * 19
    return {"bench": "serve", "clients": clients, "seconds": round(elapsed, 2), "size": size,
            "volume": volume, "updates": len(latencies),
            "latency_ms_p50": statistics.median(latencies) if latencies else None, "latency_ms_p95": q[18],
            "frames_per_s": sum(frames) / elapsed, "frames_per_s_per_client": sum(frames) / elapsed / clients}


def _dataset_volume(arg: str | None, default: dict) -> dict:
    if not arg:
        return default
    return {"synthetic": {"kind": arg.split(":")[1]}} if arg.startswith("synthetic:") else {"path": arg}


def _median(values: list[float]) -> float | None:
    values = [v for v in values if isinstance(v, (int, float))]
    return round(statistics.median(values), 2) if values else None


def _stages(headers: list[dict]) -> dict:
    return {k: _median([h.get(k) for h in headers]) for k in ("render_ms", "readback_ms", "encode_ms")}


async def _drag(url: str, volume: dict, width: int, height: int, drag_s: float = 2.0, period_s: float = 0.033) -> dict:
    """Open, first frame, a still in flight, a drag during it, release: the numbers of issue 11 item 1."""
    from volserve_client import AsyncClient
    async with AsyncClient.connect(url, timeout=600) as c:
        t_open = time.perf_counter()
        vol = await c.open_volume(**volume)
        scene = await c.create_scene(vol)
        cam = dict(scene.scene["camera"])
        log = FrameLog(await c.subscribe(scene, width, height, format="jpeg"))
        frames, wait_frame = log.frames, log.next

        while not frames:
            await wait_frame()
        first = frames[0]
        while not any(h.get("quality") == "still" for _, h in frames):
            await wait_frame()
        t_still0 = next(t for t, h in frames if h.get("quality") == "still")
        open_still_s = t_still0 - t_open
        still_headers = [h for _, h in frames if h.get("quality") == "still"]
        pos = list(cam["position"])
        r = math.hypot(pos[0], pos[2])
        angle = math.atan2(pos[0], pos[2])

        def camera(a: float) -> dict:
            return {**cam, "position": [r * math.sin(a), pos[1], r * math.cos(a)]}

        # A still of a new view: the drag below starts while it renders.
        angle += 0.3
        v_still = await c.update_scene(scene, camera=camera(angle))
        await asyncio.sleep(0.15)
        n_before = len(frames)
        still_done_before_press = any(h.get("quality") == "still" and (h.get("version") or 0) >= v_still.version
                                      for _, h in frames)
        t_press = time.perf_counter()
        first_drag_version = None
        while time.perf_counter() - t_press < drag_s:
            angle += 0.02
            v = await c.update_scene(scene, camera=camera(angle), interacting=True)
            if first_drag_version is None:
                first_drag_version = v.version
            await asyncio.sleep(period_s)
        t_release = time.perf_counter()
        v_end = await c.update_scene(scene, camera=camera(angle), interacting=False)
        deadline = time.perf_counter() + 600
        while time.perf_counter() < deadline and not any(
                h.get("quality") == "still" and (h.get("version") or 0) >= v_end.version for _, h in frames):
            try:
                await wait_frame(5)
            except TimeoutError:
                pass
        log.cancel()
        drag = [(t, h) for t, h in frames[n_before:]
                if (h.get("version") or 0) >= (first_drag_version or 0) and t <= t_release + 0.5]
        in_drag = [(t, h) for t, h in drag if t <= t_release]
        after = [t for t, h in frames if h.get("quality") == "still" and (h.get("version") or 0) >= v_end.version]
        return {"scenario": "drag", "volume": volume, "size": [width, height],
                "open_to_first_frame_ms": round((first[0] - t_open) * 1e3, 1),
                "first_frame_quality": first[1].get("quality"), "first_frame_size": [first[1].get("width"),
                                                                                      first[1].get("height")],
                "open_to_still_ms": round(open_still_s * 1e3, 1), "still_stages": _stages(still_headers),
                "still_done_before_press": still_done_before_press,
                "press_to_first_frame_ms": round((drag[0][0] - t_press) * 1e3, 1) if drag else None,
                "drag_frames": len(in_drag), "drag_s": round(t_release - t_press, 2),
                "drag_frames_per_s": round(len(in_drag) / (t_release - t_press), 2),
                "drag_frame_size": [in_drag[-1][1].get("width"), in_drag[-1][1].get("height")] if in_drag else None,
                "drag_stages": _stages([h for _, h in in_drag]),
                "release_to_still_ms": round((after[0] - t_release) * 1e3, 1) if after else None}


async def _fair(url: str, volume: dict, seconds: float, still_size: int) -> dict:
    """Three clients looping big stills, a fourth orbiting a 256² stream (issue 12, hole 5)."""
    from volserve_client import AsyncClient
    stop = time.monotonic() + seconds
    stills = [0, 0, 0]

    async def looper(i: int) -> None:
        async with AsyncClient.connect(url, timeout=900) as c:
            vol = await c.open_volume(**volume)
            scene = await c.create_scene(vol)
            while time.monotonic() < stop:
                await c.render(scene, still_size, still_size, format="jpeg")
                stills[i] += 1

    loops = [asyncio.ensure_future(looper(i)) for i in range(3)]
    await asyncio.sleep(min(2.0, seconds / 4))   # the stills are under way
    latencies: list[float] = []
    frames: list[int] = []
    t0 = time.monotonic()
    arrivals: list[float] = []
    await _client(url, volume, 256, stop, latencies, frames, arrivals)
    elapsed = time.monotonic() - t0
    for t in loops:
        t.cancel()
    await asyncio.gather(*loops, return_exceptions=True)
    gaps = [b - a for a, b in zip(arrivals, arrivals[1:])]
    q = statistics.quantiles(latencies, n=20) if len(latencies) >= 2 else [float("nan")] * 19
    return {"scenario": "fair", "still_size": still_size, "seconds": round(elapsed, 2), "volume": volume,
            "stream_frames_per_s": round(sum(frames) / elapsed, 2), "stream_updates": len(latencies),
            "stream_latency_ms_p50": round(statistics.median(latencies), 1) if latencies else None,
            "stream_latency_ms_p95": round(q[18], 1), "stream_max_gap_s": round(max(gaps), 2) if gaps else None,
            "stills_completed": sum(stills)}


def _proc_table() -> dict[int, tuple[int, int, float]]:
    """pid -> (ppid, nice, cpu seconds) of every process (Linux /proc; empty elsewhere)."""
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    out: dict[int, tuple[int, int, float]] = {}
    for d in Path("/proc").glob("[0-9]*") if Path("/proc/self/stat").exists() else ():
        try:
            s = (d / "stat").read_text()
        except OSError:
            continue
        f = s[s.rindex(")") + 2:].split()        # fields from 3 (state) on; the name may hold spaces
        out[int(d.name)] = (int(f[1]), int(f[16]), (int(f[11]) + int(f[12])) / tick)
    return out


def _server_processes(server_pid: int | None, render_pid: int | None) -> dict[str, dict]:
    """The server's process tree by role: the gateway, the render worker (the pid /healthz names), job
    workers (descendants at a niceness above the gateway's) and others (multiprocessing's helpers):
    niceness (/proc/PID/stat field 19) and CPU seconds so far (utime + stime)."""
    if server_pid is None:
        return {}
    table = _proc_table()
    if server_pid not in table:
        return {}
    kids: dict[int, list[int]] = {}
    for pid, (ppid, _, _) in table.items():
        kids.setdefault(ppid, []).append(pid)
    tree, todo = [], [server_pid]
    while todo:
        pid = todo.pop()
        tree.append(pid)
        todo += kids.get(pid, [])
    base = table[server_pid][1]
    roles: dict[str, dict] = {}
    for pid in tree:
        _, nice, cpu = table[pid]
        role = ("gateway" if pid == server_pid else "render_worker" if pid == render_pid
                else "job_worker" if nice > base else "other")
        r = roles.setdefault(role, {"pids": [], "nice": [], "cpu_s": 0.0})
        r["pids"].append(pid)
        r["nice"].append(nice)
        r["cpu_s"] += cpu
    return roles


def _cpu_delta(before: dict[str, dict], after: dict[str, dict]) -> dict[str, float]:
    """CPU seconds each role used between two samples (a job worker that appeared counts from 0)."""
    return {role: round(a["cpu_s"] - before.get(role, {}).get("cpu_s", 0.0), 2) for role, a in after.items()}


async def _job(url: str, volume: dict, seconds: float, repeat: int, width: int = 1024, height: int = 821,
               job_params: dict | None = None, server_pid: int | None = None) -> dict:
    """Issue 7: orbit at interactive quality without a TF search, then with one running, alternately.

    One client orbits (as ``orbit``: a camera update with ``interacting: true``, then the first frame of
    that version or newer; latency = update sent -> that frame) for ``seconds``; then a ``tf_search`` job
    of the same volume (the server's default search settings, ``job_params`` over them, a budget far
    beyond the phase) is submitted; once it is running and has evaluated a candidate the client orbits
    again for ``seconds``, then cancels the job and waits for ``cancelled``. ``repeat`` times, and a last
    phase without a job, so a shared machine's load falls on both alike. Before each phase the still that
    follows the previous orbit is awaited, so every phase starts on an idle render worker.
    """
    from volserve_client import AsyncClient
    params = {"evaluations": 10_000_000, **(job_params or {})}
    target = {"path": volume["path"]} if "path" in volume else {"synthetic": volume["synthetic"]}
    async with AsyncClient.connect(url, timeout=600) as c:
        vol = await c.open_volume(**volume)
        scene = await c.create_scene(vol)
        cam = dict(scene.scene["camera"])
        pos = list(cam["position"])
        r = math.hypot(pos[0], pos[2])
        angle = math.atan2(pos[0], pos[2])
        log = FrameLog(await c.subscribe(scene, width, height, format="jpeg"))
        frames, until_frame = log.frames, log.until

        render_pid = None
        if server_pid is not None:
            try:
                health = url.replace("ws://", "http://").rsplit("/ws", 1)[0] + "/healthz"
                with urllib.request.urlopen(health, timeout=5) as resp:
                    render_pid = (json.loads(resp.read()).get("worker") or {}).get("pid")
            except (OSError, ValueError):
                pass
        last_version = 0
        await until_frame(lambda h: h.get("quality") == "still")

        async def orbit() -> dict:
            nonlocal angle, last_version
            # Start on an idle worker: the still after the previous orbit (or the first) is done.
            await until_frame(lambda h: h.get("quality") == "still" and (h.get("version") or 0) >= last_version)
            await asyncio.sleep(0.2)
            n0 = len(frames)
            procs0 = _server_processes(server_pid, render_pid)
            latencies: list[float] = []
            t0 = time.perf_counter()
            while time.perf_counter() - t0 < seconds:
                angle += 0.1
                v = await c.update_scene(scene, camera={**cam, "position": [r * math.sin(angle), pos[1],
                                                                            r * math.cos(angle)]},
                                         interacting=True)
                ts = time.perf_counter()
                await until_frame(lambda h, v=v.version: (h.get("version") or 0) >= v)
                latencies.append((time.perf_counter() - ts) * 1e3)
                last_version = v.version
            elapsed = time.perf_counter() - t0
            procs1 = _server_processes(server_pid, render_pid)
            got_frames = [h for t, h in frames[n0:] if t <= t0 + elapsed]
            q = statistics.quantiles(latencies, n=20) if len(latencies) >= 2 else [float("nan")] * 19
            row = {"seconds": round(elapsed, 2), "updates": len(latencies), "frames": len(got_frames),
                   "frames_per_s": round(len(got_frames) / elapsed, 2),
                   "latency_ms_p50": round(statistics.median(latencies), 1) if latencies else None,
                   "latency_ms_p95": round(q[18], 1),
                   "render_ms_p50": _median([h.get("render_ms") for h in got_frames]),
                   # the frame-time target (limits.frame_time_target_ms) coarsens frames under load: pixels
                   # and the quality rung say what the frames/s cost
                   "frame_pixels_p50": _median([(h.get("width") or 0) * (h.get("height") or 0) for h in got_frames]),
                   "lod_rung_p50": _median([(h.get("lod") or {}).get("rung") for h in got_frames
                                            if isinstance(h.get("lod"), dict)]),
                   "frame_size": [got_frames[-1].get("width"), got_frames[-1].get("height")] if got_frames else None}
            if procs1:
                row["cpu_s"] = _cpu_delta(procs0, procs1)
                row["nice"] = {role: p["nice"] for role, p in procs1.items()}
            return row

        phases: list[dict] = []
        for i in range(repeat):
            phases.append({"phase": "without", "repeat": i, **await orbit()})
            t_submit = time.perf_counter()
            job = await c.submit_job(**target, **params)
            while not (job.state == "running" and job.progress.evaluations > 0):
                if job.done:
                    raise RuntimeError(f"the search job ended {job.state} before the phase: {job.error}")
                await asyncio.sleep(0.2)
                job = await c.get_job(job)
            submit_to_evaluating_s = time.perf_counter() - t_submit
            e0 = job.progress.evaluations
            with_row = await orbit()
            job = await c.get_job(job)
            e1 = job.progress.evaluations
            state_during = job.state
            t_cancel = time.perf_counter()
            await c.cancel_job(job)
            while not job.done and time.perf_counter() - t_cancel < 60:
                await asyncio.sleep(0.1)
                job = await c.get_job(job)
            phases.append({"phase": "with_job", "repeat": i, **with_row, "job": {
                "id": job.id, "params": {k: job.params.get(k) for k in ("basis", "algorithm", "views", "resolution",
                                                                         "seed", "budget")},
                "submit_to_evaluating_s": round(submit_to_evaluating_s, 2), "state_during": state_during,
                "evaluations": e1 - e0, "evaluations_per_s": round((e1 - e0) / with_row["seconds"], 2),
                "cancel_to_end_s": round(time.perf_counter() - t_cancel, 2), "end_state": job.state}})
            if job.done:
                try:
                    await c.delete_job(job)
                except Exception:   # noqa: BLE001 - the bench's row matters more than the clean-up
                    pass
        phases.append({"phase": "without", "repeat": repeat, **await orbit()})
        log.cancel()

    def med(phase: str, key: str, sub_key: str | None = None):
        vals = [(p[key] or {}).get(sub_key) if sub_key else p[key] for p in phases if p["phase"] == phase]
        return _median(vals)

    summary = {ph: {"frames_per_s": med(ph, "frames_per_s"), "latency_ms_p50": med(ph, "latency_ms_p50"),
                    "latency_ms_p95": med(ph, "latency_ms_p95"), "render_ms_p50": med(ph, "render_ms_p50"),
                    "frame_pixels_p50": med(ph, "frame_pixels_p50"), "lod_rung_p50": med(ph, "lod_rung_p50")}
               for ph in ("without", "with_job")}
    summary["with_job"]["evaluations_per_s"] = med("with_job", "job", "evaluations_per_s")
    with_phases = [p for p in phases if p["phase"] == "with_job"]
    return {"scenario": "job", "volume": volume, "size": [width, height], "seconds": seconds, "repeat": repeat,
            "job_params": params, "phases": phases, "medians": summary,
            "job_evaluations": sum(p["job"]["evaluations"] for p in with_phases),
            "jobs_cancelled": sum(p["job"]["end_state"] == "cancelled" for p in with_phases)}


def _frame_path(path: str, width: int = 1024, height: int = 821, repeat: int = 7) -> dict:
    """In this process (GL): the frame path after the passes, the old way (float read-back + flip,
    CPU sRGB + JPEG) against the new (GL 8-bit sRGB pass + read into the frame's bytes, JPEG), frame
    against frame, medians in ms."""
    import numpy as np

    from ..render.camera import framing_camera
    from ..render.encode import encode_frame, encode_srgb8
    from ..render.engine import Engine
    from ..render.readback import RowReader
    from ..render.scene import Scene
    e = Engine()
    r = e.renderer
    spec = {"path": path}
    d = e.describe({"key": "k", "spec": spec})
    vol = e.volume("k", spec)
    sc = Scene.from_json({"tf": d["default_tf"]}, default_camera=framing_camera(np.asarray(d["extent"])), max_lights=8)
    w, h = width, height
    r.render(sc, vol, w, h)
    r.render(sc, vol, w, h, read=RowReader(r, "jpeg"))
    old_rb, old_enc, new_rb, new_enc = [], [], [], []
    for _ in range(repeat):
        got: dict = {}

        def float_read(target, sources, plan):
            r.ctx.finish()
            t = time.perf_counter()
            data = target.fbo.read(components=4, dtype="f4")
            img = np.ascontiguousarray(np.frombuffer(data, np.float32).reshape(h, w, 4)[::-1])
            got["rb"] = time.perf_counter() - t
            return img
        img = r.render(sc, vol, w, h, read=float_read)
        t = time.perf_counter()
        encode_frame(img, "jpeg", 90)
        old_enc.append((time.perf_counter() - t) * 1e3)
        old_rb.append(got["rb"] * 1e3)
        out = r.render(sc, vol, w, h, read=RowReader(r, "jpeg"))
        t = time.perf_counter()
        encode_srgb8(out.array(), "jpeg", 90)
        new_enc.append((time.perf_counter() - t) * 1e3)
        new_rb.append(out.readback_s * 1e3)
    row = {"scenario": "stages", "volume": path, "size": [w, h], "repeat": repeat,
           "old_float_readback_ms": _median(old_rb), "old_cpu_srgb_jpeg_ms": _median(old_enc),
           "new_gl_srgb8_and_readback_ms": _median(new_rb), "new_jpeg_ms": _median(new_enc),
           "readback_bytes_old": w * h * 16, "readback_bytes_new": w * h * 3}
    row["ratio_old_over_new"] = round((row["old_float_readback_ms"] + row["old_cpu_srgb_jpeg_ms"])
                                      / (row["new_gl_srgb8_and_readback_ms"] + row["new_jpeg_ms"]), 2)
    return row


def main(args) -> int:
    scenarios = [s.strip() for s in (getattr(args, "scenario", None) or "orbit,drag,fair").split(",") if s.strip()]
    data_dir = os.environ.get("VOLSERVE_DATA_DIR") or str(Path(__file__).resolve().parents[4] / "shared" / "datasets")
    orbit_volume = _dataset_volume(args.dataset[0] if args.dataset else None, {"synthetic": {"kind": "marschner_lobb"}})
    drag_volume = _dataset_volume(args.dataset[0] if args.dataset else None,
                                  {"path": "aneurism.vti"} if (Path(data_dir) / "aneurism.vti").exists()
                                  else {"synthetic": {"kind": "marschner_lobb"}})
    proc = None
    url = args.url
    engine = getattr(args, "engine", None)
    if url is None:
        proc, url = _start_server(data_dir, None if engine in (None, "gl") else engine,
                                  # tests lower the niceness (a loaded machine starves nice 10 for seconds)
                                  {"workers": 1, **(getattr(args, "jobs_config", None) or {})}
                                  if "job" in scenarios else None,
                                  getattr(args, "server_limit", None) or ())
    rows = []
    try:
        for scenario in scenarios:
            if scenario == "orbit":
                for n in sorted({1, args.clients}):
                    rows.append(asyncio.run(_run(url, n, args.seconds, orbit_volume, 256)))
            elif scenario == "drag":
                rows.append(asyncio.run(_drag(url, drag_volume, 1024, 821)))
            elif scenario == "stages":
                p = drag_volume.get("path")
                rows.append(_frame_path(str(Path(data_dir) / p) if p else str(Path(data_dir) / "aneurism.vti")))
            elif scenario == "fair":
                rows.append(asyncio.run(_fair(url, drag_volume, args.seconds, getattr(args, "still_size", 2048))))
            elif scenario == "job":
                job_params = json.loads(getattr(args, "job_params", None) or "{}")
                rows.append(asyncio.run(_job(url, drag_volume, args.seconds, max(1, int(getattr(args, "repeat", 3))),
                                             job_params=job_params, server_pid=proc.pid if proc else None)))
                rows[-1]["engine"] = engine or "gl"
                rows[-1]["jobs_config"] = {"workers": 1, **(getattr(args, "jobs_config", None) or {})} if proc else None
                rows[-1]["server_limits"] = list(getattr(args, "server_limit", None) or ()) if proc else None
            else:
                raise SystemExit(f"bench serve: unknown scenario {scenario!r} (orbit, drag, fair, stages, job)")
            row = rows[-1]
            if args.json:
                print(json.dumps(row), flush=True)
            else:
                print(_describe(row), flush=True)
    finally:
        if proc is not None:
            proc.send_signal(signal.SIGINT)
            proc.wait(10)
    return 0


def _describe(row: dict) -> str:
    if row.get("scenario") == "job":
        lines = [f"orbit {row['size'][0]}x{row['size'][1]} on {row['volume']} without / with a TF search running "
                 f"({row['repeat']} x {row['seconds']} s phases, alternating; medians):"]
        for ph in ("without", "with_job"):
            m = row["medians"][ph]
            lines.append(f"  {ph:8s} {m['frames_per_s']} frames/s, latency p50 {m['latency_ms_p50']} ms "
                         f"p95 {m['latency_ms_p95']} ms, render_ms {m['render_ms_p50']}"
                         + f", {m['frame_pixels_p50']} pixels (rung {m['lod_rung_p50']})"
                         + (f", job {m['evaluations_per_s']} evaluations/s" if ph == "with_job" else ""))
        for p in row["phases"]:
            j = p.get("job") or {}
            lines.append(f"    {p['phase']:8s} #{p['repeat']}: {p['frames_per_s']} frames/s, p50 {p['latency_ms_p50']} ms, "
                         f"p95 {p['latency_ms_p95']} ms, render_ms {p['render_ms_p50']}, {p['frame_pixels_p50']} pixels, "
                         f"cpu_s {p.get('cpu_s')}"
                         + (f", job {j['evaluations']} evaluations, ended {j['end_state']}" if j else ""))
        lines.append(f"  job evaluations {row['job_evaluations']}, cancelled {row['jobs_cancelled']}/{row['repeat']}")
        return "\n".join(lines)
    if row.get("scenario") == "drag":
        return (f"drag on {row['volume']} at {row['size'][0]}x{row['size'][1]}: first frame {row['open_to_first_frame_ms']} ms "
                f"({row['first_frame_quality']} {row['first_frame_size']}), still {row['open_to_still_ms']} ms; "
                f"press during a still -> first frame {row['press_to_first_frame_ms']} ms, "
                f"{row['drag_frames_per_s']} drag frames/s ({row['drag_frame_size']}, stages {row['drag_stages']}), "
                f"release -> still {row['release_to_still_ms']} ms (still stages {row['still_stages']})")
    if row.get("scenario") == "stages":
        return (f"frame path after the passes, {row['size'][0]}x{row['size'][1]} JPEG: float read-back "
                f"{row['old_float_readback_ms']} ms + CPU sRGB/JPEG {row['old_cpu_srgb_jpeg_ms']} ms -> GL sRGB8 pass + "
                f"read-back {row['new_gl_srgb8_and_readback_ms']} ms + JPEG {row['new_jpeg_ms']} ms "
                f"({row['ratio_old_over_new']}x; {row['readback_bytes_old']} -> {row['readback_bytes_new']} bytes read)")
    if row.get("scenario") == "fair":
        return (f"3 clients looping {row['still_size']}^2 stills + one 256^2 stream: {row['stream_frames_per_s']} "
                f"frames/s, latency p50 {row['stream_latency_ms_p50']} ms p95 {row['stream_latency_ms_p95']} ms, "
                f"longest gap {row['stream_max_gap_s']} s; {row['stills_completed']} stills done")
    return (f"{row['clients']} client(s): {row['updates']} updates, latency p50 {row['latency_ms_p50']:.1f} ms "
            f"p95 {row['latency_ms_p95']:.1f} ms, {row['frames_per_s']:.1f} frames/s "
            f"({row['frames_per_s_per_client']:.1f} per client)")
