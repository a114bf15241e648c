"""``volserve search`` and ``volserve jobs ...``: TF-search jobs from the command line.

Both talk to a server through the Python client: a running one (``--server
ws://host:port/ws``) or an embedded one this command starts in-process (its
own state directory, the dataset's folder as data directory), so a job behaves
the same either way — queued, run by a worker process, durable::

    volserve search neghip.nrrd --basis gaussian --algorithm combined --seed 1 --out results/
    volserve search synthetic:phantom:64 --evaluations 2000 --json
    volserve jobs ls --server ws://viz:8765/ws
    volserve jobs watch j-3f2a... ; volserve jobs cancel j-3f2a... ; volserve jobs results j-3f2a... --out r/
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

DEFAULT_SERVER = os.environ.get("VOLSERVE_URL")


# -- an embedded server ------------------------------------------------------------------------------------

class EmbeddedServer:
    """A Gateway on a free loopback port in a background thread (job workers are its child processes)."""

    def __init__(self, data_dir: Path, state_dir: Path, workers: int = 1) -> None:
        from .jobs.config import JobsConfig
        from .net.gateway import ServerConfig
        self.config = ServerConfig(host="127.0.0.1", port=0, data_dir=data_dir, state_dir=state_dir,
                                   jobs=JobsConfig(workers=workers))
        self.url = ""
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._stop: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread = threading.Thread(target=self._main, name="volserve-embedded", daemon=True)

    def _main(self) -> None:
        from .net.gateway import Gateway

        async def main() -> None:
            self._loop = asyncio.get_running_loop()
            self._stop = asyncio.Event()
            try:
                async with Gateway(self.config) as gw:
                    self.url = gw.url
                    self._ready.set()
                    await self._stop.wait()
            except BaseException as e:  # noqa: BLE001 - reported to the command
                self._error = e
                self._ready.set()
        asyncio.run(main())

    def __enter__(self) -> "EmbeddedServer":
        self._thread.start()
        self._ready.wait(120)
        if self._error is not None:
            raise SystemExit(f"volserve: the embedded server did not start: {self._error}")
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(30)


@contextmanager
def server_url(args: argparse.Namespace, data_dir: Path | None = None) -> Iterator[str]:
    """``--server`` as given, or an embedded server's URL for the duration of the command."""
    if args.server:
        yield args.server
        return
    state = Path(args.state_dir) if args.state_dir else Path(tempfile.mkdtemp(prefix="volserve-search-"))
    data = (data_dir or state / "data").resolve()
    data.mkdir(parents=True, exist_ok=True)
    with EmbeddedServer(data, state.resolve(), workers=args.workers) as srv:
        yield srv.url


def _dataset(arg: str, remote: bool) -> tuple[dict, Path | None]:
    """jobs.submit's dataset fields and (embedded) the data directory to serve."""
    if arg.startswith("synthetic:"):
        parts = arg.split(":")
        spec: dict[str, Any] = {"kind": parts[1]}
        if len(parts) > 2:
            spec["size"] = int(parts[2])
        return {"synthetic": spec}, None
    if remote:
        return {"path": arg}, None                # relative to the server's data directory
    p = Path(arg).resolve()
    if not p.exists():
        raise SystemExit(f"volserve search: {arg}: no such file or folder")
    return {"path": p.name}, p.parent


# -- output ---------------------------------------------------------------------------------------------

def _bar(enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=1000, unit="‰", file=sys.stderr, dynamic_ncols=True,
                bar_format="{l_bar}{bar}| {elapsed}<{remaining} {postfix}")


def _show(bar, event) -> None:
    if bar is None:
        return
    p = event.progress
    bar.n = int(round(1000 * p.fraction))
    best = "-" if p.best_score is None else f"{p.best_score:.3f}"
    eta = "" if p.eta_s is None else f" eta≤{p.eta_s:.0f}s"
    bar.set_postfix_str(f"{event.state} {p.evaluations} evals best {best}{eta}", refresh=False)
    bar.refresh()


