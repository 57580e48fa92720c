"""Stage 1, load: an image file -> a linear grey image in DN, with what the file says about itself.

PNG or JPEG (also TIFF, BMP), 8- or 16-bit, grey or colour (colour -> luminance), in the order the sensor read it
out: a photo's EXIF orientation is not applied (a phone held upright tags its landscape rows to be shown turned;
the rolling shutter and the calibration are the sensor's rows).
sRGB-encoded files (8-bit phone JPEGs) are linearised when the camera's sensor says `transfer: srgb`.
A phone photo's EXIF exposure time and capture time are read too (`exif_exposure_and_time`): without a sidecar
they tell a geometry capture from a fringe capture and the poses of a walk apart.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import cv2
import numpy as np

from arclight.paths import special_file_problem

IMAGE_MAGIC = (b"\x89PNG", b"\xff\xd8\xff", b"II*\x00", b"MM\x00*", b"BM")  # PNG, JPEG, TIFF (LE, BE), BMP
HEIF_BRANDS = (b"heic", b"heix", b"hevc", b"hevx", b"heim", b"heis", b"mif1", b"msf1", b"avif")  # ISO BMFF brands
MAX_PIXELS = 250_000_000  # refuse decompression bombs: a 200 MP phone photo fits


class ImageError(ValueError):
    """An image cannot be read or used; the message names the file and the way out."""


@dataclass(frozen=True)
class LoadedImage:
    """A capture's pixels as the receiver uses them (grey DN, as stored: converted per region), and its facts."""

    path: str
    grey: np.ndarray  # (H, W) uint8/uint16 as read (or float32), DN at the file's bit depth; colour -> luminance
    bit_depth: int
    channels: int
    exposure_s: float | None = None  # EXIF ExposureTime, when the file has a usable one
    taken_s: float | None = None  # EXIF DateTimeOriginal with its sub-seconds (POSIX s, the camera's clock)

    @property
    def max_dn(self) -> float:
        """Full scale of the file's samples."""
        return float((1 << self.bit_depth) - 1)


