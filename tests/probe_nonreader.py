"""Measure a server's memory while one client sends renders and never reads (issue 12, hole 1).

Starts ``volserve serve`` with the fake engine (frames at memory speed, as on a fast GPU), opens one raw websocket that asks for
``--renders`` raw frames and then stops reading, samples the server's RSS (gateway process
and its children) every half second for ``--seconds``, disconnects, waits, samples again.
Prints one JSON object. Not a test: tests/test_hardening.py asserts the bound; this records it::

    .venv/bin/python tests/probe_nonreader.py --seconds 30 --size 1024 [--limit send_stall_timeout_s=10]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parent), str(Path(__file__).resolve().parents[1] / "server"),
                str(Path(__file__).resolve().parents[1] / "client")]

from test_hardening import RawClient, Server  # noqa: E402


def tree_rss_mib(pid: int) -> tuple[float, float]:
    """RSS of ``pid`` and of all its descendants, MiB."""
    def rss(p: int) -> float:
        try:
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
        except OSError:
            pass
        return 0.0

    def children(p: int) -> list[int]:
        out = []
        for t in Path(f"/proc/{p}/task").iterdir():
            try:
                out += [int(c) for c in (t / "children").read_text().split()]
            except OSError:
                pass
        return out

    own, total, todo = rss(pid), 0.0, [pid]
    while todo:
        p = todo.pop()
        total += rss(p)
        todo += children(p)
    return own, total


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--size", type=int, default=1024, help="frame side (raw float32 RGBA)")
    ap.add_argument("--renders", type=int, default=100000, help="stop sending after this many")
    ap.add_argument("--rate", type=float, default=20.0, help="renders sent per second (paced, as a viewer would)")
    ap.add_argument("--limit", action="append", default=[], metavar="NAME=VALUE")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="volserve-probe-"))
    (tmp / "data").mkdir()
    extra = [a for lim in args.limit for a in ("--limit", lim)]
    srv = Server(tmp, "--data-dir", str(tmp / "data"), *extra)
    try:
        c = RawClient(srv.port, token=None, rcvbuf=64 << 10)
        vol = c.call("volume.open", {"synthetic": {"kind": "sphere", "size": 32}})["result"]["id"]
        scene = c.call("scene.create", {"volume": vol})["result"]["id"]
        time.sleep(0.5)
        base = tree_rss_mib(srv.proc.pid)
        c.sock.settimeout(0.05)
        sent, samples, t0 = 0, [], time.monotonic()
        dropped_at = None
        next_sample = t0
        while time.monotonic() - t0 < args.seconds:
            due = min(args.renders, int((time.monotonic() - t0) * args.rate) + 1)
            try:
                while sent < due:
                    c.send(json.dumps({"jsonrpc": "2.0", "id": 10 + sent, "method": "scene.render",
                                       "params": {"scene": scene, "width": args.size, "height": args.size,
                                                  "format": "raw"}}))
                    sent += 1
            except OSError:
                pass  # our send buffer is full: the server is not reading us
            if time.monotonic() >= next_sample:
                own, total = tree_rss_mib(srv.proc.pid)
                samples.append((round(time.monotonic() - t0, 1), round(own), round(total)))
                if dropped_at is None and "dropped: nothing sent" in srv.log.read_text():
                    dropped_at = round(time.monotonic() - t0, 1)
                next_sample += 0.5
            time.sleep(0.02)
        c.close()
        time.sleep(5.0)
        after = tree_rss_mib(srv.proc.pid)
        print(json.dumps({
            "frame_bytes": args.size * args.size * 16, "renders_sent": sent, "limits": args.limit,
            "baseline_mib": [round(b) for b in base], "peak_gateway_mib": max(s[1] for s in samples),
            "peak_tree_mib": max(s[2] for s in samples), "end_gateway_mib": samples[-1][1],
            "after_disconnect_mib": [round(a) for a in after], "dropped_at_s": dropped_at,
            "samples_t_gateway_tree": samples[:: max(1, len(samples) // 12)],
        }))
    finally:
        srv.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
