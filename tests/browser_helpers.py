"""Helpers for the browser tests (tests/test_*browser*.py, test_page_controls.py): the server
subprocess, headless Chromium and its pages, canvas signatures, URL-hash state and the protocol
vectors."""

from __future__ import annotations

import base64
import json
import os
import shutil
import socket
import struct
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "test-artifacts" / "browser"
VECTORS = ROOT / "proto" / "vectors"
CHROMIUM = os.environ.get("VOLSERVE_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic"]
SERVER_START_TIMEOUT_S = 120.0  # first start compiles shaders and builds CL kernels on llvmpipe/PoCL
FRAME_TIMEOUT_MS = 90_000  # a still of a small volume takes well under a second; leave room for a slow CI box


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _healthy(url: str) -> bool:
    try:
        with urllib.request.urlopen(url + "healthz", timeout=2) as r:
            return r.status == 200
    except (urllib.error.URLError, OSError):
        return False


@dataclass
class ServerProcess:
    """``python -m volserve serve`` on a free port with the shared datasets, or an external URL."""

    url: str
    state_dir: Path | None = None
    data_dir: Path | None = None
    port: int = 0
    proc: subprocess.Popen | None = None
    external: bool = False
    site: Path | None = None  # a folder put first on PYTHONPATH of the server and its workers

    @classmethod
    def start(cls, state_dir: Path, data_dir: Path, sitecustomize: str | None = None) -> "ServerProcess":
        """Start a server; ``sitecustomize`` is Python run at start-up of every server process
        (gateway and spawned workers alike), e.g. to monkeypatch a default."""
        ext = os.environ.get("VOLSERVE_TEST_SERVER_URL")
        if ext and sitecustomize is None:
            url = ext if ext.endswith("/") else ext + "/"
            if not _healthy(url):
                pytest.fail(f"VOLSERVE_TEST_SERVER_URL={ext} does not answer /healthz")
            return cls(url=url, external=True)
        srv = cls(url="", state_dir=state_dir, data_dir=data_dir, port=_free_port())
        if sitecustomize is not None:
            srv.site = state_dir / "site"
            srv.site.mkdir(exist_ok=True)
            (srv.site / "sitecustomize.py").write_text(sitecustomize)
        srv._launch()
        return srv

    def _launch(self) -> None:
        assert self.state_dir is not None
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(([str(self.site)] if self.site else []) + [str(ROOT / "server"), str(ROOT / "client")]
                                            + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
        self.log = open(self.state_dir / "server.log", "ab")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "volserve", "serve", "--host", "127.0.0.1", "--port", str(self.port),
             "--data-dir", str(self.data_dir), "--state-dir", str(self.state_dir)],
            cwd=ROOT, env=env, stdout=self.log, stderr=subprocess.STDOUT)
        self.url = f"http://127.0.0.1:{self.port}/"
        deadline = time.monotonic() + SERVER_START_TIMEOUT_S
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                pytest.fail(f"volserve serve exited with {self.proc.returncode}:\n{self.log_tail()}")
            if _healthy(self.url):
                return
            time.sleep(0.2)
        self.stop()
        pytest.fail(f"volserve serve did not answer /healthz within {SERVER_START_TIMEOUT_S:.0f} s:\n{self.log_tail()}")

    def log_tail(self, n: int = 4000) -> str:
        if self.state_dir is None:
            return ""
        self.log.flush()
        return (self.state_dir / "server.log").read_bytes()[-n:].decode("utf-8", "replace")

    def stop(self) -> None:
        if self.proc is None:
            return
        self.proc.terminate()
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=15)
        self.proc = None
        self.log.close()

    def restart(self, down_s: float = 1.0) -> None:
        """Stop and start again on the same port (the page must reconnect by itself)."""
        self.stop()
        time.sleep(down_s)
        self._launch()


def launch_chromium():
    """(playwright, browser) for headless Chromium; skips when either is missing."""
    sync_api = pytest.importorskip("playwright.sync_api")
    if not Path(CHROMIUM).exists() or shutil.which(CHROMIUM) is None:
        pytest.skip(f"Chromium not installed at {CHROMIUM} (apt-get install -y chromium)")
    pw = sync_api.sync_playwright().start()
    try:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
    except Exception:
        pw.stop()
        raise
    return pw, browser


@contextmanager
def chromium() -> Iterator[Any]:
    """Headless Chromium for a module's pages (``with chromium() as browser``)."""
    pw, browser = launch_chromium()
    try:
        yield browser
    finally:
        browser.close()
        pw.stop()


@contextmanager
def new_page(browser: Any, width: int, height: int, downloads: bool = False) -> Iterator[Any]:
    """A page in its own context; ``page.console_errors`` collects console errors and page errors."""
    context = browser.new_context(viewport={"width": width, "height": height}, accept_downloads=downloads)
    page = context.new_page()
    page.console_errors = []
    page.on("console", lambda m: m.type == "error" and page.console_errors.append(m.text))
    page.on("pageerror", lambda e: page.console_errors.append(f"pageerror: {e}"))
    try:
        yield page
    finally:
        context.close()


