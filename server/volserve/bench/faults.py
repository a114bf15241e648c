"""``volserve bench faults``: kill and starve a running server, and time how it recovers (issue 12).

With the GL engine (``--engine`` to pick another), ``--repeat-faults`` times each (default 20):

* **idle** — kill -9 the render worker while nothing renders: time until ``/healthz`` is ok again
  with a new worker pid;
* **mid-render** — kill -9 it while a 1024² still is in parts: the still's call must still
  succeed (the part is retried on the new worker, the job starts again): time from the kill
  to the still's answer;
* **mid-stream** — kill -9 it while a client drags a 512² stream: time from the kill to the
  next frame;
* **SIGTERM mid-upload** — stop the whole server while an upload is half sent: exit code and
  time, no upload file left, time until a restarted server on the same state dir is healthy;
* **full state dir** — the state dir on a 64 MiB tmpfs (root) or, failing that, an upload file
  standing on ``/dev/full``: an upload that cannot fit is refused before a byte (-32009, reason
  ``disk``); a chunk that meets the full disk answers -32009 with its upload id and offset; the
  server renders meanwhile; once space is free the same chunk goes through and the upload commits.

Reports min/median/max recovery per situation and every failure.
"""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import signal
import statistics
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

from .fuzz import TOKEN, start_server, stop_server

VOLUME = {"synthetic": {"kind": "marschner_lobb"}}


def _health(url: str) -> dict:
    base = url.replace("ws://", "http://").rsplit("/ws", 1)[0]
    try:
        with urllib.request.urlopen(f"{base}/healthz?token={TOKEN}", timeout=5) as r:
            return json.loads(r.read())
    except urllib.error.HTTPError as e:
        return json.loads(e.read() or b"{}")
    except OSError:
        return {}


def _worker_pid(url: str, timeout: float = 60) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        h = _health(url)
        pid = (h.get("worker") or {}).get("pid")
        if h.get("ok") and pid:
            return int(pid)
        time.sleep(0.05)
    raise RuntimeError("no healthy worker")


def _stats(ms: list[float]) -> dict:
    return {"n": len(ms), "min_ms": round(min(ms), 1), "median_ms": round(statistics.median(ms), 1),
            "max_ms": round(max(ms), 1)} if ms else {"n": 0}


def idle_kills(url: str, n: int) -> dict:
    times, failures = [], []
    for _ in range(n):
        pid = _worker_pid(url)
        t0 = time.monotonic()
        os.kill(pid, signal.SIGKILL)
        deadline = t0 + 30
        while time.monotonic() < deadline:
            h = _health(url)
            new = (h.get("worker") or {}).get("pid")
            if h.get("ok") and new and new != pid:
                times.append((time.monotonic() - t0) * 1e3)
                break
            time.sleep(0.02)
        else:
            failures.append(f"no new worker 30 s after killing {pid}")
    return {"situation": "idle", **_stats(times), "failures": failures}


async def _mid_render(url: str, n: int) -> dict:
    from volserve_client import AsyncClient
    times, failures = [], []
    async with AsyncClient.connect(url, token=TOKEN, timeout=300) as c:
        scene = await c.create_scene(await c.open_volume(**VOLUME), render={"step": 0.25})
        await c.render(scene, 64, 64, format="jpeg")            # resources built, worker warm
        for _ in range(n):
            pid = _worker_pid(url)
            task = asyncio.ensure_future(c.render(scene, 1024, 1024, format="jpeg"))
            await asyncio.sleep(0.3)                               # a few parts in
            t0 = time.monotonic()
            os.kill(pid, signal.SIGKILL)
            try:
                f = await task
                times.append((time.monotonic() - t0) * 1e3)
                if f.width != 1024:
                    failures.append(f"still came back {f.width} wide")
            except Exception as e:  # noqa: BLE001 - reported
                failures.append(f"{type(e).__name__}: {e}"[:200])
    return {"situation": "mid-render", **_stats(times), "failures": failures}


