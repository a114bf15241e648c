"""Seeded mutations of every valid vector: each gets a JSON-RPC answer, never an internal error.

Bad input must get a clear error with a path and leave the server working; an internal
error (−32603) here means some input reached domain code unvalidated.
"""

from __future__ import annotations

import asyncio
import copy
import json
import random

import pytest

from test_protocol import VALID, _session_run, data_dir  # noqa: F401  (fixture re-used)

MUTANTS_PER_VECTOR = 8
REPLACEMENTS = [None, -1, 0, 2**63, -1e308, 1e308, 0.5, "", "x" * 300, "../../etc/passwd", [], [1, 2, 3],
                {}, {"a": 1}, True, False, [[0, 0, 0, 0]] * 10]


def _leaves(obj, path=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _leaves(v, path + (i,))
    yield path


def _mutate(message: dict, rng: random.Random) -> dict:
    m = copy.deepcopy(message)
    params = m.get("params")
    if not isinstance(params, dict):
        m["params"] = rng.choice(REPLACEMENTS)
        return m
    paths = [p for p in _leaves(params) if p]
    op = rng.random()
    if not paths or op < 0.1:
        params["unexpected_field"] = rng.choice(REPLACEMENTS)
        return m
    path = rng.choice(paths)
    parent = params
    for key in path[:-1]:
        parent = parent[key]
    if op < 0.25 and isinstance(parent, dict):
        del parent[path[-1]]
    else:
        parent[path[-1]] = rng.choice(REPLACEMENTS)
    return m


CASES = [(f"{name}-{i}", vec) for name, vec in VALID if isinstance(vec["message"], dict)
         and "id" in vec["message"] for i in range(MUTANTS_PER_VECTOR)]


@pytest.mark.parametrize("case,vector", CASES, ids=[c for c, _ in CASES])
def test_mutated_vector_gets_an_answer_not_an_internal_error(case, vector, data_dir, tmp_path):  # noqa: F811
    rng = random.Random(case)
    mutated = _mutate(vector["message"], rng)
    reply, _, _ = asyncio.run(_session_run({"message": json.dumps(mutated)}, data_dir, tmp_path))
    assert reply is not None, f"no answer to {mutated}"
    if "error" in reply:
        assert reply["error"]["code"] != -32603, f"internal error for {mutated}: {reply['error']}"
        assert reply["error"]["message"]