def shown_errors(page: Any) -> list[str]:
    """The error messages the page shows the person."""
    return page.locator("#messages .msg.error").all_inner_texts()


def hash_for(state: dict) -> str:
    """The '#...' fragment the page reads its view state from (base64url JSON, no padding)."""
    return "#" + base64.urlsafe_b64encode(json.dumps(state).encode()).decode().rstrip("=")


def open_viewer(page, url: str) -> None:
    page.goto(url)
    page.wait_for_function("window.volserve !== undefined", timeout=30_000)


#: The error messages the page shows, as one string (the text includes a repeat count).
_SHOWN_ERRORS_JS = "[...document.querySelectorAll('#messages .msg.error')].map((m) => m.textContent).join('\\n')"


def wait_for_still(page, after_seq: int | None = None, timeout_ms: int = FRAME_TIMEOUT_MS) -> dict:
    """Wait until the page shows a full-quality frame newer than ``after_seq`` with nothing pending.

    Returns the frame header. Fails with the messages shown on the page, if any, and at once
    when an error message appears (or repeats) while waiting: a refused scene or a failed
    frame would otherwise only show as a timeout.
    """
    cond = """([after, errors0]) => {
        const shown = %s;
        if (shown && shown !== errors0) return {error: shown};
        const a = window.volserve;
        return Boolean(a && a.inSync && (after === null || a.stats.last.seq > after));
    }""" % _SHOWN_ERRORS_JS
    errors0 = page.evaluate(_SHOWN_ERRORS_JS)
    try:
        for settle in (True, False):
            got = page.wait_for_function(cond, arg=[after_seq, errors0], timeout=timeout_ms, polling=50).json_value()
            if isinstance(got, dict) and "error" in got:
                raise AssertionError(f"error shown while waiting for a still after seq {after_seq}: {got['error']!r}")
            if settle:  # a frame that was already on the wire must not arrive right after we look
                page.wait_for_timeout(250)
    except AssertionError:
        raise
    except Exception as e:
        shown = page.locator("#messages").inner_text()
        last = page.evaluate("window.volserve && window.volserve.stats.last")
        raise AssertionError(f"no still frame after seq {after_seq}: {e}\nmessages: {shown!r}\nlast frame: {last}") from None
    return page.evaluate("volserve.stats.last")


def canvas_signature(page, side: int = 48) -> dict:
    """A small grey thumbnail of the frame canvas plus colour statistics."""
    return page.evaluate(
        """(side) => {
            const c = document.getElementById('view');
            const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
            const thumb = new Array(side * side).fill(0), cnt = new Array(side * side).fill(0);
            const colours = new Set();
            let sum = 0, sum2 = 0;
            const n = c.width * c.height;
            for (let y = 0; y < c.height; y++) {
                for (let x = 0; x < c.width; x++) {
                    const i = 4 * (y * c.width + x);
                    const g = 0.299 * d[i] + 0.587 * d[i + 1] + 0.114 * d[i + 2];
                    const t = Math.floor(y * side / c.height) * side + Math.floor(x * side / c.width);
                    thumb[t] += g; cnt[t] += 1; sum += g; sum2 += g * g;
                    colours.add(((d[i] >> 3) << 10) | ((d[i + 1] >> 3) << 5) | (d[i + 2] >> 3));
                }
            }
            const mean = sum / n;
            return { thumb: thumb.map((v, k) => v / Math.max(1, cnt[k])), distinct: colours.size,
                     mean, std: Math.sqrt(Math.max(0, sum2 / n - mean * mean)), width: c.width, height: c.height };
        }""", side)


def canvas_mean_rgb(page) -> list[float]:
    """Mean red, green and blue (0-255) of the frame canvas."""
    return page.evaluate(
        """() => {
            const c = document.getElementById('view');
            const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
            const s = [0, 0, 0];
            for (let i = 0; i < d.length; i += 4) { s[0] += d[i]; s[1] += d[i + 1]; s[2] += d[i + 2]; }
            const n = d.length / 4;
            return s.map((v) => v / n);
        }""")


def signature_difference(a: dict, b: dict) -> float:
    """How much two frames differ: summed absolute thumbnail difference relative to the brighter one.

    Relative, because volume renderings are mostly black background: 0.1 means a tenth
    of the picture's brightness moved or changed, whatever the TF makes of the data.
    """
    diff = sum(abs(x - y) for x, y in zip(a["thumb"], b["thumb"]))
    return diff / max(sum(a["thumb"]), sum(b["thumb"]), 1e-9)


# -- protocol vectors ---------------------------------------------------------------------------------------


#: Codes of the errors that the envelope (not a method's params) decides: the page's codec must agree on them.
ENVELOPE_CODES = (-32700, -32600)


