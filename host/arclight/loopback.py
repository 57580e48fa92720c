"""The end-to-end loopback (`arclight demo`): protocol -> firmware -> light -> camera -> receiver -> positioning.

1. Four luminaires (the S1 room) are provisioned through the firmware's own console: the firmware's portable
   code built natively (`firmware/build/native/tools/native_luminaire`), settings saved to its EEPROM image.
2. Each luminaire then boots from that EEPROM and emits its light: port edges with dimming, one schedule cycle.
3. A camera (the S2 phone camera's intrinsics and 10 us rolling shutter) at a random pose captures the
   fringes of every luminaire it sees, capture after capture at random times, until the receiver has each
   luminaire's ID and whole location record.
4. The luminaire map is built only from the decoded records; the luminaires' outlines, G' and M' (what the
   space-time patterns give) are observed with pixel noise, and the pose is computed with the published V-PA
   and with arclight's estimator, against the truth.
"""

from __future__ import annotations

import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from arclight.camera import Camera
from arclight.camera.presets import S2_CAMERA
from arclight.capture.rolling_shutter import RollingShutter
from arclight.light.waveform import Waveform
from arclight.paths import firmware_build
from arclight.positioning import locate
from arclight.positioning.map import Luminaire, LuminaireMap
from arclight.positioning.observations import LuminaireObservation, Observations
from arclight.protocol.console import parse_reply, set_lines
from arclight.protocol.schedule import chip_period, cycle_chips
from arclight.protocol.settings import Settings
from arclight.receiver.fringes import LuminaireTrack, decode_rows

SITE_CENTRES_MM = ((2000, 2000, 3000), (6000, 2000, 3000), (2000, 4000, 3000), (6000, 4000, 3000))


class LoopbackError(RuntimeError):
    """A stage of the loopback could not run; the message says which and how to fix it."""


def site(radius_mm: int = 150, dim: int = 50) -> list[Settings]:
    """The demo site: S1's four luminaires, IDs 101..104, marks towards world +y."""
    return [Settings(id=101 + k, gx=x, gy=y, gz=z, mx=x, my=y + radius_mm, mz=z, radius=radius_mm, dim=dim,
                     chunk=2, burst=1)
            for k, (x, y, z) in enumerate(SITE_CENTRES_MM)]


@dataclass
class NativeLuminaire:
    """The firmware's portable code as a host process, with an EEPROM image file that persists settings."""

    eeprom: Path
    binary: Path = field(default_factory=lambda: firmware_build() / "native" / "tools" / "native_luminaire")

    def _run(self, stdin: str, *args: str) -> list[str]:
        if not self.binary.exists():
            raise LoopbackError(f"{self.binary} is missing: run `make -C firmware native` (or `make demo`)")
        proc = subprocess.run([str(self.binary), "--eeprom", str(self.eeprom), *args], input=stdin.encode(),
                              capture_output=True, timeout=60, check=False)
        if proc.returncode != 0:
            raise LoopbackError(f"native firmware failed: {proc.stderr.decode(errors='replace').strip()}")
        return proc.stdout.decode("ascii").splitlines()

    def provision(self, settings: Settings) -> list[tuple[str, str]]:
        """SET every setting that differs from the defaults, then SAVE; the (command, reply) transcript."""
        commands = [*set_lines(settings), "SAVE"]
        lines = [line.rstrip("\r") for line in self._run("".join(c + "\n" for c in commands))]
        replies = [line for line in lines if line.startswith(("OK", "ERR"))]
        if len(replies) != len(commands):
            raise LoopbackError(f"expected {len(commands)} replies from the console, got {len(replies)}")
        for command, reply in zip(commands, replies, strict=True):
            if not parse_reply(reply)[0]:
                raise LoopbackError(f"the firmware refused `{command}`: {reply}")
        return list(zip(commands, replies, strict=True))

    def boot_edges(self, n_chips: int) -> tuple[str, list[tuple[int, int]]]:
        """Boot from the EEPROM image; the banner and the port edges of the first `n_chips` chips."""
        lines = [line.rstrip("\r") for line in self._run("", "--edges", str(n_chips))]
        start = lines.index(f"EDGES {n_chips}")
        edges = [(int(a), int(b)) for a, b in (line.split() for line in lines[start + 1 :] if line[0].isdigit())]
        return lines[0], edges