def table(results: list) -> str:
    """The ranked results as a text table (rank, score, group, parameters)."""
    if not results:
        return "(no results)"
    names = list(results[0].params)
    head = ["rank", "score", "group", *names]
    rows = [[str(r.rank), f"{r.score:.4f}", "-" if r.group is None else str(r.group),
             *(f"{r.params[n]:.4f}" for n in names)] for r in results]
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(head)]
    line = lambda cells: "  ".join(c.rjust(w) for c, w in zip(cells, widths))  # noqa: E731
    return "\n".join([line(head), line(["-" * w for w in widths]), *map(line, rows)])


def _row_json(r) -> dict:
    return {"rank": r.rank, "score": r.score, "group": r.group, "similarity": r.similarity, "params": r.params,
            "tf": r.tf, "opacity": {"domain": list(r.domain), "values": [float(v) for v in r.opacity]}}


async def _write_out(c, job_id: str, results: list, out: Path) -> None:
    """rank-NN.json (TF, score, params) and rank-NN.png (thumbnail, once the job finished) per result."""
    out.mkdir(parents=True, exist_ok=True)
    for r in results:
        (out / f"rank-{r.rank:02d}.json").write_text(json.dumps(_row_json(r), indent=1) + "\n")
        try:
            thumb = await c.job_thumbnail(job_id, r.rank)
        except Exception:  # noqa: BLE001 - partial results have no thumbnails
            continue
        (out / f"rank-{r.rank:02d}.png").write_bytes(thumb.data)
    (out / "results.json").write_text(json.dumps({"job": job_id, "results": [_row_json(r) for r in results]},
                                                 indent=1) + "\n")


async def _follow(c, job_id: str, progress: bool):
    """Watch a job to its end with a progress bar; returns the ended job."""
    bar = _bar(progress)
    try:
        async with await c.watch_job(job_id) as w:
            if not w.job.done:
                async for event in w:
                    _show(bar, event)
    finally:
        if bar is not None:
            bar.close()
    return await c.get_job(job_id)


async def _report(c, job, args: argparse.Namespace) -> int:
    from volserve_client import JobResult  # noqa: F401 - the rows' type
    results = await c.job_results(job.id)
    if args.out:
        await _write_out(c, job.id, results, Path(args.out))
    if args.json:
        print(json.dumps({"job": {"id": job.id, "state": job.state, "error": job.error,
                                  "evaluations": job.progress.evaluations, "best_score": job.progress.best_score},
                          "results": [_row_json(r) for r in results]}))
    else:
        print(f"job {job.id}: {job.state}" + (f" ({job.error})" if job.error else "")
              + f", {job.progress.evaluations} evaluations")
        print(table(results))
        if args.out:
            print(f"wrote {len(results)} TFs and thumbnails to {args.out}")
    return 0 if job.state == "finished" else 1


# -- commands -------------------------------------------------------------------------------------------

def cmd_search(args: argparse.Namespace) -> int:
    from volserve_client import AsyncClient
    fields, data_dir = _dataset(args.dataset, remote=bool(args.server))

    async def go(url: str) -> int:
        async with AsyncClient.connect(url, token=args.token, timeout=600) as c:
            kw = dict(basis=args.basis, algorithm=args.algorithm, seed=args.seed, evaluations=args.evaluations,
                      seconds=args.seconds, views=args.views, resolution=args.resolution, priority=args.priority,
                      colormap=args.colormap, color=args.color)
            job = await c.submit_job(fields.get("path"), fields.get("synthetic"), **kw)
            if args.detach:
                print(job.id)
                return 0
            try:
                ended = await _follow(c, job.id, progress=not args.no_progress)
            except (KeyboardInterrupt, asyncio.CancelledError):
                await c.cancel_job(job.id)
                print(f"\ncancelled {job.id}", file=sys.stderr)
                return 130
            return await _report(c, ended, args)

    with server_url(args, data_dir) as url:
        return _run(go(url))


