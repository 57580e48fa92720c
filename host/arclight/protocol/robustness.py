"""Measured false-accept rates (SPEC §2.4): random chip streams and corrupted frames through the decoder.

Vectorised with numpy so that millions of streams run in seconds; every stream that survives the cheap
delimiter and Manchester screens goes through the real `decode_chips`, so the counts are the decoder's own.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from arclight.protocol.decoder import decode_chips
from arclight.protocol.frames import PRE, SFD_B, SFD_L
from arclight.protocol.manchester import encode_bytes

_WEIGHTS = (1 << np.arange(7, -1, -1)).astype(np.uint8)
_CODE_B = int(np.dot(SFD_B, _WEIGHTS))
_CODE_L = int(np.dot(SFD_L, _WEIGHTS))


@dataclass(frozen=True)
class RandomStreamResult:
    """Counts from `random_streams`."""

    streams: int
    chips_per_stream: int
    delimiters: int
    manchester_survivors: int
    accepted_frames: int

    def as_dict(self) -> dict[str, int]:
        """Plain dict for JSON."""
        return asdict(self)


def _screen(chips: np.ndarray) -> tuple[int, list[tuple[int, int]]]:
    """Delimiter count and (stream, position) of delimiters whose next 16 chips are valid Manchester."""
    windows = np.lib.stride_tricks.sliding_window_view(chips, 8, axis=1)
    codes = windows @ _WEIGHTS
    rows, cols = np.nonzero((codes == _CODE_B) | (codes == _CODE_L))
    survivors = []
    length = chips.shape[1]
    for r, c in zip(rows.tolist(), cols.tolist(), strict=True):
        body = chips[r, c + 8 : c + 24]
        if c + 24 <= length and np.all(body[0::2] != body[1::2]):
            survivors.append((r, c))
    return len(rows), survivors


def random_streams(n_streams: int, length: int, seed: int = 1, batch: int = 50_000) -> RandomStreamResult:
    """Decode `n_streams` uniformly random chip streams of `length` chips; count accepted frames."""
    rng = np.random.default_rng(seed)
    delimiters = survivors = accepted = 0
    done = 0
    while done < n_streams:
        n = min(batch, n_streams - done)
        chips = rng.integers(0, 2, size=(n, length), dtype=np.uint8)
        found, keep = _screen(chips)
        delimiters += found
        survivors += len(keep)
        for r in sorted({r for r, _ in keep}):
            accepted += len(decode_chips(chips[r].tolist()))
        done += n
    return RandomStreamResult(n_streams, length, delimiters, survivors, accepted)


def corrupted_frames(frame_chips: list[int], n_trials: int, flip_probability: float,
                     seed: int = 2) -> dict[str, int]:
    """Flip chips of a valid frame at random: count exact decodes and wrong frames (must be 0)."""
    rng = np.random.default_rng(seed)
    reference = decode_chips(frame_chips)
    truth = {(f.frame_type, f.payload) for f in reference}
    base = np.array(frame_chips, dtype=np.uint8)
    exact = wrong = 0
    for _ in range(n_trials):
        flips = rng.random(base.size) < flip_probability
        got = decode_chips((base ^ flips).tolist())
        exact += any((f.frame_type, f.payload) in truth for f in got)
        wrong += sum((f.frame_type, f.payload) not in truth for f in got)
    return {"trials": n_trials, "flip_probability": flip_probability, "decoded": exact, "wrong": wrong}


def random_bodies(n_trials: int, long: bool, n_bytes: int, seed: int = 3) -> dict[str, int]:
    """Random bytes, Manchester-coded, behind a real delimiter (PRE + SFD_B or SFD_L): every trial passes the
    delimiter and Manchester checks, so only the frame checks (CRC8, version, ID and LEN rules) can refuse
    it. A short beacon is then accepted with probability ~2^-8 (a random CRC byte matches)."""
    rng = np.random.default_rng(seed)
    head = list(PRE) + list(SFD_L if long else SFD_B)
    tail = list(PRE) * 2
    accepted = 0
    for _ in range(n_trials):
        body = rng.integers(0, 256, n_bytes).tolist()
        accepted += len(decode_chips(head + encode_bytes(body) + tail))
    return {"trials": n_trials, "bytes": n_bytes, "long": long, "accepted": accepted}
