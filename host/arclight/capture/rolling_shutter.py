"""Rolling-shutter sampling of a luminaire (SPEC §1.3): row i integrates the light over its own exposure.

Row i of a capture starting at `t0` is exposed during `[t0 + i·t_row, t0 + i·t_row + t_exp]`; its value is the
mean lit fraction over that window times the luminaire's brightness in the row's chord, plus Gaussian read
noise and photon (shot) noise, clipped to the sensor's full scale. This is the fringe signal of the rows that a
luminaire spans (the V-PA paper's short-exposure image), the input of the receiver.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arclight.light.waveform import Waveform


@dataclass(frozen=True)
class RollingShutter:
    """Sensor timing and noise: row time and exposure in seconds, levels in digital numbers (DN)."""

    t_row_s: float = 10e-6
    t_exp_s: float = 10e-6
    full_scale_dn: float = 255.0
    black_dn: float = 8.0
    read_noise_dn: float = 2.0
    photons_per_dn: float = 20.0  # shot noise: variance = signal / photons_per_dn

    def row_times(self, t0_s: float, n_rows: int) -> tuple[np.ndarray, np.ndarray]:
        """Start and end of each row's exposure."""
        start = t0_s + self.t_row_s * np.arange(n_rows)
        return start, start + self.t_exp_s

    def capture(self, waveform: Waveform, t0_s: float, n_rows: int, peak_dn: float,
                rng: np.random.Generator, channel_mask: int = 0x01) -> np.ndarray:
        """Row values (DN) of a luminaire spanning `n_rows` rows whose fully lit level is `peak_dn`."""
        start, end = self.row_times(t0_s, n_rows)
        level = waveform.mean_level(start, end, channel_mask) * peak_dn
        shot = rng.normal(0.0, 1.0, n_rows) * np.sqrt(np.maximum(level, 0.0) / self.photons_per_dn)
        read = rng.normal(0.0, self.read_noise_dn, n_rows)
        return np.clip(self.black_dn + level + shot + read, 0.0, self.full_scale_dn)

    def rows_per_chip(self, chip_rate: float) -> float:
        """Rows per chip at `chip_rate` chips/s: about 2 for the threshold decoder, about 1 for the sequence
        detector given the exposure (`receiver.sequence`; a row reaches full level only if t_exp <= t_chip - t_row)."""
        return 1.0 / (chip_rate * self.t_row_s)
