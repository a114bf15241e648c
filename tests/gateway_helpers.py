"""Test helpers: an in-process volserve server (fake engine) on a free port, in its own thread and loop.

The server's event loop runs in a background thread so each test can drive it with
``asyncio.run(...)`` and the real client library over a real socket.
"""

from __future__ import annotations

import asyncio
import sys
import threading
from concurrent.futures import Future
from pathlib import Path
from typing import Any, Coroutine

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for sub in ("server", "client", "tests"):
    if str(ROOT / sub) not in sys.path:
        sys.path.insert(0, str(ROOT / sub))

from volserve.net.gateway import Gateway, ServerConfig  # noqa: E402
from volserve.net.limits import Limits  # noqa: E402

FAKE_ENGINE = "fake_engine:FakeEngine"
TOKEN = "s3cret-token"


def make_data_dir(root: Path) -> Path:
    """The fixture data directory of proto/vectors/README.md plus a small readable volume."""
    data = root / "data"
    (data / "sub").mkdir(parents=True)
    (data / "broken.nrrd").write_bytes(b"NRRD0004\nthis is not a header\n\x00\x01garbage")
    outside = root / "outside"
    outside.mkdir()
    (outside / "anything.nrrd").write_bytes(b"NRRD0004\n")
    (outside / "secret.txt").write_text("not for clients")
    (data / "escape").symlink_to(outside, target_is_directory=True)
    ramp = np.arange(6 * 5 * 4, dtype=np.uint8).reshape(4, 5, 6)  # (Z, Y, X): dims 6x5x4, values 0..119
    np.save(data / "tiny.npy", ramp)
    return data


def make_web_root(root: Path, outside: Path) -> Path:
    web = root / "web"
    (web / "js").mkdir(parents=True)
    (web / "index.html").write_text("<!doctype html><title>volserve</title><script type=module src=js/app.js></script>")
    (web / "js" / "app.js").write_text("export const answer = 42;\n")
    (web / "style.css").write_text("body { margin: 0 }\n")
    (web / "logo.svg").write_text('<svg xmlns="http://www.w3.org/2000/svg"/>')
    (web / "logo.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    (web / "leak").symlink_to(outside, target_is_directory=True)
    return web


class ServerThread:
    """A Gateway running in a thread; ``url`` for clients, ``run(coro)`` to act inside the server's loop."""

    def __init__(self, config: ServerConfig) -> None:
        self.config = config
        self.gateway: Gateway | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._ready = threading.Event()
        self._stop: asyncio.Event | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._main, name="volserve-test-server", daemon=True)

    def start(self) -> "ServerThread":
        self._thread.start()
        if not self._ready.wait(60):
            raise RuntimeError("test server did not start in 60 s")
        if self._error is not None:
            raise self._error
        return self

    def _main(self) -> None:
        async def main() -> None:
            self._loop = asyncio.get_running_loop()
            self._stop = asyncio.Event()
            try:
                async with Gateway(self.config) as gw:
                    self.gateway = gw
                    await gw.wait_worker()
                    self._ready.set()
                    await self._stop.wait()
            except BaseException as e:  # surface start-up failures in the test, not in a thread
                self._error = e
                self._ready.set()

        asyncio.run(main())

    def run(self, coro: Coroutine[Any, Any, Any], timeout: float = 30.0) -> Any:
        assert self._loop is not None
        fut: Future = asyncio.run_coroutine_threadsafe(coro, self._loop)
        return fut.result(timeout)

    @property
    def url(self) -> str:
        assert self.gateway is not None
        return self.gateway.url

    @property
    def http(self) -> tuple[str, int]:
        assert self.gateway is not None
        return "127.0.0.1", self.gateway.port

    def stop(self) -> None:
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(30)


def start_server(tmp: Path, **overrides: Any) -> ServerThread:
    """Fake-engine server on a free port with the fixture data dir; limits etc. via ``overrides``."""
    data = make_data_dir(tmp)
    web = make_web_root(tmp, tmp / "outside")
    cfg = dict(host="127.0.0.1", port=0, data_dir=data, state_dir=tmp / "state", web_root=web,
               engine_factory=FAKE_ENGINE, engine_kwargs={"sleep_per_mpix": 0.5}, check_results=True,
               limits=Limits())
    cfg.update(overrides)
    return ServerThread(ServerConfig(**cfg)).start()
