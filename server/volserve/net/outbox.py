"""One connection's outgoing messages, bounded by bytes (not by count): the gateway's back-pressure point.

The session emits replies and frames without waiting (``Outbox.put``); the gateway's
writer task drains them into the websocket. Without a bound, a client that sends
``render`` and never reads its socket makes this queue grow by its frame rate times its
frame size, forever (issue 12: +3 GiB in 21 s). With one:

* while :attr:`Outbox.nbytes` is at or above ``high_water`` the gateway stops reading that
  connection's requests (:meth:`Outbox.wait_writable`), so it starts no new work for it;
  reading resumes below ``low_water`` (half), so one reply does not flip it on and off;
* the writer drops the connection when nothing drained for ``send_stall_timeout_s``
  (see :func:`volserve.net.gateway.Gateway._pump_out`);
* :meth:`Outbox.close` releases every queued buffer at once, and later puts are dropped.

A single message larger than the bound is still sent whole (it cannot be split), so a
connection's outgoing memory is at most ``high_water`` plus the replies of the requests it
already had running when the bound was reached (``max_pending_requests`` of them).

Like websockets' ``asyncio/messages.py`` (high/low water marks), this module touches no socket.
"""

from __future__ import annotations

import asyncio
import time
from collections import deque

Message = str | bytes


def message_bytes(message: Message) -> int:
    """Bytes a message occupies on the wire. Text is ASCII: ``protocol.dumps`` escapes non-ASCII."""
    return len(message)


class Outbox:
    """A FIFO of outgoing messages that counts the bytes it holds.

    Args:
        high_water: stop reading the connection's requests at or above this many bytes.
        low_water: resume reading below this (default: half of ``high_water``).
    """

    def __init__(self, high_water: int, low_water: int | None = None) -> None:
        self.high_water = high_water
        self.low_water = high_water // 2 if low_water is None else low_water
        self._queue: deque[tuple[Message, int]] = deque()
        self._ready = asyncio.Event()      # a message is waiting
        self._writable = asyncio.Event()   # below the high-water mark (or closed)
        self._writable.set()
        self.nbytes = 0                    # queued, plus the message being sent
        self.closed = False
        #: monotonic time of the last message handed to or finished by the writer
        self.last_progress = time.monotonic()

    def __len__(self) -> int:
        return len(self._queue)

    @property
    def writable(self) -> bool:
        """False while the connection's requests should not be read."""
        return self._writable.is_set()

    def put(self, message: Message) -> None:
        """Queue one message (never blocks). After :meth:`close` the message is dropped."""
        if self.closed:
            return
        n = message_bytes(message)
        self._queue.append((message, n))
        self._add(n)
        self._ready.set()

    async def get(self) -> tuple[Message, int] | None:
        """The next message and its size (None once closed); its bytes count until :meth:`done`."""
        while not self._queue:
            if self.closed:
                return None
            self._ready.clear()
            await self._ready.wait()
        if self.closed:
            return None
        message, n = self._queue.popleft()
        self.last_progress = time.monotonic()
        return message, n

    def done(self, n: int) -> None:
        """A message of ``n`` bytes left the process (the socket accepted it)."""
        self.last_progress = time.monotonic()
        if not self.closed:
            self._add(-n)

    async def wait_writable(self) -> None:
        """Return once below the low-water mark again (or closed)."""
        await self._writable.wait()

    def close(self) -> None:
        """Drop everything queued (the connection is gone); wake any waiter."""
        if self.closed:
            return
        self.closed = True
        self._queue.clear()
        self._add(-self.nbytes)
        self._writable.set()
        self._ready.set()

    def _add(self, n: int) -> None:
        self.nbytes += n
        if self.nbytes >= self.high_water:
            self._writable.clear()
        elif self.nbytes < self.low_water or self.closed:
            self._writable.set()


__all__ = ["Outbox", "message_bytes"]
