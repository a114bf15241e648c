"""Blocking wrapper of :class:`~.client.AsyncClient` for scripts and notebooks.

An event loop runs in a background thread; each method submits the coroutine to it and
waits. Usage::

    with Client("ws://localhost:8765/ws") as c:
        vol = c.open_volume(synthetic={"kind": "sphere", "size": 64})
        scene = c.create_scene(vol)
        img = c.render(scene, 256, 256).array()
"""

from __future__ import annotations

import asyncio
import threading
from typing import Any, Coroutine, Iterator, Sequence, TypeVar

import numpy as np

from .client import (AsyncClient, Datasets, Hello, Job, JobEvent, JobResult, JobWatch, Preset, Scene, SceneVersion,
                     Subscription, TfSample, Volume, VolumeInfo)
from .frames import Frame

T = TypeVar("T")


class Client:
    """A blocking connection; the methods mirror :class:`AsyncClient` one for one."""

    def __init__(self, url: str, token: str | None = None, *, validate: bool | None = None,
                 timeout: float = 120.0, reconnect: bool = False) -> None:
        self.timeout = timeout
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="volserve-client", daemon=True)
        self._thread.start()
        try:
            self._client: AsyncClient = self._run(AsyncClient._open(
                url, token, {"validate": validate, "timeout": timeout, "open_timeout": 10.0, "reconnect": reconnect}))
        except BaseException:
            self._stop_loop()
            raise

    def _run(self, coro: Coroutine[Any, Any, T], timeout: float | None = None) -> T:
        fut = asyncio.run_coroutine_threadsafe(coro, self._loop)
        # A little beyond the client's own reply timeout, so its clearer error wins.
        return fut.result((timeout or self.timeout) + 5.0)

    def _stop_loop(self) -> None:
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5)
        self._loop.close()

    def close(self) -> None:
        if self._loop.is_closed():
            return
        try:
            self._run(self._client.close(), timeout=5)
        finally:
            self._stop_loop()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    @property
    def aio(self) -> AsyncClient:
        """The underlying async client (its methods must run on this client's loop)."""
        return self._client

    # -- the RPCs ------------------------------------------------------------------
    def call(self, method: str, params: dict | None = None) -> Any:
        return self._run(self._client.call(method, params))

    def hello(self, client: str = "volserve_client") -> Hello:
        return self._run(self._client.hello(client))

    def list_volumes(self) -> Datasets:
        return self._run(self._client.list_volumes())

    def open_volume(self, path: str | None = None, synthetic: dict | None = None) -> Volume:
        return self._run(self._client.open_volume(path, synthetic))

    def upload_volume(self, array: np.ndarray, spacing: Sequence[float] = (1.0, 1.0, 1.0),
                      name: str = "upload") -> Volume:
        return self._run(self._client.upload_volume(array, spacing, name))

    def upload_files(self, paths: Any, name: str | None = None, *, raw: dict | None = None,
                     spacing: Sequence[float] | None = None, progress: Any = None) -> Volume:
        """Files the server reads with its readers (see :meth:`AsyncClient.upload_files`)."""
        return self._run(self._client.upload_files(paths, name, raw=raw, spacing=spacing, progress=progress))

    def volume_info(self, volume: Volume | str) -> VolumeInfo:
        return self._run(self._client.volume_info(volume))

    def close_volume(self, volume: Volume | str) -> None:
        self._run(self._client.close_volume(volume))

    def tf_presets(self) -> list[Preset]:
        return self._run(self._client.tf_presets())

    def tf_sample(self, tf: dict[str, Any], volume: Volume | str | None = None, n: int | None = None,
                  domain: Sequence[float] | None = None) -> TfSample:
        return self._run(self._client.tf_sample(tf, volume, n, domain))

    def create_scene(self, volume: Volume | str, **parts: Any) -> Scene:
        return self._run(self._client.create_scene(volume, **parts))

    def update_scene(self, scene: Scene | str, **parts: Any) -> SceneVersion:
        return self._run(self._client.update_scene(scene, **parts))

    def get_scene(self, scene: Scene | str) -> Scene:
        return self._run(self._client.get_scene(scene))

    def delete_scene(self, scene: Scene | str) -> None:
        self._run(self._client.delete_scene(scene))

    def render(self, scene: Scene | str, width: int, height: int, format: str = "raw",
               quality: int | None = None) -> Frame:
        return self._run(self._client.render(scene, width, height, format, quality))

    def subscribe(self, scene: Scene | str, width: int, height: int, format: str = "jpeg",
                  quality: int | None = None, auto_ack: bool = True) -> "SyncSubscription":
        sub = self._run(self._client.subscribe(scene, width, height, format, quality, auto_ack))
        return SyncSubscription(self, sub)

    def ack(self, subscription: "SyncSubscription | str", seq: int, wait: bool = False) -> None:
        sid = subscription if isinstance(subscription, str) else subscription.id
        self._run(self._client.ack(sid, seq, wait))

    def unsubscribe(self, subscription: "SyncSubscription | str") -> None:
        sid = subscription if isinstance(subscription, str) else subscription.id
        self._run(self._client.unsubscribe(sid))

    # -- jobs (AsyncClient's, one for one) ---------------------------------------------
    def submit_job(self, path: str | None = None, synthetic: dict | None = None, **kw: Any) -> Job:
        return self._run(self._client.submit_job(path, synthetic, **kw))

    def get_job(self, job: Job | str) -> Job:
        return self._run(self._client.get_job(job))

    def list_jobs(self, state: str | None = None) -> list[Job]:
        return self._run(self._client.list_jobs(state))

    def cancel_job(self, job: Job | str) -> Job:
        return self._run(self._client.cancel_job(job))

    def delete_job(self, job: Job | str) -> None:
        self._run(self._client.delete_job(job))

    def job_results(self, job: Job | str) -> list[JobResult]:
        return self._run(self._client.job_results(job))

    def job_thumbnail(self, job: Job | str, rank: int) -> Frame:
        return self._run(self._client.job_thumbnail(job, rank))

    def watch_job(self, job: Job | str) -> "SyncJobWatch":
        return SyncJobWatch(self, self._run(self._client.watch_job(job)))

    def unsubscribe_job(self, job: Job | str) -> None:
        self._run(self._client.unsubscribe_job(job))