def cmd_jobs(args: argparse.Namespace) -> int:
    from volserve_client import AsyncClient

    async def go(url: str) -> int:
        async with AsyncClient.connect(url, token=args.token, timeout=600) as c:
            if args.action == "ls":
                jobs = await c.list_jobs(args.state)
                if args.json:
                    print(json.dumps([{"id": j.id, "state": j.state, "priority": j.priority,
                                       "dataset": j.params.get("path") or j.params.get("synthetic"),
                                       "basis": j.params.get("basis"), "fraction": j.progress.fraction,
                                       "best_score": j.progress.best_score, "error": j.error} for j in jobs]))
                    return 0
                for j in jobs:
                    data = j.params.get("path") or f"synthetic:{(j.params.get('synthetic') or {}).get('kind')}"
                    best = "-" if j.progress.best_score is None else f"{j.progress.best_score:.3f}"
                    print(f"{j.id}  {j.state:9s}  {100 * j.progress.fraction:5.1f}%  best {best:>6s}  "
                          f"{j.params.get('basis')}/{j.params.get('algorithm')}  {data}")
                return 0
            if not args.id:
                raise SystemExit(f"volserve jobs {args.action}: give a job id")
            if args.action == "cancel":
                job = await c.cancel_job(args.id)
                print(f"{job.id}: {job.state}")
                return 0
            if args.action == "watch":
                job = await _follow(c, args.id, progress=not args.no_progress)
                return await _report(c, job, args)
            job = await c.get_job(args.id)          # results
            return await _report(c, job, args)

    with server_url(args) as url:
        return _run(go(url))


def _run(coro) -> int:
    """Run a command's coroutine; a server error is one line for a person, not a traceback."""
    from volserve_client import RpcError
    try:
        return asyncio.run(coro)
    except KeyboardInterrupt:
        return 130
    except RpcError as e:
        where = f" (at {e.path})" if e.path else ""
        print(f"volserve: {e.message}{where}", file=sys.stderr)
        return 2
    except ConnectionError as e:
        print(f"volserve: {e}", file=sys.stderr)
        return 2


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--server", default=DEFAULT_SERVER,
                   help="ws://host:port/ws of a running server (default $VOLSERVE_URL; none: an embedded server)")
    p.add_argument("--token", default=os.environ.get("VOLSERVE_TOKEN"), help="the server's token ($VOLSERVE_TOKEN)")
    p.add_argument("--state-dir", default=None,
                   help="embedded server: its state directory (jobs survive there; default a new temporary one)")
    p.add_argument("--workers", type=int, default=1, help="embedded server: jobs run at once")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--out", default=None, metavar="DIR", help="write rank-NN.json (TF) and rank-NN.png per result")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Register ``search`` and ``jobs`` on the ``volserve`` command's subparsers."""
    from .jobs.spec import DEFAULT_ALGORITHM, DEFAULT_BASIS
    from .search.algorithms import ALGORITHMS
    from .search.space import SPACES

    s = sub.add_parser("search", help="find the best transfer functions of a dataset (a TF-search job)")
    s.add_argument("dataset", help="a file (embedded: a local path; --server: relative to its data dir) "
                                   "or synthetic:KIND[:SIZE]")
    s.add_argument("--basis", choices=list(SPACES), default=DEFAULT_BASIS)
    s.add_argument("--algorithm", choices=list(ALGORITHMS), default=DEFAULT_ALGORITHM)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--evaluations", type=int, default=None, help="budget: at most this many evaluations")
    s.add_argument("--seconds", type=float, default=None, help="budget: at most this many seconds of evaluation")
    s.add_argument("--views", type=int, default=None)
    s.add_argument("--resolution", type=int, default=None, help="side of the search images in pixels")
    s.add_argument("--priority", type=int, default=None)
    s.add_argument("--colormap", default=None, help="colormap of the result TFs")
    s.add_argument("--color", type=float, nargs=3, default=None, metavar=("R", "G", "B"),
                   help="one colour for the result TFs instead of a colormap")
    s.add_argument("--detach", action="store_true", help="submit, print the job id and exit (needs --server)")
    _common(s)
    s.set_defaults(fn=cmd_search)

    j = sub.add_parser("jobs", help="list, watch, cancel and read TF-search jobs")
    j.add_argument("action", choices=["ls", "watch", "cancel", "results"])
    j.add_argument("id", nargs="?", help="job id (watch, cancel, results)")
    j.add_argument("--state", default=None, choices=["queued", "running", "finished", "failed", "cancelled"],
                   help="ls: only jobs in this state")
    _common(j)
    j.set_defaults(fn=cmd_jobs)
