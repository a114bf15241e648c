"""The server-wide notification bus: topics that outlive a connection, delivered latest-first.

A *topic* is a name (``"server"``, later ``"job.<id>"``) that exists whether or not anyone
listens: a job's progress is published to its topic while its watchers come and go. Each
connection holds one :class:`Subscriber` and subscribes it to the topics it cares about;
every subscriber is on :data:`SERVER_TOPIC` from the start, so ``server.shutdown`` reaches
every connection.

Delivery is bounded per subscriber, the way frame streams are (``scheduler.py``): a
subscriber's mailbox holds at most one undelivered notification *per topic* — a newer one
replaces the older (counted in ``replaced``), so a slow reader watching a job gets its
latest progress, not a backlog of stale percentages — and at most ``backlog`` topics; past
that the oldest pending topic is dropped (counted in ``dropped``). Publishing never waits
for a reader: it only files notifications into mailboxes.

A topic may keep its last notification (``retain=True``, like an MQTT retained message):
a subscriber joining later gets it at once (e.g. the current progress of a running job).

The bus holds no sockets; the session's delivery task moves notifications from its
mailbox into the connection's outbox when the outbox has room (:meth:`Subscriber.get`).
"""

from __future__ import annotations

import asyncio
import itertools
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

#: Every subscriber is on this topic: server-wide notices (``server.shutdown``).
SERVER_TOPIC = "server"
#: Distinct topics one subscriber may have pending: a viewer watches a handful of jobs; 64
#: bounds a stalled connection's notification memory to 64 small messages.
DEFAULT_BACKLOG = 64
#: Retained topics kept (least recently published dropped first): one per recent job.
MAX_RETAINED = 1024


@dataclass(frozen=True)
class Notification:
    """One published notification: its topic, the JSON-RPC method and params it is sent as."""

    topic: str
    method: str
    params: dict[str, Any]
    #: bus-wide publication order
    seq: int


class Subscriber:
    """One connection's topics and its mailbox (latest notification per topic, oldest first)."""

    def __init__(self, bus: "Bus", backlog: int) -> None:
        if backlog < 1:
            raise ValueError("a subscriber's backlog must hold at least one topic")
        self._bus = bus
        self.backlog = backlog
        self.topics: set[str] = set()
        self._mailbox: OrderedDict[str, Notification] = OrderedDict()
        self._ready = asyncio.Event()
        self.closed = False
        self.delivered = 0
        self.replaced = 0   # superseded by a newer notification of the same topic before delivery
        self.dropped = 0    # pushed out because ``backlog`` other topics were pending

    def __len__(self) -> int:
        return len(self._mailbox)

    def subscribe(self, topic: str) -> None:
        """Listen to ``topic`` from now on (its retained notification, if any, is filed at once)."""
        if self.closed or topic in self.topics:
            return
        self.topics.add(topic)
        self._bus._attach(self, topic)

    def unsubscribe(self, topic: str) -> None:
        """Stop listening; a pending notification of the topic is withdrawn. The server topic stays."""
        if topic == SERVER_TOPIC or topic not in self.topics:
            return
        self.topics.discard(topic)
        self._bus._detach(self, topic)
        self._mailbox.pop(topic, None)

    def offer(self, note: Notification) -> None:
        """File a notification (never blocks): it replaces a pending one of its topic."""
        if self.closed:
            return
        if note.topic in self._mailbox:
            self.replaced += 1
            del self._mailbox[note.topic]   # the newer goes to the back: it is the newest news
        elif len(self._mailbox) >= self.backlog:
            self._mailbox.popitem(last=False)
            self.dropped += 1
        self._mailbox[note.topic] = note
        self._ready.set()

    def take(self) -> Notification | None:
        """The oldest pending notification, or None (non-blocking)."""
        if not self._mailbox:
            return None
        _, note = self._mailbox.popitem(last=False)
        self.delivered += 1
        return note

    async def wait(self) -> bool:
        """Wait until a notification is pending; False once closed."""
        while not self._mailbox:
            if self.closed:
                return False
            self._ready.clear()
            await self._ready.wait()
        return not self.closed

    async def get(self) -> Notification | None:
        """Wait for the next notification and take it; None once closed."""
        return self.take() if await self.wait() else None

    def close(self) -> None:
        """The connection ended: leave every topic and drop what is pending."""
        if self.closed:
            return
        self.closed = True
        for topic in list(self.topics):
            self._bus._detach(self, topic)
        self.topics.clear()
        self._mailbox.clear()
        self._ready.set()


class Bus:
    """Topics -> subscribers; :meth:`publish` files a notification into each subscriber's mailbox."""

    def __init__(self, backlog: int = DEFAULT_BACKLOG, max_retained: int = MAX_RETAINED) -> None:
        self.backlog = backlog
        self.max_retained = max_retained
        self._subscribers: dict[str, set[Subscriber]] = {}
        self._retained: OrderedDict[str, Notification] = OrderedDict()
        self._seq = itertools.count(1)

    def subscriber(self, backlog: int | None = None) -> Subscriber:
        """A new subscriber, already on :data:`SERVER_TOPIC`."""
        sub = Subscriber(self, self.backlog if backlog is None else backlog)
        sub.subscribe(SERVER_TOPIC)
        return sub

    def publish(self, topic: str, method: str, params: dict[str, Any], *, retain: bool = False) -> int:
        """Send ``method(params)`` to the topic's subscribers; returns how many it reached.

        ``retain`` keeps it as the topic's last notification for later subscribers (a later
        retained publication replaces it; :meth:`forget` drops it).
        """
        note = Notification(topic, method, dict(params), next(self._seq))
        if retain:
            self._retained.pop(topic, None)
            self._retained[topic] = note
            while len(self._retained) > self.max_retained:
                self._retained.popitem(last=False)
        subs = self._subscribers.get(topic, ())
        for sub in list(subs):
            sub.offer(note)
        return len(subs)

    def forget(self, topic: str) -> None:
        """Drop a topic's retained notification (the job it described was deleted)."""
        self._retained.pop(topic, None)

    def subscribers(self, topic: str) -> int:
        return len(self._subscribers.get(topic, ()))

    @property
    def topics(self) -> list[str]:
        """Topics with a subscriber or a retained notification."""
        return sorted(set(self._subscribers) | set(self._retained))

    # -- subscriber bookkeeping ------------------------------------------------------
    def _attach(self, sub: Subscriber, topic: str) -> None:
        self._subscribers.setdefault(topic, set()).add(sub)
        retained = self._retained.get(topic)
        if retained is not None:
            sub.offer(retained)

    def _detach(self, sub: Subscriber, topic: str) -> None:
        subs = self._subscribers.get(topic)
        if subs is not None:
            subs.discard(sub)
            if not subs:
                del self._subscribers[topic]


__all__ = ["Bus", "DEFAULT_BACKLOG", "Notification", "SERVER_TOPIC", "Subscriber"]
