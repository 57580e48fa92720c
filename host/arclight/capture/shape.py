"""A luminaire's emitting shape, read from `hardware/luminaire.json` (the one source shared with the firmware docs).

Coordinates (a, b) are in the luminaire frame in units of the radius R: +a towards the mark M (strip N), +b
= n x u (strip E). `radiance(a, b)` gives, per LED channel, the relative radiance a camera sees there when the
channel is fully lit: the diffused BODY disc (1 inside the rim), each strip (strip_gain - 1 on top of the body
along its radius), and the diffuser's glow just outside the rim (carried by the BODY channel).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from arclight.paths import repo_root


class ShapeError(ValueError):
    """hardware/luminaire.json is missing or malformed; the message names the field."""


@dataclass(frozen=True)
class Strip:
    """One radial LED strip: channel, unit direction (a, b) and radial extent (units of R)."""

    channel: int
    name: str
    direction: tuple[float, float]
    r0: float
    r1: float


@dataclass(frozen=True)
class LuminaireShape:
    """The emitting geometry of one luminaire layout: a body disc, radial strips, and the diffuser glow."""

    code: int
    name: str
    n_channels: int
    strips: tuple[Strip, ...]
    strip_width: float  # units of R
    strip_gain: float  # a lit strip is this many times brighter than the body behind it
    glow: float = 0.02  # diffuser glow just outside the rim, relative to the body
    glow_width: float = 0.08  # its e-folding width (units of R)

    @property
    def extent(self) -> float:
        """Radius (units of R) outside which nothing is emitted to speak of."""
        return 1.0 + (6 * self.glow_width if self.glow > 0 else 0.0)

    def glow_radiance(self, r: np.ndarray) -> np.ndarray:
        """The diffuser's glow outside the rim at radius r (units of R), relative to the body."""
        return np.where(r <= 1.0, 0.0, self.glow * np.exp(-(np.maximum(r, 1.0) - 1.0) / self.glow_width))

    def strip(self, name: str) -> Strip:
        """The strip called `name` (N, E, S, W)."""
        for s in self.strips:
            if s.name == name:
                return s
        raise KeyError(name)

    def radiance(self, a: np.ndarray, b: np.ndarray, glow: bool = True) -> np.ndarray:
        """(n_channels, *a.shape) relative radiance at luminaire-frame points (a, b) (units of R); `glow=False`
        leaves out the diffuser glow (smooth: the renderer adds it at pixel resolution, see `glow_radiance`)."""
        a = np.asarray(a, dtype=np.float32)
        b = np.asarray(b, dtype=np.float32)
        out = np.zeros((self.n_channels, *a.shape), dtype=np.float32)
        r = np.sqrt(a * a + b * b)
        inside = r <= 1.0
        out[0] = inside
        if glow and self.glow > 0:
            out[0] += self.glow_radiance(r)
        half = self.strip_width / 2
        for s in self.strips:
            along = a * s.direction[0] + b * s.direction[1]
            across = np.abs(-a * s.direction[1] + b * s.direction[0])
            on = (along >= s.r0) & (along <= s.r1) & (across <= half) & inside
            out[s.channel] += on * (self.strip_gain - 1.0)
        return out


def plain_disc(glow: float = 0.05, glow_width: float = 0.15) -> LuminaireShape:
    """A plain diffuser disc with one channel (a Luxapose-style lamp)."""
    return LuminaireShape(0, "disc", 1, (), 0.0, 1.0, glow, glow_width)


def _num(v: object, where: str) -> float:
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        raise ShapeError(f"hardware/luminaire.json: {where}: expected a number")
    return float(v)


def shape_from_layout(layout: dict) -> LuminaireShape:
    """One `layouts[]` entry of hardware/luminaire.json -> LuminaireShape."""
    try:
        channels = layout["channels"]
        strips = []
        for ch in channels:
            if ch.get("kind") != "strip":
                continue
            d = np.asarray(ch["direction"], dtype=float)
            d = d / np.linalg.norm(d)
            along = [float(np.dot(p, d)) for p in ch["leds"]]
            pitch = (max(along) - min(along)) / max(len(along) - 1, 1)
            strips.append(Strip(int(ch["channel"]), str(ch["name"]), (float(d[0]), float(d[1])),
                                max(min(along) - pitch / 2, 0.0), min(max(along) + pitch / 2, 1.0)))
        return LuminaireShape(int(layout["code"]), str(layout["name"]), len(channels), tuple(strips),
                              _num(layout["strip_width"], "strip_width"), _num(layout["strip_gain"], "strip_gain"))
    except (KeyError, TypeError, ValueError) as e:
        raise ShapeError(f"hardware/luminaire.json: layout malformed ({e}); see protocol/SPEC.md §5.1") from None


@lru_cache(maxsize=4)
def load_shape(code: int = 1, path: Path | None = None) -> LuminaireShape:
    """The layout with `code` from hardware/luminaire.json."""
    p = path or repo_root() / "hardware" / "luminaire.json"
    try:
        data = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ShapeError(f"{p}: cannot read the luminaire layouts ({e})") from None
    for layout in data.get("layouts", []):
        if layout.get("code") == code:
            return shape_from_layout(layout)
    raise ShapeError(f"{p}: no layout with code {code}")
