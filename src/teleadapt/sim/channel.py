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
:class:`NetworkChannel`
    constant or time-varying one-way delay per direction, jitter, Bernoulli or bursty (Gilbert-Elliott)
    loss, seeded and whole samples of the controller period (a scenario's ``[channel]`` section,
    :func:`channel_of`); with everything zero it is the one-sample channel.
"""

from __future__ import annotations

import math

import numpy as np

from ..options import burst_minimum
from .signals import PEER, Message

__all__ = ["CHANNEL_FIELDS", "Channel", "IdealChannel", "NetworkChannel", "OneSampleChannel", "channel_of"]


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


#: Fields of a scenario's ``[channel]`` section and of :class:`NetworkChannel` (see :func:`channel_of`).
CHANNEL_FIELDS = (
    "delay_ms",
    "delay_ms_slave_to_master",
    "variation_ms",
    "variation_period_s",
    "jitter_ms",
    "loss",
    "burst",
    "seed",
)


class NetworkChannel(Channel):
    """Delay, time-varying delay, jitter and loss, per direction, sample-exact at the controller rate ``dt``.

    A message sent at sample ``k`` (``t = k dt``) by side ``tag`` is delivered at sample ``k + d_k`` with

        d_k = max(1, ceil(T_tag(t_k) / dt)),   T_tag(t) = delay + variation sin(2 pi t / period) + U_k jitter

    (``U_k`` uniform in [0, 1), drawn per packet), or lost.  ``d_k >= 1``: a message never reaches the peer
    in the sample it was made (the two controllers step in turn), so zero delay is the
    :class:`OneSampleChannel` exactly, and a delay of a whole number of samples ``T`` hands the receiver
    exactly the message sent ``T`` earlier.  Delays are in seconds here (``delay_ms`` / 1000 in a
    scenario).

    Out-of-order packets (jitter, a falling delay): the receiver keeps the newest message by its send
    time; an older one arriving later never replaces it (the :class:`Channel` policy).  Lost packets: the
    receiver holds the last message it received.

    Loss: ``loss`` is the probability that a packet is lost, independently (Bernoulli), or, with ``burst``
    (the mean length of a run of lost packets), a Gilbert-Elliott chain: a good state that loses nothing
    and a bad state that loses everything, with ``P(bad -> good) = 1 / burst`` and ``P(good -> bad) =
    loss / (burst (1 - loss))``, whose stationary probability of the bad state is ``loss``.  The chain
    starts in that stationary distribution (bad with probability ``loss``), so every packet is lost with
    probability ``loss`` however short the run is against the burst (starting good, a burst far longer
    than the run lost nothing).  ``P(good -> bad) <= 1`` needs ``burst >= loss / (1 - loss)``: the mean
    run of good packets, ``burst (1 - loss) / loss``, cannot be shorter than one packet.

    Randomness (jitter, loss) is drawn from NumPy generators seeded by ``seed`` and the direction, one
    value per sample and purpose, so a schedule does not depend on how long a run is
    (:meth:`schedule` gives it to the compiled engine).
    """

    def __init__(
        self,
        dt: float,
        delay: float = 0.0,
        delay_slave_to_master: float | None = None,
        variation: float = 0.0,
        variation_period: float = 10.0,
        jitter: float = 0.0,
        loss: float = 0.0,
        burst: float | None = None,
        seed: int = 0,
    ) -> None:
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        back = delay if delay_slave_to_master is None else delay_slave_to_master
        for name, v in (("delay", delay), ("delay_slave_to_master", back), ("variation", variation)):
            if not (np.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0 s, got {v!r}")
        if not (np.isfinite(jitter) and jitter >= 0.0):
            raise ValueError(f"jitter must be a finite number >= 0 s, got {jitter!r}")
        if variation > min(delay, back):
            raise ValueError(
                f"variation ({variation:g} s) must not exceed either one-way delay ({delay:g} s, {back:g} s): "
                "a delay cannot be negative"
            )
        if variation > 0.0:
            if not (np.isfinite(variation_period) and variation_period > 0.0):
                raise ValueError(f"variation_period must be > 0 s, got {variation_period!r}")
            rate = 2.0 * math.pi * variation / variation_period
            if not rate < 1.0:
                raise ValueError(
                    f"the delay's rate 2 pi variation / period = {rate:.3g} must be < 1 (a later packet must "
                    "not be sent into the past): lengthen variation_period or lower variation"
                )
        if not (0.0 <= loss < 1.0):
            raise ValueError(f"loss must lie in [0, 1), got {loss!r}")
        if burst is not None:
            least = burst_minimum(loss)
            if not (np.isfinite(burst) and burst >= 1.0):
                raise ValueError(f"burst must be a mean burst length >= 1 packet, got {burst!r}")
            if loss == 0.0:
                raise ValueError(
                    f"burst ({burst:g}) is the mean length of a run of lost packets: it needs loss > 0 "
                    "(the long-run loss rate), or leave burst out"
                )
            if burst < least:
                raise ValueError(
                    f"burst must be >= loss / (1 - loss) = {least:g} packets with loss = {loss:g} (the runs of "
                    f"good packets between bursts, burst (1 - loss) / loss, are at least one long), got {burst:g}"
                )
        self.dt = float(dt)
        self.delay = {"m": float(delay), "s": float(back)}
        self.variation = float(variation)
        self.variation_period = float(variation_period)
        self.jitter = float(jitter)
        self.loss = float(loss)
        self.burst = None if burst is None else float(burst)
        self.seed = int(seed)
        self._offsets: dict[str, np.ndarray] = {"m": np.zeros(0, np.int64), "s": np.zeros(0, np.int64)}
        super().__init__()

    @property
    def max_delay(self) -> float:
        """The largest one-way delay [s] either direction can have (the bound T-bar of docs/delay.md)."""
        return max(self.delay.values()) + self.variation + self.jitter

    def schedule(self, samples: int, sender_tag: str) -> np.ndarray:
        """Delivery offsets [samples] of the messages sent at samples ``0 .. samples - 1`` by ``sender_tag``:
        ``d_k >= 1``, or -1 where the packet is lost."""
        tag_index = 0 if sender_tag == "m" else 1
        seeds = np.random.SeedSequence([self.seed, tag_index]).spawn(3)  # jitter, loss, the chain's start
        t = np.arange(samples) * self.dt
        T = np.full(samples, self.delay[sender_tag])
        if self.variation > 0.0:
            T = T + self.variation * np.sin(2.0 * math.pi * t / self.variation_period)
        if self.jitter > 0.0:
            T = T + self.jitter * np.random.default_rng(seeds[0]).random(samples)
        d = np.maximum(1, np.ceil(T / self.dt - 1e-6)).astype(np.int64)
        if self.loss > 0.0:
            u = np.random.default_rng(seeds[1]).random(samples)
            if self.burst is None:
                lost = u < self.loss
            else:
                p_bg = 1.0 / self.burst
                p_gb = self.loss * p_bg / (1.0 - self.loss)
                lost = np.zeros(samples, bool)
                bad = bool(np.random.default_rng(seeds[2]).random() < self.loss)  # the stationary state
                for k in range(samples):  # the state this packet is sent in, then the transition
                    lost[k] = bad
                    bad = (u[k] >= p_bg) if bad else (u[k] < p_gb)
            d[lost] = -1
        return d

    def delivery_time(self, t: float, sender_tag: str) -> float | None:
        k = int(round(t / self.dt))
        offsets = self._offsets[sender_tag]
        if k >= offsets.size:
            self._offsets[sender_tag] = offsets = self.schedule(max(2 * k + 1, 1024), sender_tag)
        d = int(offsets[k])
        return None if d < 0 else (k + d) * self.dt


def channel_of(spec, dt: float) -> Channel:
    """The channel of a scenario's validated ``[channel]`` section (:class:`~teleadapt.scenarios.schema.
    ChannelSpec`, None: the one-sample channel) at the controller period ``dt`` [s]."""
    if spec is None or spec.ideal:
        return OneSampleChannel(dt)
    return NetworkChannel(
        dt,
        delay=spec.delay_ms / 1000.0,
        delay_slave_to_master=spec.delay_ms_slave_to_master / 1000.0,
        variation=spec.variation_ms / 1000.0,
        variation_period=spec.variation_period_s,
        jitter=spec.jitter_ms / 1000.0,
        loss=spec.loss,
        burst=spec.burst,
        seed=spec.seed,
    )
