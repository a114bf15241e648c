"""net/bus.py: server-wide topics, per-connection subscriptions, bounded latest-per-topic delivery."""

from __future__ import annotations

import asyncio
import json

import pytest

from session_helpers import open_session, settle

from volserve.net import schemas
from volserve.net.bus import SERVER_TOPIC, Bus
from volserve.net.protocol import NOTIFICATIONS


def progress(bus: Bus, job: int, done: int, retain: bool = False) -> int:
    return bus.publish(f"job.{job}", "job.progress", {"job": job, "done": done}, retain=retain)


def drain(sub) -> list:
    out = []
    while (note := sub.take()) is not None:
        out.append(note)
    return out


def test_publish_reaches_exactly_the_topics_subscribers():
    bus = Bus()
    a, b, c = bus.subscriber(), bus.subscriber(), bus.subscriber()
    a.subscribe("job.1")
    b.subscribe("job.1")
    b.subscribe("job.2")
    assert progress(bus, 1, 10) == 2 and progress(bus, 2, 20) == 1 and progress(bus, 3, 30) == 0
    assert [n.params["done"] for n in drain(a)] == [10]
    assert [n.params["done"] for n in drain(b)] == [10, 20]
    assert drain(c) == []
    assert bus.publish(SERVER_TOPIC, "server.shutdown", {"reason": "x"}) == 3   # everyone is on "server"
    c.unsubscribe(SERVER_TOPIC)                                                  # and stays on it
    assert [n.method for n in drain(c)] == ["server.shutdown"] and SERVER_TOPIC in c.topics


def test_a_newer_notification_replaces_the_undelivered_one_of_its_topic():
    bus = Bus()
    sub = bus.subscriber()
    sub.subscribe("job.1")
    sub.subscribe("job.2")
    progress(bus, 1, 1)
    progress(bus, 2, 1)
    progress(bus, 1, 2)
    progress(bus, 1, 3)
    notes = drain(sub)
    assert [(n.topic, n.params["done"]) for n in notes] == [("job.2", 1), ("job.1", 3)]   # newest last
    assert sub.replaced == 2 and sub.dropped == 0 and sub.delivered == 2
    assert notes[0].seq < notes[1].seq


def test_the_backlog_bounds_distinct_pending_topics():
    bus = Bus(backlog=8)
    sub = bus.subscriber()
    for job in range(100):
        sub.subscribe(f"job.{job}")
        progress(bus, job, job)
    assert len(sub) == 8 and sub.dropped == 92
    assert [n.params["job"] for n in drain(sub)] == list(range(92, 100))        # the newest topics stay


def test_many_subscribers_and_a_slow_one():
    """A slow reader costs one slot per topic; fast readers see every notification."""
    bus = Bus()
    fast = [bus.subscriber() for _ in range(500)]
    slow = bus.subscriber()
    for s in fast + [slow]:
        s.subscribe("job.1")
        s.subscribe("job.2")
    seen = {id(s): [] for s in fast}
    for done in range(1, 201):
        progress(bus, 1, done)
        if done % 50 == 0:
            progress(bus, 2, done)
        for s in fast:                                  # fast readers drain after every publication
            seen[id(s)].extend(n.params["done"] for n in drain(s))
        assert len(slow) <= 2                           # never more than one per topic
    assert all(v[:4] == [1, 2, 3, 4] and len(v) == 204 for v in seen.values())
    last = drain(slow)
    assert [(n.topic, n.params["done"]) for n in last] == [("job.1", 200), ("job.2", 200)]
    assert slow.replaced == 200 + 4 - 2 and slow.dropped == 0


def test_topics_outlive_subscribers_and_retained_news_reaches_latecomers():
    bus = Bus(max_retained=2)
    first = bus.subscriber()
    first.subscribe("job.1")
    progress(bus, 1, 40, retain=True)
    first.close()
    assert bus.subscribers("job.1") == 0 and progress(bus, 1, 50, retain=True) == 0
    assert first.take() is None                          # a closed subscriber holds nothing
    late = bus.subscriber()
    late.subscribe("job.1")                              # the topic's last news at once
    assert [n.params["done"] for n in drain(late)] == [50]
    progress(bus, 2, 1, retain=True)
    progress(bus, 3, 1, retain=True)                     # job.1 is the least recently published: dropped
    assert bus.topics == ["job.1", "job.2", "job.3", SERVER_TOPIC]  # job.1: still has a subscriber
    again = bus.subscriber()
    again.subscribe("job.1")
    assert drain(again) == []
    bus.forget("job.3")
    again.subscribe("job.3")
    assert drain(again) == []


def test_unsubscribing_withdraws_what_is_pending():
    bus = Bus()
    sub = bus.subscriber()
    sub.subscribe("job.1")
    progress(bus, 1, 1)
    sub.unsubscribe("job.1")
    progress(bus, 1, 2)
    assert drain(sub) == [] and bus.subscribers("job.1") == 0


def test_get_waits_and_close_wakes_it():
    async def go():
        bus = Bus()
        sub = bus.subscriber()
        sub.subscribe("job.1")
        waiter = asyncio.ensure_future(sub.get())
        await settle()
        assert not waiter.done()
        progress(bus, 1, 7)
        note = await asyncio.wait_for(waiter, 1)
        closing = asyncio.ensure_future(sub.get())
        await settle()
        sub.close()
        return note, await asyncio.wait_for(closing, 1)
    note, after_close = asyncio.run(go())
    assert note.params == {"job": 1, "done": 7} and after_close is None


def test_sessions_deliver_bus_notifications_and_a_slow_one_gets_the_latest(tmp_path):
    (tmp_path / "data").mkdir()

    async def go():
        async with open_session(tmp_path / "data", tmp_path / "state") as a:
            services = a.services
            gate = asyncio.Event()                      # the slow connection's outbox is full until set
            slow_out: list = []
            from volserve.net.session import Session
            slow = Session(services, slow_out.append, wait_writable=gate.wait)
            try:
                for s in (a.session, slow):
                    s.subscriber.subscribe("job.9")
                for done in range(1, 11):
                    progress(services.bus, 9, done)
                    await settle()
                services.bus.publish(SERVER_TOPIC, "server.shutdown", {"reason": "test"})
                await settle()
                before_gate = list(slow_out)
                gate.set()
                await settle()
                fast = [json.loads(m) for m in a.out]
                return fast, before_gate, [json.loads(m) for m in slow_out]
            finally:
                await slow.close()
    fast, before_gate, slow = asyncio.run(go())
    assert [m["params"]["done"] for m in fast if m["method"] == "job.progress"] == list(range(1, 11))
    assert fast[-1]["method"] == "server.shutdown"
    schemas.validator(NOTIFICATIONS["server.shutdown"]).validate(fast[-1]["params"])
    assert before_gate == []
    # nothing is taken while the outbox is full; then the latest of each topic, oldest topic first
    assert [(m["method"], m["params"].get("done")) for m in slow] == \
        [("job.progress", 10), ("server.shutdown", None)]


def test_a_closed_session_leaves_the_bus(tmp_path):
    (tmp_path / "data").mkdir()

    async def go():
        async with open_session(tmp_path / "data", tmp_path / "state") as s:
            s.session.subscriber.subscribe("job.1")
            bus = s.services.bus
            during = bus.subscribers("job.1"), bus.subscribers(SERVER_TOPIC)
        return during, bus.subscribers("job.1"), bus.subscribers(SERVER_TOPIC)
    assert asyncio.run(go()) == ((1, 1), 0, 0)


def test_backlog_must_hold_a_topic():
    with pytest.raises(ValueError):
        Bus(backlog=0).subscriber()