@dataclass
class SimLuminaire:
    """The real firmware ELF on the simulated board: provisioned over its pty, light from recorded pins."""

    eeprom: Path
    board: str = "uno"

    def provision(self, settings: Settings) -> list[tuple[str, str]]:
        """SET every changed setting and SAVE over the serial port, as `arclight provision` does."""
        from arclight.board.simboard import SimBoard, SimBoardError
        from arclight.provisioning import Provisioner, ProvisionError

        try:
            with SimBoard(board=self.board, eeprom=self.eeprom, wait_client=True) as sim:
                port = sim.open_serial(timeout=10.0)
                try:
                    return Provisioner(port).apply(settings)
                finally:
                    port.close()
        except (SimBoardError, ProvisionError) as exc:
            raise LoopbackError(str(exc)) from None

    def boot_edges(self, n_chips: int, settings: Settings) -> tuple[str, list[tuple[int, int]]]:
        """Reset into the saved settings, record the pins; banner and edges of `n_chips` chips from the
        first lit edge (the start of transmission)."""
        from arclight.board.luminaire import transmission
        from arclight.board.simboard import SimBoard, SimBoardError

        period = chip_period(settings.rate)
        try:
            with SimBoard(board=self.board, eeprom=self.eeprom, record=True,
                          cycles=16_000_000 // 10 + (n_chips + 8) * period) as sim:
                sim.wait(timeout=300)
                wave = sim.waveform()
                banner = sim.uart_output().decode("ascii", errors="replace").splitlines()[0].rstrip("\r")
        except SimBoardError as exc:
            raise LoopbackError(str(exc)) from None
        cycles, masks = transmission(wave)
        if cycles.size == 0:
            raise LoopbackError("the simulated board never lit a channel")
        rel = cycles - cycles[0]
        keep = rel < n_chips * period
        return banner, list(zip(rel[keep].tolist(), masks[keep].tolist(), strict=True))


def _rim_px(cam: Camera, lum: Luminaire, R: np.ndarray, t: np.ndarray, n: int) -> np.ndarray:
    angles = 2 * np.pi * np.arange(n) / n
    return cam.project(lum.rim(angles), R, t)


def _in_view(cam: Camera, lum: Luminaire, R: np.ndarray, t: np.ndarray) -> bool:
    P_c = cam.world_to_camera(lum.rim(np.linspace(0, 2 * np.pi, 64)), R, t)
    return bool(np.all(P_c[:, 2] > 0.05) and np.all(cam.inside(cam.project_camera(P_c), 4.0)))


def pick_pose(rng: np.random.Generator, truth: LuminaireMap, cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    """A random S1-style pose (45 degree cap) that sees at least two luminaires whole."""
    from arclight.studies.scenes import random_pose

    for _ in range(10000):
        R, t = random_pose(rng, 45.0)
        if sum(_in_view(cam, lum, R, t) for lum in truth.luminaires.values()) >= 2:
            return R, t
    raise LoopbackError("no pose with two luminaires in view")


@dataclass
class LoopbackResult:
    """Everything the demo prints."""

    sent: list[Settings]
    transcripts: list[list[tuple[str, str]]]
    banners: list[str]
    decoded: dict[str, dict]
    captures: int
    R_true: np.ndarray
    t_true: np.ndarray
    fixes: dict[str, object]


def run_loopback(seed: int = 1, max_captures: int = 600, sigma_px: float = 0.5,
                 shutter: RollingShutter | None = None, firmware: str = "native") -> LoopbackResult:
    """Run the whole chain once; raises LoopbackError when a stage cannot run."""
    rng = np.random.default_rng(seed)
    shutter = shutter or RollingShutter(t_row_s=S2_CAMERA.row_time_s, t_exp_s=10e-6)
    sent = site()
    transcripts, banners, waves = [], [], {}
    with tempfile.TemporaryDirectory(prefix="arclight-demo-") as tmp:
        for s in sent:
            eeprom = Path(tmp) / f"eeprom-{s.id}.bin"
            n = len(cycle_chips(s))  # one cycle of the schedule (SPEC §3.3)
            if firmware == "sim":
                sim = SimLuminaire(eeprom)
                transcripts.append(sim.provision(s))
                banner, edges = sim.boot_edges(n, s)
            else:
                board = NativeLuminaire(eeprom)
                transcripts.append(board.provision(s))
                banner, edges = board.boot_edges(n)
            banners.append(banner)
            waves[s.id] = Waveform.from_edges(edges, period_cycles=n * chip_period(s.rate), origin=0)
    truth = LuminaireMap({str(s.id): Luminaire(str(s.id), np.array([s.gx, s.gy, s.gz]) / 1e3, s.radius / 1e3,
                                               mark_m=np.array([s.mx, s.my, s.mz]) / 1e3) for s in sent})
    cam = S2_CAMERA
    R, t = pick_pose(rng, truth, cam)
    visible = [s for s in sent if _in_view(cam, truth[str(s.id)], R, t)]
    tracks = {s.id: LuminaireTrack() for s in visible}
    rim_v = {s.id: _rim_px(cam, truth[str(s.id)], R, t, 256)[:, 1] for s in visible}  # the pose is fixed
    captures = 0
    while captures < max_captures and any(tr.record is None for tr in tracks.values()):
        t0 = rng.uniform(0.0, 10.0)
        for s in visible:
            v = rim_v[s.id]
            top, rows = int(np.floor(v.min())), int(np.ceil(v.max() - v.min()))
            samples = shutter.capture(waves[s.id], t0 + top * shutter.t_row_s, rows, 200.0, rng)
            tracks[s.id].add(decode_rows(samples, shutter.rows_per_chip(s.rate)))
        captures += 1
    decoded, lums, lobs = {}, {}, []
    for s in visible:
        tr = tracks[s.id]
        rec = tr.record
        decoded[str(s.id)] = {"id": tr.luminaire_id, "record": rec, "captures": tr.captures,
                              "rows": int(np.ptp(rim_v[s.id]))}
        if rec is None or tr.luminaire_id is None:
            continue
        key = str(rec.luminaire_id)
        lums[key] = Luminaire(key, np.array(rec.G_mm) / 1e3, rec.radius_mm / 1e3, mark_m=np.array(rec.M_mm) / 1e3)
        true_lum = truth[str(s.id)]
        contour = _rim_px(cam, true_lum, R, t, 100) + rng.normal(0, sigma_px, (100, 2))
        points = {name: cam.project(P[None], R, t)[0] + rng.normal(0, sigma_px, 2)
                  for name, P in (("G", true_lum.centre_m), ("M", true_lum.mark))}
        lobs.append(LuminaireObservation(str(tr.luminaire_id), contour, points, complete=True))
    fixes: dict[str, object] = {}
    if len(lobs) >= 2:
        obs = Observations(cam, tuple(lobs), pixel_sigma_px=sigma_px)
        decoded_map = LuminaireMap(lums)
        for name in ("vpa", "ml"):
            fixes[name] = locate(name, obs, decoded_map)
    return LoopbackResult(sent, transcripts, banners, decoded, captures, R, t, fixes)