@dataclass
class Vector:
    """One protocol vector, as the page's codec should judge it."""

    name: str
    description: str
    kind: str  # "text": data is the message text; "binary": data is base64 of the whole message
    data: str
    accept: bool  # the codec must accept it (valid, or invalid only in its params)
    code: int | None = None  # when refused: the JSON-RPC code the server answers with
    path: str | None = None

    def for_page(self) -> dict[str, Any]:
        return {"name": self.name, "kind": self.kind, "data": self.data}


def load_vectors() -> list[Vector]:
    """proto/vectors/{valid,invalid}/*.json as text messages for the page's codec.

    A vector's ``message`` is the JSON value to send, or (a string) the exact text. Invalid
    vectors whose error is decided by the envelope (parse error, invalid request) must be
    refused with the same code and path; the rest are well-formed envelopes with bad params,
    which the codec must let through to the server.
    """
    out = []
    for group in ("valid", "invalid"):
        for f in sorted((VECTORS / group).glob("*.json")):
            v = json.loads(f.read_text())
            msg = v["message"]
            text = msg if isinstance(msg, str) else json.dumps(msg)
            expect = v.get("expect") or {}
            code = expect.get("error_code")
            refused = group == "invalid" and code in ENVELOPE_CODES
            out.append(Vector(f"{group}/{f.name}", v.get("description", ""), "text", text, accept=not refused,
                              code=code if refused else None, path=expect.get("path") if refused else None))
    return out


def binary_cases() -> list[Vector]:
    """Binary messages, good and broken, judged by the server's own framing code and binary.json.

    The oracle is ``volserve.net.framing.unpack_binary`` (framing) plus the ``binary.json``
    schema (header fields): the page's parser must agree with both.
    """
    from jsonschema.exceptions import ValidationError

    from volserve.net.errors import ParseError
    from volserve.net.framing import MAX_HEADER_BYTES, unpack_binary
    from volserve.net.schemas import validator

    frame = {"type": "frame", "subscription": "f1", "scene": "s1", "seq": 7, "version": 3, "format": "jpeg",
             "width": 64, "height": 48, "channels": 3, "dtype": "u1", "render_ms": 12.5, "encode_ms": 1.25,
             "quality": "still", "dropped": 0}
    still = {**frame, "request": 5, "quality": "interactive"}
    del still["subscription"], still["dropped"]

    def msg(header: Any, payload: bytes = b"\xff\xd8\xff", raw: bytes | None = None) -> bytes:
        head = raw if raw is not None else json.dumps(header).encode()
        return struct.pack(">I", len(head)) + head + payload

    def without(key: str) -> dict:
        return {k: v for k, v in frame.items() if k != key}

    cases: dict[str, bytes] = {
        "frame": msg(frame),
        "frame_no_payload": msg(frame, b""),
        "render_frame": msg(still),
        "render_frame_string_request": msg({**still, "request": "shot-1"}),
        "frame_raw_format": msg({**frame, "format": "raw", "channels": 4, "dtype": "f4"}, b"\0" * 16),
        "upload": msg({"type": "upload", "upload": "u1", "offset": 4096}, b"\1\2"),
        "empty": b"",
        "short_prefix": b"\0\0\1",
        "length_past_end": struct.pack(">I", 500) + b'{"type": "frame"}',
        "length_over_limit": struct.pack(">I", MAX_HEADER_BYTES + 1) + b"{}" + b" " * 16,
        "empty_header": struct.pack(">I", 0) + b"payload",
        "header_not_utf8": msg(None, raw=b'{"type": "\xff\xfe"}'),
        "header_not_json": msg(None, raw=b"{type: frame}"),
        "header_nan": msg(None, raw=b'{"type": "frame", "render_ms": NaN}'),
        "header_array": msg(["frame"]),
        "header_string": msg("frame"),
        "type_unknown": msg({**frame, "type": "thumbnail"}),
        "both_request_and_subscription": msg({**frame, "request": 1}),
        "neither_request_nor_subscription": msg(without("subscription")),
        "seq_missing": msg(without("seq")),
        "seq_negative": msg({**frame, "seq": -1}),
        "seq_float": msg({**frame, "seq": 1.5}),
        "width_zero": msg({**frame, "width": 0}),
        "format_unknown": msg({**frame, "format": "gif"}),
        "quality_unknown": msg({**frame, "quality": "best"}),
        "channels_five": msg({**frame, "channels": 5}),
        "render_ms_negative": msg({**frame, "render_ms": -1}),
        "scene_missing": msg(without("scene")),
        "upload_extra_field": msg({"type": "upload", "upload": "u1", "offset": 0, "size": 3}),
        "upload_offset_negative": msg({"type": "upload", "upload": "u1", "offset": -4}),
    }
    check = validator("binary.json")
    out = []
    for name, data in cases.items():
        try:
            header, _ = unpack_binary(data)
            check.validate(header)
            ok = True
        except (ParseError, ValidationError):
            ok = False
        out.append(Vector(f"binary/{name}", name.replace("_", " "), "binary", base64.b64encode(data).decode(), ok))
    return out