@contextlib.contextmanager
def c_stderr_lines() -> Iterator[list[str]]:
    """Catch what C libraries write straight to the process's stderr (libpng's `libpng error: Read Error`,
    libjpeg's `Premature end of JPEG file`, OpenCV's log) while the block runs; the list holds those lines after
    it, for the caller's one-line message. Python's own sys.stderr is not touched."""
    lines: list[str] = []
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no stderr at all (a daemon's closed fd 2): nothing to keep clean
        yield lines
        return
    try:
        with tempfile.TemporaryFile() as sink:
            os.dup2(sink.fileno(), 2)
            try:
                yield lines
            finally:
                os.dup2(saved, 2)
                sink.seek(0)
                lines += [ln.strip() for ln in sink.read().decode("utf-8", "replace").splitlines() if ln.strip()]
    finally:
        os.close(saved)


def _decoder_reason(lines: list[str]) -> str:
    """The decoder's own words for a failed read (its last line, without OpenCV's log prefix), or ''."""
    if not lines:
        return ""
    return f": {lines[-1].split(' global ', 1)[-1]}"


def is_heif(head: bytes) -> bool:
    """A file's first bytes are a HEIF/HEIC (or AVIF) photo's: an ISO BMFF `ftyp` box of an image brand."""
    return head[4:8] == b"ftyp" and head[8:12] in HEIF_BRANDS


def _check_header(path: Path) -> None:
    try:
        with path.open("rb") as f:
            head = f.read(16)
    except OSError as e:
        raise ImageError(f"{path}: cannot read: {e.strerror}") from None
    if not head:
        raise ImageError(f"{path}: empty file; give a PNG or JPEG capture")
    if is_heif(head):
        raise ImageError(f"{path}: a HEIF/HEIC photo, which OpenCV does not read (and whose decoders turn by "
                         "default the sensor's rows to the display's); set the phone to JPEG ('Most Compatible' on "
                         "an iPhone) for the captures")
    if not head.startswith(IMAGE_MAGIC):
        raise ImageError(f"{path}: not a PNG, JPEG, TIFF or BMP image (first bytes {head[:4].hex()}); "
                         "observations JSON goes to `arclight locate OBS.json`")
    if head.startswith(b"\x89PNG"):
        with path.open("rb") as f:
            ihdr = f.read(24)
        if len(ihdr) == 24:
            w, h = int.from_bytes(ihdr[16:20], "big"), int.from_bytes(ihdr[20:24], "big")
            if w * h > MAX_PIXELS:
                raise ImageError(f"{path}: {w} x {h} px is over the {MAX_PIXELS // 10**6} MP limit")


EXIF_IFD, EXPOSURE_TIME, DATE_TIME_ORIGINAL, SUBSEC_TIME_ORIGINAL = 0x8769, 0x829A, 0x9003, 0x9291
DATE_TIME, SUBSEC_TIME = 0x0132, 0x9290  # IFD0's time (when the photo was last written) and its sub-seconds
MAX_EXPOSURE_S = 60.0  # longer is no capture of this receiver's (and a sign of a misread tag)


def exif_exposure_and_time(path: Path) -> tuple[float | None, float | None]:
    """The exposure (s) and capture time (POSIX s with sub-seconds, the camera's clock taken as UTC: only
    differences count) that a camera wrote into the file's EXIF, each None when absent or unusable. A hint
    beside the pixels (OpenCV's): a file whose EXIF Pillow cannot parse has none."""
    from PIL import Image

    try:
        with warnings.catch_warnings():  # Pillow warns of large images (a 200 MP photo), on stderr
            warnings.simplefilter("ignore")
            with Image.open(path) as im:
                exif = im.getexif()
                sub = exif.get_ifd(EXIF_IFD)
    except Exception:  # noqa: BLE001 - Pillow raises many kinds for a tag it cannot parse; the pixels are OpenCV's
        return None, None
    return _exposure(sub.get(EXPOSURE_TIME)), _taken(sub.get(DATE_TIME_ORIGINAL, exif.get(DATE_TIME)),
                                                     sub.get(SUBSEC_TIME_ORIGINAL, sub.get(SUBSEC_TIME)))


def _exposure(value: object) -> float | None:
    try:
        t = float(value)  # an IFDRational, or a number
    except (TypeError, ValueError, ZeroDivisionError):
        return None
    return t if math.isfinite(t) and 0 < t <= MAX_EXPOSURE_S else None


def _taken(stamp: object, subsec: object) -> float | None:
    """EXIF's 'YYYY:MM:DD HH:MM:SS' and its sub-second digits ('123': 0.123 s) -> POSIX s."""
    try:
        t = datetime.strptime(str(stamp).strip("\x00 "), "%Y:%m:%d %H:%M:%S").replace(tzinfo=timezone.utc)
    except ValueError:
        return None
    digits = str(subsec or "").strip("\x00 ")
    return t.timestamp() + (float(f"0.{digits}") if digits.isdigit() else 0.0)


def load_image(path: str | Path) -> LoadedImage:
    """Read one capture; ImageError names what is wrong (missing, not an image, truncated, too big)."""
    p = Path(path)
    problem = special_file_problem(p, "an image file")
    if problem:  # a pipe would block the read, a device never end it
        raise ImageError(problem)
    if not p.exists():
        raise ImageError(f"{p}: no such file")
    if p.is_dir():
        raise ImageError(f"{p}: is a folder; give image files")
    _check_header(p)
    # luminance straight from the decoder: for a colour JPEG libjpeg skips the chroma (several times faster);
    # the decoder's complaints are caught, not printed: they go into the one line of the error
    with c_stderr_lines() as said:
        img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE | cv2.IMREAD_ANYDEPTH | cv2.IMREAD_IGNORE_ORIENTATION)
    if img is None or img.size == 0:
        raise ImageError(f"{p}: truncated or corrupt image (OpenCV could not decode it{_decoder_reason(said)})")
    if any("premature end" in line.lower() for line in said):  # libjpeg filled the missing rows with grey
        raise ImageError(f"{p}: truncated JPEG (libjpeg: {said[-1]}): its last rows are missing; copy the file "
                         "again from the camera")
    if img.shape[0] * img.shape[1] > MAX_PIXELS:
        raise ImageError(f"{p}: {img.shape[1]} x {img.shape[0]} px is over the {MAX_PIXELS // 10**6} MP limit")
    if img.dtype == np.uint8:
        depth = 8
    elif img.dtype == np.uint16:
        depth = 16
    else:
        raise ImageError(f"{p}: {img.dtype} samples are not supported; save 8- or 16-bit PNG/JPEG")
    return LoadedImage(str(p), img, depth, 1, *exif_exposure_and_time(p))


def srgb_to_linear(grey: np.ndarray, max_dn: float) -> np.ndarray:
    """Undo the sRGB transfer curve (values stay in DN of the same full scale)."""
    x = np.clip(grey / max_dn, 0.0, 1.0)
    lin = np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)
    return (lin * max_dn).astype(np.float32)


def linear_to_srgb(grey: np.ndarray, max_dn: float) -> np.ndarray:
    """The sRGB transfer curve, for renders that imitate phone JPEGs."""
    x = np.clip(grey / max_dn, 0.0, 1.0)
    enc = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    return (enc * max_dn).astype(np.float32)
