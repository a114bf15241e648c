"""Progressive stills in the worker: a big frame drawn band by band, a slice of time per request.

Issue 11 item 1 / issue 12 holes 4-5: one 4096² still held the single GL thread for tens of
seconds, so a drag that started meanwhile got no frame, and three clients looping stills
starved a fourth's stream. Now the gateway's scheduler (net/scheduler.py) sends a still as
a sequence of *parts*: each is the full render request plus ``part = {job, budget_ms}``;
the engine draws as many bands (rows ``[y0, y1)``, by a scissor: the pixels equal the
whole frame's) as fit in ``budget_ms`` into the job's frame buffer and answers with the
progress. Between parts the scheduler serves other sessions' frames. The last part
encodes the frame.

A job lives in :class:`StillJobs` (bounded by count and bytes, least recently used out).
A job the table lost (evicted, or the worker restarted) simply starts again from row 0 on
its next part: every part carries the whole request, so nothing else is needed. The
gateway drops a job it abandons (new input, requester gone) with the ``drop_job`` op.

Band height comes from the time the previous band of the job took per row (the first
band from the engine's throughput over past frames, in seconds per sample), so a band
lands near the budget whatever the volume, the TF or the machine. A renderer whose band
also costs a fixed time (a splat pass processes every splat of its sheet, whatever rows
the scissor keeps) would see bands shrink towards one row and the still take hundreds of
fixed costs: once two bands of different heights show a fixed part, band time is fitted as
``fixed + per_row * rows`` and no band is made so thin that the fixed part is more than half
of it. No GL here.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import dataclass, field

from .readback import FrameBytes

#: Jobs a worker keeps at once: a few sessions' stills interleave; more are re-started on demand.
MAX_JOBS = 8
#: Bytes of partial frames kept (4096² JPEG is 48 MiB, PNG 64 MiB, raw 256 MiB).
MAX_JOB_BYTES = 768 << 20
#: The first band of a job with no throughput estimate: this fraction of the frame.
FIRST_BAND_FRACTION = 1 / 32
#: A band grows at most this much over the previous one (per-row cost varies across the image).
MAX_GROWTH = 4.0
#: A band is at most this fraction of the frame: rows differ many times in cost (background rows
#: are nearly free), so bands measured over background let the next one grow into dense rows; a
#: sixteenth of aneurism's 1024x821 still is ~0.1 s of its densest rows on this CPU.
MAX_BAND_FRACTION = 1 / 16
#: Bands are at least this many rows and end on GL rows that are multiples of it (llvmpipe shades
#: 4-row stamps). Measured on aneurism 1024x821 (6 runs, GL-aligned bands, median ratio to the
#: one-shot frame on this shared 2-core CPU): 4 rows 0.90, 8 rows 0.92, 16 rows 0.82, 32 rows 1.12,
#: 64 rows 1.20 - no cost of thin bands above the run-to-run noise (~30 %), so bands stay thin
#: enough that a part ends near its budget.
BAND_ALIGN = 8


@dataclass
class StillJob:
    id: str
    fmt: str
    width: int
    height: int
    out: FrameBytes = field(init=False)
    next_row: int = 0
    parts: int = 0
    bands: int = 0
    #: seconds per row of the last band (None: no band yet)
    row_s: float | None = None
    last_rows: int = 0
    #: (rows, seconds) of the last two bands, for the fixed + per-row fit
    history: list = field(default_factory=list)
    #: a band built resources (a program, a target): the still's time is no rate to learn
    built: bool = False
    started: float = field(default_factory=time.perf_counter)

    def __post_init__(self) -> None:
        self.out = FrameBytes(self.fmt, self.width, self.height)

    @property
    def done(self) -> bool:
        return self.next_row >= self.height

    @property
    def nbytes(self) -> int:
        return len(self.out.data)

    def next_rows(self, budget_s: float, s_per_sample: float | None, samples_per_row: float) -> tuple[int, int]:
        """The next band ``[y0, y1)``: as many rows as ``budget_s`` should take (at least one)."""
        # A row costs at least the average row of a whole still (s_per_sample: the engine learns it
        # from finished stills): the bands measured so far may be background rows, nearly free, and
        # sizing the next band by them alone gave it the dense rest of the frame (672 of aneurism's
        # 821 rows, 1 s of worker time that a drag starting then waited for).
        floor = s_per_sample * samples_per_row if s_per_sample else 0.0
        cap = self.height * MAX_BAND_FRACTION
        fit = self.band_cost()
        if fit is not None:
            fixed, per_row = fit
            per_row = max(per_row, floor)
            rows = max((budget_s - fixed) / per_row, fixed / per_row)
            rows = min(rows, max(1, self.last_rows) * MAX_GROWTH)
            cap = max(cap, fixed / per_row)      # never so thin that the fixed part is over half
        elif self.row_s is not None and self.row_s > 0:
            rows = budget_s / max(self.row_s, floor)
            rows = min(rows, max(1, self.last_rows) * MAX_GROWTH)
            if rows < BAND_ALIGN and self.last_rows <= 2 * BAND_ALIGN:
                # the thinnest band overruns the budget: alternate one and two of them for the fit
                rows = 3 * BAND_ALIGN - self.last_rows
        elif s_per_sample:
            rows = budget_s / max(s_per_sample * samples_per_row, 1e-9)
        else:
            rows = self.height * FIRST_BAND_FRACTION
        rows = min(rows, cap)
        y0 = self.next_row
        y1 = min(self.height, y0 + max(BAND_ALIGN, int(math.floor(rows))))
        # Snap the band's end to a GL row (counted from the bottom) that is a multiple of BAND_ALIGN.
        y1 = min(self.height, self.height - BAND_ALIGN * ((self.height - y1) // BAND_ALIGN))
        return y0, max(y0 + 1, y1)

    def advance(self, rows: tuple[int, int], seconds: float) -> None:
        y0, y1 = rows
        self.next_row = y1
        self.bands += 1
        self.last_rows = y1 - y0
        self.row_s = seconds / max(1, y1 - y0)
        self.history = [*self.history[-1:], (y1 - y0, seconds)]

    def band_cost(self) -> tuple[float, float] | None:
        """(fixed s, s per row) from the last two bands when they show a fixed part worth a
        quarter of a band's time or more; None: bands cost in proportion to their rows."""
        if len(self.history) < 2:
            return None
        (r1, t1), (r2, t2) = self.history
        if r1 == r2:
            return None
        per_row = (t2 - t1) / (r2 - r1)
        fixed = t1 - per_row * r1
        if per_row <= 0 or fixed < 0.25 * min(t1, t2):
            return None
        return fixed, per_row


