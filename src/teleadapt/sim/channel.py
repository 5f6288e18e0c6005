"""The communication channel between master and slave: messages in, delivered messages out.

A :class:`Channel` keeps, per sender, a queue of messages with their delivery times and, per receiver,
the newest message delivered so far (by ``t_sent``; ties go to the later send).  ``receive(t, tag)``
delivers everything due by ``t`` and returns that newest message (held until a newer one arrives), or
None before anything arrived.  A subclass only says when a message sent at ``t`` is delivered
(:meth:`Channel.delivery_time`); returning None drops it.  That is where delay, jitter and loss go.

:class:`IdealChannel`
    delivered at once: what the continuous loop assumes (each side sees the peer's present values).
:class:`OneSampleChannel`
    delivered at the next sample ``t + dt``: the sampled engines' channel, one sample of transport delay
    as between two computers; before the first delivery the receiver holds the message the peer made at
    initialisation (:meth:`Channel.prime`).
"""

from __future__ import annotations

from .signals import PEER, Message

__all__ = ["Channel", "IdealChannel", "OneSampleChannel"]


class Channel:
    """Base channel: a queue of ``(delivery time, order, message)`` per sender; subclasses time delivery."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget every message (a fresh run)."""
        self._queue: dict[str, list[tuple[float, int, Message]]] = {"m": [], "s": []}
        self._held: dict[str, tuple[float, int, Message] | None] = {"m": None, "s": None}
        self._order = 0

    def delivery_time(self, t: float, sender_tag: str) -> float | None:
        """When a message sent at ``t`` [s] by ``sender_tag`` arrives; None: it is lost."""
        raise NotImplementedError

    def prime(self, sender_tag: str, message: Message) -> None:
        """Make ``message`` (the sender's message at initialisation) held by its peer from the start."""
        self._held[PEER[sender_tag]] = (message.t_sent, -1, message)

    def send(self, t: float, sender_tag: str, message: Message) -> None:
        """Hand ``message`` to the channel at ``t`` [s] (the channel keeps it: do not modify it after)."""
        due = self.delivery_time(t, sender_tag)
        if due is not None:
            self._order += 1
            self._queue[sender_tag].append((due, self._order, message))

    def receive(self, t: float, receiver_tag: str) -> Message | None:
        """The newest message from the peer delivered by ``t`` [s]; None if none has arrived yet."""
        queue = self._queue[PEER[receiver_tag]]
        if queue:
            late = t + 1e-9 * max(1.0, abs(t))  # sample times k dt + dt and (k + 1) dt differ by rounding
            held = self._held[receiver_tag]
            keep = []
            for due, order, msg in queue:
                if due <= late:
                    if held is None or (msg.t_sent, order) >= held[:2]:
                        held = (msg.t_sent, order, msg)
                else:
                    keep.append((due, order, msg))
            queue[:] = keep
            self._held[receiver_tag] = held
        held = self._held[receiver_tag]
        return None if held is None else held[2]


class IdealChannel(Channel):
    """Delivered at once (no delay, no loss)."""

    def delivery_time(self, t: float, sender_tag: str) -> float | None:
        return t


class OneSampleChannel(Channel):
    """Delivered at the next sample, ``dt`` [s] after it was sent."""

    def __init__(self, dt: float) -> None:
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        self.dt = float(dt)
        super().__init__()

    def delivery_time(self, t: float, sender_tag: str) -> float | None:
        return t + self.dt