class SyncJobWatch:
    """Blocking iterator over a job's events (ends after ``job.finished``); ``with`` unsubscribes at exit."""

    def __init__(self, client: Client, watch: JobWatch) -> None:
        self._client = client
        self._watch = watch
        self.job = watch.job

    def __iter__(self) -> Iterator[JobEvent]:
        return self

    def __next__(self) -> JobEvent:
        try:
            return self._client._run(self._watch.__anext__(), timeout=None)
        except StopAsyncIteration:
            raise StopIteration from None

    def next(self, timeout: float | None = None) -> JobEvent:
        return self._client._run(self._watch.next(timeout), timeout=timeout)

    def close(self) -> None:
        self._client._run(self._watch.close())

    def __enter__(self) -> "SyncJobWatch":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class SyncSubscription:
    """Blocking iterator over a subscription's frames; ``with`` unsubscribes at exit."""

    def __init__(self, client: Client, sub: Subscription) -> None:
        self._client = client
        self._sub = sub
        self.id = sub.id

    def __iter__(self) -> Iterator[Frame]:
        return self

    def __next__(self) -> Frame:
        try:
            return self._client._run(self._sub.__anext__())
        except StopAsyncIteration:
            raise StopIteration from None

    def next(self, timeout: float | None = None) -> Frame:
        return self._client._run(self._sub.next(timeout), timeout=timeout)

    def ack(self, seq: int) -> None:
        self._client._run(self._sub.ack(seq))

    def close(self) -> None:
        self._client._run(self._sub.close())

    def __enter__(self) -> "SyncSubscription":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
