"""What a ``tf_search`` job asks for, normalised: the one place that fills defaults and builds the search config.

A job names its dataset by data-directory path (relative, as the client gave it)
or by a synthetic spec, never by a connection's volume id, so it survives the
connection and a restart; the worker resolves the path against the data
directory when it runs the job (a dataset that vanished meanwhile fails the job
with a message that says so).

Stored form (``jobs.params`` of the store, what ``jobs.get`` shows)::

    {"kind": "tf_search", "path": "neghip.nrrd" | "synthetic": {...},
     "basis": "gaussian", "algorithm": "combined", "seed": 1,
     "budget": {"evaluations": 2000, "seconds": 60.0},     # each optional
     "views": 6, "resolution": 64, "colormap": "ct" | "color": [r, g, b]}

Defaults are thesis Table 3.1 (6 views) and the search resolution of
:mod:`volserve.search.evaluate` (64², where a Gaussian search meets the
issue's time target on 2 cores).
"""

from __future__ import annotations

import copy
import inspect
from dataclasses import dataclass, field
from typing import Any

from ..search.algorithms import ALGORITHMS
from ..search.evaluate import DEFAULT_SIZE, DEFAULT_VIEWS
from ..search.run import SearchConfig
from ..search.space import SPACES

KIND = "tf_search"
#: Job kinds the server runs.
KINDS = (KIND,)
DEFAULT_BASIS = "gaussian"
DEFAULT_ALGORITHM = "combined"
DEFAULT_COLORMAP = "grayscale"
#: Search image sides accepted (pixels): below 16 no view shows structure; above 512 one evaluation of
#: 6 views takes seconds on llvmpipe and a search hours.
MIN_RESOLUTION, MAX_RESOLUTION = 16, 512
#: Views per candidate: two is the fewest that has a difference image (Eq. 3.7); 32 is 496 pairs.
MIN_VIEWS, MAX_VIEWS = 2, 32


class JobSpecError(ValueError):
    """A job parameter the schema let through but the server cannot use; ``path`` is relative to params."""

    def __init__(self, message: str, path: str) -> None:
        super().__init__(message)
        self.path = path