async def _mid_stream(url: str, n: int) -> dict:
    import math
    from volserve_client import AsyncClient
    times, failures = [], []
    async with AsyncClient.connect(url, token=TOKEN, timeout=300) as c:
        scene = await c.create_scene(await c.open_volume(**VOLUME))
        cam = scene.scene["camera"]
        r = math.hypot(cam["position"][0], cam["position"][2])
        async with await c.subscribe(scene, 512, 512, format="jpeg") as sub:
            await sub.next(timeout=120)
            angle = 0.0
            for _ in range(n):
                pid = _worker_pid(url)
                angle += 0.2
                await c.update_scene(scene, camera={**cam, "position": [r * math.sin(angle), cam["position"][1],
                                                                        r * math.cos(angle)]}, interacting=True)
                t0 = time.monotonic()
                os.kill(pid, signal.SIGKILL)
                try:
                    while True:
                        f = await sub.next(timeout=60)
                        if f.header.get("quality") in ("interactive", "still"):
                            break
                    times.append((time.monotonic() - t0) * 1e3)
                except Exception as e:  # noqa: BLE001 - frames.error arrives as the stream's exception
                    failures.append(f"{type(e).__name__}: {e}"[:200])
                while sub.pending():
                    await sub.next(timeout=5)
                await c.update_scene(scene, interacting=False)
                await asyncio.sleep(0.5)
                while sub.pending():
                    await sub.next(timeout=5)
    return {"situation": "mid-stream", **_stats(times), "failures": failures}


