"""net/outbox.py without a socket, and the gateway's Origin policy without a server."""

from __future__ import annotations

import asyncio

import pytest

from volserve.net.gateway import OriginPolicy, parse_origin
from volserve.net.outbox import Outbox


def test_outbox_counts_bytes_with_hysteresis():
    async def go():
        box = Outbox(high_water=100)
        box.put("x" * 60)
        assert box.writable and box.nbytes == 60
        box.put(b"y" * 50)                     # 110 >= 100: stop reading
        assert not box.writable
        msg, n = await box.get()
        assert (msg, n) == ("x" * 60, 60) and box.nbytes == 110  # counted until sent
        box.done(n)
        assert box.nbytes == 50 and not box.writable   # 50 is not below the low-water mark (50)
        msg, n = await box.get()
        box.done(n)
        assert box.nbytes == 0 and box.writable
    asyncio.run(go())


def test_outbox_close_releases_everything_and_wakes_waiters():
    async def go():
        box = Outbox(high_water=10)
        for _ in range(5):
            box.put(b"z" * 1000)
        assert not box.writable
        waiter = asyncio.ensure_future(box.wait_writable())
        getter_box = Outbox(high_water=10)
        getter = asyncio.ensure_future(getter_box.get())
        await asyncio.sleep(0)
        box.close()
        getter_box.close()
        await asyncio.wait_for(waiter, 1)
        assert await asyncio.wait_for(getter, 1) is None
        assert box.nbytes == 0 and len(box) == 0
        box.put(b"late")                       # after the connection ended: dropped
        assert box.nbytes == 0 and await box.get() is None
    asyncio.run(go())


def test_a_message_in_flight_freed_by_close_is_not_subtracted_twice():
    async def go():
        box = Outbox(high_water=10)
        box.put(b"a" * 8)
        _, n = await box.get()
        box.close()
        box.done(n)
        assert box.nbytes == 0
    asyncio.run(go())


@pytest.mark.parametrize("origin,key", [
    ("http://127.0.0.1:8765", ("http", "127.0.0.1", 8765)),
    ("https://Viz.Example.org", ("https", "viz.example.org", 443)),
    ("http://[::1]:80", ("http", "::1", 80)),
    ("https://viz.example.org/path", None), ("ftp://x", None), ("null", None), ("http://a:99999", None),
])
def test_parse_origin(origin, key):
    assert parse_origin(origin) == key


def test_origin_policy():
    policy = OriginPolicy(["https://viz.example.org"], own_names=("myhost",))
    assert policy.allows(None, "anything")
    assert policy.allows("https://viz.example.org:443", "proxy")
    assert not policy.allows("https://viz.example.org:8443", "proxy")
    assert policy.allows("http://localhost:3000", "localhost:8765")
    assert policy.allows("http://10.1.2.3:8765", "10.1.2.3:8765")          # the page we served, by IP
    assert not policy.allows("http://10.1.2.3:9999", "10.1.2.3:8765")      # another port on that IP
    assert policy.allows("http://myhost:8765", "myhost:8765")               # by this machine's name
    assert not policy.allows("http://evil.example:8765", "evil.example:8765")   # DNS rebinding
    assert not policy.allows("null", "localhost:8765")
    assert OriginPolicy(["null"]).allows("null", None)
    with pytest.raises(ValueError):
        OriginPolicy(["viz.example.org"])