class StillJobs:
    """The worker's partial stills by job id: bounded by count and bytes, least recently used evicted."""

    def __init__(self, max_jobs: int = MAX_JOBS, max_bytes: int = MAX_JOB_BYTES) -> None:
        self.max_jobs = max_jobs
        self.max_bytes = max_bytes
        self._jobs: OrderedDict[str, StillJob] = OrderedDict()
        #: jobs evicted before they finished (their next part starts again), for stats and tests
        self.evicted = 0
        self.restarted = 0
        # Ids of jobs started recently, to count restarts of lost jobs; bounded.
        self._seen: OrderedDict[str, None] = OrderedDict()

    def __len__(self) -> int:
        return len(self._jobs)

    def __contains__(self, job_id: str) -> bool:
        return job_id in self._jobs

    @property
    def nbytes(self) -> int:
        return sum(j.nbytes for j in self._jobs.values())

    def get(self, job_id: str, fmt: str, width: int, height: int) -> StillJob:
        """The job's state, made (or made again, if the size or format changed) as needed."""
        job = self._jobs.get(job_id)
        if job is not None and (job.fmt, job.width, job.height) == (fmt, width, height):
            self._jobs.move_to_end(job_id)
            return job
        if job is None and job_id in self._seen:
            self.restarted += 1
        job = StillJob(job_id, fmt, width, height)
        self._jobs[job_id] = job
        self._seen[job_id] = None
        while len(self._seen) > 4 * self.max_jobs:
            self._seen.popitem(last=False)
        self._evict(keep=job_id)
        return job

    def drop(self, job_id: str) -> bool:
        self._seen.pop(job_id, None)
        return self._jobs.pop(job_id, None) is not None

    def _evict(self, keep: str) -> None:
        while len(self._jobs) > self.max_jobs or (self.nbytes > self.max_bytes and len(self._jobs) > 1):
            oldest = next(iter(self._jobs))
            if oldest == keep:
                break
            del self._jobs[oldest]
            self.evicted += 1

    def stats(self) -> dict:
        return {"jobs": len(self._jobs), "job_bytes": self.nbytes, "evicted": self.evicted,
                "restarted": self.restarted}


__all__ = ["MAX_JOBS", "MAX_JOB_BYTES", "StillJob", "StillJobs"]
