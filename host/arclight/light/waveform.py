"""A luminaire's light as port edges on the controller's clock, and the integrals a camera row needs.

A `Waveform` holds edges `(cycle, mask)` (bit k = channel k lit) from any source: the protocol reference
(`arclight.protocol.schedule`), the firmware built natively, or pins recorded on the simulated board. It may
repeat with a period (one schedule cycle), so captures can start at any time.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from arclight.protocol import F_CPU
from arclight.protocol.schedule import chip_period, cycle_chips, vpa_edges
from arclight.protocol.settings import Settings


@dataclass(frozen=True)
class Waveform:
    """Port edges of one luminaire; `period_cycles` > 0 means the edges repeat with that period."""

    cycles: np.ndarray  # int64, strictly increasing, first edge at cycle >= 0
    masks: np.ndarray  # uint8 port value from that edge on
    period_cycles: int = 0
    f_cpu: int = F_CPU
    _sums: dict = field(default_factory=dict, init=False, repr=False, compare=False)  # mask -> (lit, cumulative)

    @classmethod
    def from_edges(cls, edges: Sequence[tuple[int, int]], period_cycles: int = 0, f_cpu: int = F_CPU,
                   origin: int | None = None) -> Waveform:
        """Build from `(cycle, mask)` pairs; `origin` (default: the first edge) becomes cycle 0."""
        if not edges:
            raise ValueError("a waveform needs at least one edge")
        c = np.array([e[0] for e in edges], dtype=np.int64)
        m = np.array([e[1] for e in edges], dtype=np.uint8)
        c -= c[0] if origin is None else origin
        keep = np.concatenate([[True], m[1:] != m[:-1]])
        return cls(c[keep], m[keep], period_cycles, f_cpu)

    def duration_cycles(self) -> int:
        """The span described: the period if periodic, else up to the last edge."""
        return int(self.period_cycles or self.cycles[-1])

    def lit_integral(self, t_cycles: np.ndarray, channel_mask: int) -> np.ndarray:
        """Cycles during which any channel of `channel_mask` was lit, from 0 to each time (periodic aware)."""
        t = np.asarray(t_cycles, dtype=np.float64)
        lit, cum = self._lit_sums(channel_mask)
        if self.period_cycles:
            whole, t = np.divmod(t, self.period_cycles)
            base = whole * cum[-1]
        else:
            base = np.zeros_like(t)
        i = np.clip(np.searchsorted(self.cycles, t, side="right") - 1, 0, len(self.cycles) - 1)
        before = t < self.cycles[0]
        partial = np.where(before, 0.0, lit[i] * (t - self.cycles[i]))
        return base + np.where(before, 0.0, cum[i]) + partial

    def _lit_sums(self, channel_mask: int) -> tuple[np.ndarray, np.ndarray]:
        """Each segment's lit flag and the lit cycles before each edge, for `channel_mask`: computed once per
        mask (a schedule cycle holds ~10^5 edges, and a capture asks for them per luminaire and row block)."""
        if channel_mask not in self._sums:
            lit = ((self.masks & channel_mask) != 0).astype(np.float64)
            ends = np.concatenate([self.cycles[1:], [self.duration_cycles()]]).astype(np.float64)
            self._sums[channel_mask] = lit, np.concatenate([[0.0], np.cumsum(lit * (ends - self.cycles))])
        return self._sums[channel_mask]

    def mean_level(self, t0_s: np.ndarray, t1_s: np.ndarray, channel_mask: int) -> np.ndarray:
        """Mean lit fraction of the channels over [t0, t1] in seconds (a camera row's exposure)."""
        a = np.asarray(t0_s) * self.f_cpu
        b = np.asarray(t1_s) * self.f_cpu
        width = np.maximum(b - a, 1e-9)
        return (self.lit_integral(b, channel_mask) - self.lit_integral(a, channel_mask)) / width


def reference_waveform(s: Settings) -> Waveform:
    """The protocol reference's light for `s`: one schedule cycle (SPEC §3.3), repeating."""
    n = len(cycle_chips(s))
    return Waveform.from_edges(vpa_edges(s, n), period_cycles=n * chip_period(s.rate), origin=0)


def transmission_waveform(s: Settings, duration_s: float = 1.0) -> Waveform:
    """The reference's light from the start of transmission for `duration_s`, repeating after it.

    Longer than one schedule cycle on purpose: the space-time patterns (SPEC §5.2) switch every `period` ms,
    which one cycle of the schedule does not show."""
    cycle = len(cycle_chips(s))
    n = cycle * max(1, int(np.ceil(duration_s * F_CPU / chip_period(s.rate) / cycle)))  # whole cycles
    return Waveform.from_edges(vpa_edges(s, n), period_cycles=n * chip_period(s.rate), origin=0)


def square_wave(freq_hz: float, duty: float = 0.5, channel_mask: int = 0x01, ticks_per_s: int = 10**9) -> Waveform:
    """A lamp blinking at `freq_hz` with the given duty (a Luxapose-style frequency beacon, any frequency)."""
    period = int(round(ticks_per_s / freq_hz))
    on = int(round(duty * period))
    return Waveform.from_edges([(0, channel_mask), (on, 0)], period_cycles=period, f_cpu=ticks_per_s, origin=0)