async def _half_upload(url: str) -> tuple[object, str]:
    from volserve_client import AsyncClient
    from volserve_proto.framing import pack_binary
    c = await AsyncClient.connect(url, token=TOKEN, timeout=60)
    up = await c.call("volume.upload", {"name": "half", "dims": [256, 256, 64], "dtype": "u1"})
    for off in range(0, up["bytes"] // 2, up["chunk_bytes"]):
        await c._ws.send(pack_binary({"type": "upload", "upload": up["upload"], "offset": off},
                                     b"\x05" * up["chunk_bytes"]))
    await c.call("server.hello", {})
    return c, up["upload"]


def sigterm_mid_upload(engine: str | None, extra: list[str]) -> dict:
    state = tempfile.mkdtemp(prefix="volserve-faults-")
    proc, url, log = start_server(engine, extra, state_dir=state)
    loop = asyncio.new_event_loop()
    try:
        c, uid = loop.run_until_complete(_half_upload(url))
        left_before = os.listdir(Path(state) / "uploads")
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(30)
        exit_ms = (time.monotonic() - t0) * 1e3
        left = os.listdir(Path(state) / "uploads") if (Path(state) / "uploads").exists() else []
        try:
            loop.run_until_complete(c.close())
        except Exception:  # noqa: BLE001 - the server is gone
            pass
    finally:
        loop.close()
        if proc.poll() is None:
            proc.kill()
    t1 = time.monotonic()
    proc2, url2, _ = start_server(engine, extra, state_dir=state)
    restart_ms = (time.monotonic() - t1) * 1e3
    stop_server(proc2)
    shutil.rmtree(state, ignore_errors=True)
    return {"situation": "SIGTERM mid-upload", "upload_files_before": len(left_before), "exit_code": code,
            "exit_ms": round(exit_ms, 1), "upload_files_left": len(left), "restart_to_healthy_ms": round(restart_ms, 1),
            "failures": [f for f in [None if code == 0 else f"exit code {code}",
                                      None if not left else f"left {left}"] if f]}


async def _fill(url: str, state: Path, filler: Path, real_fs: bool) -> dict:
    from volserve_client import AsyncClient
    from volserve_proto.errors import StorageFull
    from volserve_proto.framing import pack_binary
    out: dict = {"failures": []}
    async with AsyncClient.connect(url, token=TOKEN, timeout=60) as c:
        try:   # more than the disk holds: refused before a byte is written
            await c.call("volume.upload", {"name": "huge", "dims": [512, 512, 512], "dtype": "u1"})
            out["failures"].append("a 128 MiB upload on a 64 MiB disk was accepted")
        except StorageFull as e:
            out["too_big"] = {"code": e.code, "reason": e.data.get("reason")}
        up = await c.call("volume.upload", {"name": "fits", "dims": [128, 128, 128], "dtype": "u1"})
        uid, chunk = up["upload"], up["chunk_bytes"]
        if real_fs:    # someone else fills the disk meanwhile
            with open(filler, "wb") as fh:
                try:
                    while True:
                        fh.write(b"\0" * (1 << 20))
                        fh.flush()
                except OSError:
                    pass
        else:
            p = state / "uploads" / f"{uid}.raw"
            p.unlink()
            p.symlink_to("/dev/full")
        t0 = time.monotonic()
        reply = await c.send_raw(pack_binary({"type": "upload", "upload": uid, "offset": 0}, b"\x01" * chunk))
        err = (reply or {}).get("error", {})
        out["full_chunk"] = {"code": err.get("code"), "upload": err.get("data", {}).get("upload") == uid,
                             "offset": err.get("data", {}).get("offset"), "ms": round((time.monotonic() - t0) * 1e3, 1)}
        scene = await c.create_scene(await c.open_volume(**VOLUME))
        f = await c.render(scene, 64, 64, format="jpeg")        # the server goes on serving
        out["renders_while_full"] = f.width == 64
        # space comes back: the same chunk, then the rest, then the commit
        if real_fs:
            filler.unlink()
        else:
            p = state / "uploads" / f"{uid}.raw"
            p.unlink()
            with open(p, "wb") as fh:
                fh.truncate(up["bytes"])
        t1 = time.monotonic()
        for off in range(0, up["bytes"], chunk):
            await c._ws.send(pack_binary({"type": "upload", "upload": uid, "offset": off}, b"\x01" * chunk))
        r = await c.call("volume.commit", {"upload": uid})
        out["recovered_commit_ms"] = round((time.monotonic() - t1) * 1e3, 1)
        out["committed"] = bool(r.get("id"))
    if out.get("full_chunk", {}).get("code") != -32009:
        out["failures"].append(f"full chunk answered {out.get('full_chunk')}")
    return out


def fill_state_dir(engine: str | None, extra: list[str]) -> dict:
    base = Path(tempfile.mkdtemp(prefix="volserve-full-"))
    state = base / "state"
    state.mkdir()
    real_fs = os.geteuid() == 0 and subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64m", "tmpfs", str(state)],
                                                   capture_output=True).returncode == 0
    try:
        proc, url, _ = start_server(engine, [*extra, "--limit", "upload_free_reserve_bytes=1048576"],
                                    state_dir=str(state))
        try:
            out = asyncio.run(_fill(url, state, state / "filler", real_fs))
        finally:
            stop_server(proc)
    finally:
        if real_fs:
            subprocess.run(["umount", str(state)], capture_output=True)
        shutil.rmtree(base, ignore_errors=True)
    return {"situation": "full state dir", "filesystem": "tmpfs 64 MiB" if real_fs else "/dev/full", **out}


def main(args) -> int:
    engine = getattr(args, "engine", None)
    engine = None if engine in (None, "gl") else engine
    n = int(getattr(args, "repeat_faults", 20) or 20)
    rows = []
    proc, url, log = start_server(engine)
    try:
        rows.append(idle_kills(url, n))
        rows.append(asyncio.run(_mid_render(url, n)))
        rows.append(asyncio.run(_mid_stream(url, n)))
        restarts = (_health(url).get("worker") or {}).get("restarts")
    finally:
        stop_server(proc)
    rows.append(sigterm_mid_upload(engine, []))
    rows.append(fill_state_dir(engine, []))
    for row in rows:
        print(json.dumps(row) if args.json else f"{row['situation']}: " + ", ".join(
            f"{k} {v}" for k, v in row.items() if k != "situation"), flush=True)
    print(json.dumps({"bench": "faults", "worker_restarts": restarts, "engine": engine or "gl",
                      "failures": sum(len(r.get("failures", [])) for r in rows)}), flush=True)
    return 0 if all(not r.get("failures") for r in rows) else 1
