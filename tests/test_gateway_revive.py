"""Issue 12 item 6: kill -9 of an idle render worker; /healthz is 200 again within 2 s, 20 times in a row."""

from __future__ import annotations

import asyncio
import http.client
import os
import signal
import time

from gateway_helpers import start_server

from volserve_client import AsyncClient


def test_idle_worker_killed_20_times_is_replaced_and_healthz_recovers_within_2s(tmp_path):
    srv = start_server(tmp_path)
    worker = srv.gateway.worker
    latencies = []
    try:
        for _ in range(20):
            pid = worker.pid
            os.kill(pid, signal.SIGKILL)
            t0 = time.monotonic()
            while True:
                conn = http.client.HTTPConnection(*srv.http, timeout=2)
                conn.request("GET", "/healthz")
                status = conn.getresponse().status
                conn.close()
                if status == 200 and worker.pid not in (None, pid):
                    break
                assert time.monotonic() - t0 < 2.0, "no replacement worker within 2 s"
                time.sleep(0.01)
            latencies.append(time.monotonic() - t0)
        assert worker.restarts == 20

        async def go():
            async with AsyncClient.connect(srv.url) as c:
                vol = await c.open_volume(synthetic={"kind": "sphere", "size": 8})
                return (await c.render(await c.create_scene(vol), 4, 4)).width
        assert asyncio.run(go()) == 4
    finally:
        srv.stop()
    print(f"healthz 200 again after kill -9: max {max(latencies):.3f} s, mean {sum(latencies) / 20:.3f} s")
