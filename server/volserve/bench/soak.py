"""``volserve bench soak --clients 100 --minutes M``: many mixed clients against one server, for a while.

Classes (shares of ``--clients``, seeded):

* ``orbit`` (70 %): a viewer with a 256² JPEG stream that drags now and then (2 s of updates
  every 33 ms with ``interacting: true``, then 3-10 s still, like a person): latency from an
  update to the first frame of that version or newer;
* ``still`` (10 %): ``scene.render`` of a 512² JPEG, then 1-3 s of thinking;
* ``upload`` (8 %): upload a 32³ volume, commit, render 64², close it;
* ``reconnect`` (the rest but one): connect, hello, open, render 64², disconnect, again;
* ``nonreader`` (one): asks for 1024² raw stills and never reads its socket (the outbox bound
  and the send stall must drop it; it then comes back and does it again).

Reported: per class the operations, errors (the non-reader's drops are its expected outcome,
counted apart), latency p50/p95/max; the server's process tree over time (RSS, file
descriptors, threads, worker restarts, connections); the goal (issue 12) is 0 errors for the
well-behaved classes, RSS flat after warm-up, the orbit class's p95 under 250 ms.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import random
import socket
import statistics
import time
import urllib.request
from collections import defaultdict
from pathlib import Path

import numpy as np

from .fuzz import TOKEN, descendants, start_server, stop_server, tree_rss_mib

SPHERE = {"synthetic": {"kind": "marschner_lobb"}}


class Stats:
    def __init__(self) -> None:
        self.lat: dict[str, list[float]] = defaultdict(list)
        self.ops: dict[str, int] = defaultdict(int)
        self.errors: dict[str, list[str]] = defaultdict(list)
        self.drops = 0

    def ok(self, cls: str, ms: float) -> None:
        self.ops[cls] += 1
        self.lat[cls].append(ms)

    def error(self, cls: str, e: BaseException) -> None:
        self.errors[cls].append(f"{type(e).__name__}: {e}"[:200])

    def summary(self) -> dict:
        out = {}
        for cls in sorted(set(self.ops) | set(self.errors)):
            v = sorted(self.lat[cls])
            out[cls] = {"ops": self.ops[cls], "errors": len(self.errors[cls]),
                        "error_examples": self.errors[cls][:3],
                        "p50_ms": round(statistics.median(v), 1) if v else None,
                        "p95_ms": round(v[min(len(v) - 1, int(0.95 * len(v)))], 1) if v else None,
                        "max_ms": round(v[-1], 1) if v else None}
        return out


async def orbit(url: str, token: str, until: float, rng: random.Random, st: Stats) -> None:
    from volserve_client import AsyncClient
    async with AsyncClient.connect(url, token=token, timeout=120) as c:
        scene = await c.create_scene(await c.open_volume(**SPHERE))
        cam = scene.scene["camera"]
        r = math.hypot(cam["position"][0], cam["position"][2])
        async with await c.subscribe(scene, 256, 256, format="jpeg") as sub:
            await sub.next(timeout=120)
            angle = rng.random() * 6.28
            await asyncio.sleep(rng.random() * 5)
            while time.monotonic() < until:
                drag_end = time.monotonic() + 2.0
                while time.monotonic() < min(drag_end, until):
                    angle += 0.05
                    t0 = time.perf_counter()
                    v = await c.update_scene(scene, camera={**cam, "position": [r * math.sin(angle), cam["position"][1],
                                                                                r * math.cos(angle)]},
                                             interacting=True)
                    while True:
                        f = await sub.next(timeout=120)
                        if (f.version or 0) >= v.version:
                            break
                    st.ok("orbit", (time.perf_counter() - t0) * 1e3)
                    await asyncio.sleep(0.033)
                await c.update_scene(scene, interacting=False)
                await asyncio.sleep(3 + 7 * rng.random())
                while sub.pending():
                    await sub.next(timeout=5)


async def still(url: str, token: str, until: float, rng: random.Random, st: Stats) -> None:
    from volserve_client import AsyncClient
    async with AsyncClient.connect(url, token=token, timeout=300) as c:
        scene = await c.create_scene(await c.open_volume(**SPHERE))
        while time.monotonic() < until:
            t0 = time.perf_counter()
            await c.render(scene, 512, 512, format="jpeg")
            st.ok("still", (time.perf_counter() - t0) * 1e3)
            await asyncio.sleep(1 + 2 * rng.random())


async def upload(url: str, token: str, until: float, rng: random.Random, st: Stats) -> None:
    from volserve_client import AsyncClient
    async with AsyncClient.connect(url, token=token, timeout=120) as c:
        while time.monotonic() < until:
            t0 = time.perf_counter()
            data = np.random.default_rng(rng.randrange(1 << 30)).integers(0, 255, (32, 32, 32), dtype=np.uint8)
            vol = await c.upload_volume(data, name="soak")
            scene = await c.create_scene(vol)
            await c.render(scene, 64, 64, format="jpeg")
            await c.close_volume(vol)
            st.ok("upload", (time.perf_counter() - t0) * 1e3)
            await asyncio.sleep(1 + 3 * rng.random())


async def reconnect(url: str, token: str, until: float, rng: random.Random, st: Stats) -> None:
    from volserve_client import AsyncClient
    while time.monotonic() < until:
        t0 = time.perf_counter()
        async with AsyncClient.connect(url, token=token, timeout=120) as c:
            await c.hello()
            scene = await c.create_scene(await c.open_volume(**SPHERE))
            await c.render(scene, 64, 64, format="jpeg")
        st.ok("reconnect", (time.perf_counter() - t0) * 1e3)
        await asyncio.sleep(0.5 + rng.random())


def _nonreader_round(port: int, token: str, seconds: float) -> str:
    """Blocking: a client that opens a scene, then asks for 1024² raw stills and never reads again."""
    from websockets.client import ClientProtocol
    from websockets.frames import Opcode
    from websockets.uri import parse_uri
    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    proto = ClientProtocol(parse_uri(f"ws://127.0.0.1:{port}/ws?token={token}"), max_size=None)
    proto.send_request(proto.connect())

    def flush() -> None:
        for d in proto.data_to_send():
            sock.sendall(d)

    def call(obj: dict) -> dict:
        proto.send_text(json.dumps(obj).encode())
        flush()
        while True:
            data = sock.recv(1 << 20)
            if not data:
                raise ConnectionError("closed")
            proto.receive_data(data)
            for ev in proto.events_received():
                if getattr(ev, "opcode", None) is Opcode.TEXT:
                    msg = json.loads(ev.data)
                    if msg.get("id") == obj["id"]:
                        return msg["result"]
    flush()
    from websockets.protocol import State
    while proto.state is not State.OPEN:           # the handshake's response
        data = sock.recv(65536)
        if not data:
            return "refused"
        proto.receive_data(data)
        proto.events_received()
    try:
        vol = call({"jsonrpc": "2.0", "id": 1, "method": "volume.open", "params": SPHERE})
        scene = call({"jsonrpc": "2.0", "id": 2, "method": "scene.create", "params": {"volume": vol["id"]}})
        end = time.monotonic() + seconds
        sock.settimeout(2.0)
        rid = 10
        while time.monotonic() < end:   # from here on nothing is read
            rid += 1
            proto.send_text(json.dumps({"jsonrpc": "2.0", "id": rid, "method": "scene.render", "params": {
                "scene": scene["id"], "width": 1024, "height": 1024, "format": "raw"}}).encode())
            flush()
            time.sleep(0.2)
        return "still connected"
    except OSError as e:
        return f"dropped ({type(e).__name__})"
    finally:
        sock.close()


async def nonreader(url: str, token: str, until: float, rng: random.Random, st: Stats) -> None:
    port = int(url.rsplit(":", 1)[1].split("/")[0])
    while time.monotonic() < until:
        t0 = time.perf_counter()
        how = await asyncio.to_thread(_nonreader_round, port, token, min(90.0, until - time.monotonic()))
        if how.startswith("dropped"):
            st.drops += 1
        st.ok("nonreader", (time.perf_counter() - t0) * 1e3)


def _health(url: str, token: str) -> dict:
    base = url.replace("ws://", "http://").rsplit("/ws", 1)[0]
    try:
        with urllib.request.urlopen(f"{base}/healthz?token={token}", timeout=5) as r:
            return json.loads(r.read())
    except Exception as e:  # noqa: BLE001 - a sample that failed is a sample too
        return {"error": str(e)}


def _tree(pid: int) -> dict:
    pids = [pid, *descendants(pid)]
    fds = threads = 0
    for p in pids:
        try:
            fds += len(os.listdir(f"/proc/{p}/fd"))
            threads += len(os.listdir(f"/proc/{p}/task"))
        except OSError:
            pass
    return {"processes": len(pids), "rss_mib": tree_rss_mib(pid), "fds": fds, "threads": threads}


async def soak(url: str, token: str, clients: int, minutes: float, seed: int, pid: int | None) -> dict:
    rng = random.Random(seed)
    until = time.monotonic() + minutes * 60
    st = Stats()
    n_orbit, n_still, n_upload = round(clients * 0.7), round(clients * 0.1), round(clients * 0.08)
    n_reconnect = max(0, clients - n_orbit - n_still - n_upload - 1)
    plan = [orbit] * n_orbit + [still] * n_still + [upload] * n_upload + [reconnect] * n_reconnect + [nonreader]
    samples: list[dict] = []

    async def run(fn, i: int) -> None:
        await asyncio.sleep(i * 0.05)     # ramp up over a few seconds
        r = random.Random(rng.randrange(1 << 30))
        name = fn.__name__
        while time.monotonic() < until:
            try:
                await fn(url, token, until, r, st)
            except Exception as e:  # noqa: BLE001 - counted, and the client comes back
                st.error(name, e)
                await asyncio.sleep(1.0)

    async def monitor() -> None:
        t0 = time.monotonic()
        while time.monotonic() < until:
            h = await asyncio.to_thread(_health, url, token)
            sample = {"t_s": round(time.monotonic() - t0, 1), "connections": h.get("connections"),
                      "worker_restarts": (h.get("worker") or {}).get("restarts"),
                      "outbox_bytes": h.get("outbox_bytes")}
            if pid is not None:
                sample.update(_tree(pid))
            samples.append(sample)
            await asyncio.sleep(10)

    mon = asyncio.ensure_future(monitor())
    await asyncio.gather(*(run(fn, i) for i, fn in enumerate(plan)))
    mon.cancel()
    summary = st.summary()
    rss = [s["rss_mib"] for s in samples if "rss_mib" in s]
    warm = rss[len(rss) // 4:] if rss else []
    return {"bench": "soak", "clients": clients, "minutes": minutes, "seed": seed,
            "classes": {"orbit": n_orbit, "still": n_still, "upload": n_upload, "reconnect": n_reconnect,
                        "nonreader": 1},
            "results": summary, "nonreader_drops": st.drops,
            "errors_well_behaved": sum(v["errors"] for k, v in summary.items() if k != "nonreader"),
            "rss_mib": {"first": rss[0] if rss else None, "after_warmup_min": min(warm) if warm else None,
                        "after_warmup_max": max(warm) if warm else None, "last": rss[-1] if rss else None},
            "worker_restarts": samples[-1].get("worker_restarts") if samples else None,
            "samples": samples}


def main(args) -> int:
    clients = int(args.clients)
    engine = getattr(args, "engine", None)
    proc = None
    url, token, pid = args.url, os.environ.get("VOLSERVE_TOKEN", ""), None
    if url is None:
        proc, url, log = start_server(None if engine in (None, "gl") else engine,
                                      ["--limit", f"max_connections={max(64, clients + 16)}",
                                       "--limit", "send_stall_timeout_s=10"])
        token, pid = TOKEN, proc.pid
    try:
        row = asyncio.run(soak(url, token, clients, float(args.minutes), int(args.seed), pid))
        row["server_alive"] = proc is None or proc.poll() is None
        row["engine"] = engine or "gl"
    finally:
        if proc is not None:
            stop_server(proc)
    if args.json:
        print(json.dumps(row), flush=True)
    else:
        print(json.dumps({k: v for k, v in row.items() if k != "samples"}, indent=1), flush=True)
        for s in row["samples"]:
            print(json.dumps(s), flush=True)
    return 0 if row["errors_well_behaved"] == 0 and row["server_alive"] else 1
