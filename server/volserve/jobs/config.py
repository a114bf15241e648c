"""The job system's settings: the ``[jobs]`` table of the server's config file, and their reasons.

::

    [jobs]
    workers = 1          # jobs running at once
    nice = 10
    threads = 2          # LP_NUM_THREADS of each job worker (llvmpipe)
"""

from __future__ import annotations

import json
import os
import tomllib
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any, Mapping


@dataclass(frozen=True)
class JobsConfig:
    # Jobs running at once, one worker process each. 1 on a 2-core machine: a second search would
    # halve both and take a core from the render worker; a GPU server can run one per spare core.
    workers: int = 1
    # Niceness added to job workers: CFS then gives the render worker ~9x their CPU share when both
    # are busy (weights 1024 vs 110), so an interactive viewer keeps its frame rate during a search.
    nice: int = 10
    # llvmpipe threads per job worker (LP_NUM_THREADS); None: every core (the niceness keeps the render
    # worker ahead; a search renders 6 small views per candidate, which splits into few tiles anyway).
    threads: int | None = None
    # Seconds a worker's lease lasts without a report: after a crash or kill -9 a job waits this long
    # before the reaper requeues it. Reports come every report_s, so 10 s survives a stalled second.
    lease_s: float = 10.0
    # Seconds between progress reports (partial results + checkpoint + progress in one commit);
    # the protocol promises job.progress at least every 2 s while a job runs.
    report_s: float = 1.0
    # Seconds between reaper passes (expired leases -> queued, or failed after max_attempts).
    reap_s: float = 2.0
    # Seconds an idle worker waits before looking at the queue again when nobody woke it (a job
    # submitted by another gateway on the same store, or requeued by its reaper).
    poll_s: float = 2.0
    # Claims per job before the reaper gives up and fails it (a job that kills its worker each time).
    max_attempts: int = 3

    def __post_init__(self) -> None:
        if self.workers < 0:
            raise ValueError("jobs.workers must be >= 0 (0: the server queues jobs but runs none)")
        if self.threads is not None and self.threads < 1:
            raise ValueError("jobs.threads must be >= 1")
        for name in ("lease_s", "report_s", "reap_s", "poll_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"jobs.{name} must be > 0")
        if self.report_s * 2 >= self.lease_s:
            raise ValueError("jobs.lease_s must exceed two report intervals (report_s)")
        if self.max_attempts < 1:
            raise ValueError("jobs.max_attempts must be >= 1")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], base: "JobsConfig | None" = None) -> "JobsConfig":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown jobs setting {unknown[0]!r}; known: {', '.join(sorted(known))}")
        return replace(base or cls(), **dict(values))

    @classmethod
    def load(cls, config: str | Path | None = None, overrides: Mapping[str, Any] | None = None) -> "JobsConfig":
        """Defaults, then the config file's ``[jobs]`` table, then ``overrides`` (CLI flags)."""
        out = cls()
        if config:
            p = Path(config)
            text = p.read_text()
            data = tomllib.loads(text) if p.suffix.lower() == ".toml" else json.loads(text)
            if isinstance(data, dict) and isinstance(data.get("jobs"), dict):
                out = cls.from_mapping(data["jobs"], out)
        return cls.from_mapping(overrides or {}, out)

    def worker_env(self) -> dict[str, str]:
        return {"LP_NUM_THREADS": str(self.threads or os.cpu_count() or 1)}

    def to_json(self) -> dict[str, Any]:
        return asdict(self)
