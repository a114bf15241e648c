"""``volserve bench serve --clients N``: round-trip latency and frames/s of N concurrent orbiting clients.

Each client opens a volume, subscribes a 256² JPEG stream and orbits: it sends a camera
update with ``interacting: true`` and waits for the first frame rendered from that
version (or newer), which is the latency a person dragging the mouse feels. All traffic
is on loopback; the run is bounded by ``--seconds``.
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


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_server(data_dir: str | None) -> tuple[subprocess.Popen, str]:
    port = _free_port()
    state = tempfile.mkdtemp(prefix="volserve-bench-")
    cmd = [sys.executable, "-m", "volserve", "serve", "--host", "127.0.0.1", "--port", str(port), "--state-dir", state]
    if data_dir:
        cmd += ["--data-dir", data_dir]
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


async def _client(url: str, volume: dict, size: int, until: float, latencies: list[float], frames: list[int]) -> None:
    from volserve_client import AsyncClient
    async with await AsyncClient.connect(url) as c:
        vol = await c.open_volume(**volume)
        scene = await c.create_scene(vol)
        cam = scene.scene["camera"]
        r = math.hypot(cam["position"][0], cam["position"][2])
        sub = await c.subscribe(scene, size, size, format="jpeg")
        await sub.next(timeout=60)
        angle, n = 0.0, 0
        while time.monotonic() < until:
            angle += 0.1
            pos = [r * math.sin(angle), cam["position"][1], r * math.cos(angle)]
            t0 = time.perf_counter()
            v = await c.update_scene(scene, camera={**cam, "position": pos}, interacting=True)
            while True:
                f = await sub.next(timeout=60)
                n += 1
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


def main(args) -> int:
    volume = {"synthetic": {"kind": "marschner_lobb"}}
    if args.dataset:
        d = args.dataset[0]
        volume = {"synthetic": {"kind": d.split(":")[1]}} if d.startswith("synthetic:") else {"path": d}
    proc = None
    url = args.url
    if url is None:
        proc, url = _start_server(os.environ.get("VOLSERVE_DATA_DIR") or
                                  str(Path(__file__).resolve().parents[4] / "shared" / "datasets"))
    try:
        for n in sorted({1, args.clients}):
            row = asyncio.run(_run(url, n, args.seconds, volume, 256))
            if args.json:
                print(json.dumps(row), flush=True)
            else:
                print(f"{n} client(s): {row['updates']} updates, latency p50 {row['latency_ms_p50']:.1f} ms "
                      f"p95 {row['latency_ms_p95']:.1f} ms, {row['frames_per_s']:.1f} frames/s "
                      f"({row['frames_per_s_per_client']:.1f} per client)", flush=True)
    finally:
        if proc is not None:
            proc.send_signal(signal.SIGINT)
            proc.wait(10)
    return 0