@dataclass(frozen=True)
class SearchJob:
    """A ``tf_search`` job's parameters with every default filled in."""

    basis: str = DEFAULT_BASIS
    algorithm: str = DEFAULT_ALGORITHM
    seed: int = 0
    path: str | None = None
    synthetic: dict[str, Any] | None = None
    max_evaluations: int | None = None
    max_seconds: float | None = None
    views: int = DEFAULT_VIEWS
    resolution: int = DEFAULT_SIZE
    colormap: str | None = DEFAULT_COLORMAP
    color: tuple[float, float, float] | None = None
    #: SearchConfig fields beyond the protocol's (benchmarks and tests: fewer seeds, other thresholds).
    search: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if (self.path is None) == (self.synthetic is None):
            raise JobSpecError("give exactly one of path and synthetic", "")
        if self.basis not in SPACES:
            raise JobSpecError(f"unknown basis {self.basis!r}; expected one of {sorted(SPACES)}", "/basis")
        if self.algorithm not in ALGORITHMS:
            raise JobSpecError(f"unknown algorithm {self.algorithm!r}; expected one of {list(ALGORITHMS)}",
                               "/algorithm")
        if not MIN_VIEWS <= self.views <= MAX_VIEWS:
            raise JobSpecError(f"views must be in [{MIN_VIEWS}, {MAX_VIEWS}]", "/views")
        if not MIN_RESOLUTION <= self.resolution <= MAX_RESOLUTION:
            raise JobSpecError(f"resolution must be in [{MIN_RESOLUTION}, {MAX_RESOLUTION}]", "/resolution")
        if self.color is not None and self.colormap is not None:
            raise JobSpecError("give colormap or color, not both", "/color")
        if self.colormap is not None:
            from ..tf import COLORMAPS
            if self.colormap not in COLORMAPS:
                raise JobSpecError(f"unknown colormap {self.colormap!r}; expected one of {list(COLORMAPS)}",
                                   "/colormap")
        if self.synthetic is not None:
            check_synthetic(self.synthetic)
        try:
            self.config()
        except (TypeError, ValueError) as e:
            raise JobSpecError(f"search settings: {e}", "/search") from None

    # -- JSON ----------------------------------------------------------------------------------------------
    @classmethod
    def from_json(cls, params: dict[str, Any]) -> SearchJob:
        """From ``jobs.submit`` params (schema-valid) or the stored form.

        Raises:
            JobSpecError: a value the schema cannot judge (unknown synthetic kind, colormap, ...).
        """
        p = dict(params)
        budget = p.get("budget") or {}
        color = p.get("color")
        colormap = p.get("colormap", None if color is not None else DEFAULT_COLORMAP)
        return cls(basis=p.get("basis", DEFAULT_BASIS), algorithm=p.get("algorithm", DEFAULT_ALGORITHM),
                   seed=int(p.get("seed", 0)), path=p.get("path"),
                   synthetic=copy.deepcopy(p["synthetic"]) if "synthetic" in p else None,
                   max_evaluations=None if budget.get("evaluations") is None else int(budget["evaluations"]),
                   max_seconds=None if budget.get("seconds") is None else float(budget["seconds"]),
                   views=int(p.get("views", DEFAULT_VIEWS)), resolution=int(p.get("resolution", DEFAULT_SIZE)),
                   colormap=colormap, color=None if color is None else tuple(float(c) for c in color),
                   search=dict(p.get("search") or {}))

    def to_json(self) -> dict[str, Any]:
        """The stored form (every default spelt out), which :meth:`from_json` reads back."""
        out: dict[str, Any] = {"kind": KIND}
        if self.path is not None:
            out["path"] = self.path
        else:
            out["synthetic"] = copy.deepcopy(self.synthetic)
        out.update({"basis": self.basis, "algorithm": self.algorithm, "seed": self.seed, "views": self.views,
                    "resolution": self.resolution})
        budget: dict[str, Any] = {}
        if self.max_evaluations is not None:
            budget["evaluations"] = self.max_evaluations
        if self.max_seconds is not None:
            budget["seconds"] = self.max_seconds
        out["budget"] = budget
        if self.color is not None:
            out["color"] = list(self.color)
        else:
            out["colormap"] = self.colormap
        if self.search:
            out["search"] = dict(self.search)
        return out

    # -- what the worker builds from it ----------------------------------------------------------------------
    def config(self) -> SearchConfig:
        """The search run's configuration (Table 3.1 defaults, this job's seed, algorithm and budget)."""
        return SearchConfig(algorithm=self.algorithm, seed=self.seed, max_evaluations=self.max_evaluations,
                            max_seconds=self.max_seconds, **self.search)

    def volume_spec(self, data_dir: str) -> dict[str, Any]:
        """The render engine's volume spec (``{"path": absolute}`` or ``{"synthetic": ...}``).

        Raises:
            FileNotFoundError: the dataset is no longer inside the data directory.
        """
        if self.synthetic is not None:
            return {"synthetic": copy.deepcopy(self.synthetic)}
        from ..volume.paths import PathError, resolve_inside
        try:
            return {"path": str(resolve_inside(data_dir, self.path, must_exist=True))}
        except PathError as e:
            raise FileNotFoundError(f"dataset {self.path!r} is no longer in the data directory ({e})") from None

    @property
    def dataset(self) -> str:
        """A name for messages: the path, or ``synthetic:KIND``."""
        return self.path if self.path is not None else f"synthetic:{self.synthetic.get('kind')}"


def check_synthetic(spec: dict[str, Any]) -> None:
    """Kind and parameter names of a synthetic spec, without building the volume (the gateway reads no voxels).

    Values are checked by the generator when the worker builds it; a bad one fails the job with its message.

    Raises:
        JobSpecError: unknown kind or parameter.
    """
    from ..volume.synthetic import SYNTHETIC
    kind = spec.get("kind")
    if kind not in SYNTHETIC:
        raise JobSpecError(f"unknown synthetic kind {kind!r}; expected one of {list(SYNTHETIC)}", "/synthetic/kind")
    accepted = set(inspect.signature(SYNTHETIC[kind]).parameters)
    for name in spec:
        if name != "kind" and name not in accepted:
            raise JobSpecError(f"synthetic {kind!r}: unknown parameter {name!r}; accepts {sorted(accepted)}",
                               f"/synthetic/{name}")
