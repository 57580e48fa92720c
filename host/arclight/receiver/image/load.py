"""Stage 1, load: an image file -> a linear grey image in DN, with what the file says about itself.

PNG or JPEG (also TIFF, BMP), 8- or 16-bit, grey or colour (colour -> luminance), EXIF orientation applied.
sRGB-encoded files (8-bit phone JPEGs) are linearised when the camera's sensor says `transfer: srgb`.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from arclight.paths import special_file_problem

IMAGE_MAGIC = (b"\x89PNG", b"\xff\xd8\xff", b"II*\x00", b"MM\x00*", b"BM")  # PNG, JPEG, TIFF (LE, BE), BMP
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


def _check_header(path: Path) -> None:
    try:
        with path.open("rb") as f:
            head = f.read(16)
    except OSError as e:
        raise ImageError(f"{path}: cannot read: {e.strerror}") from None
    if not head:
        raise ImageError(f"{path}: empty file; give a PNG or JPEG capture")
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
        img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE | cv2.IMREAD_ANYDEPTH)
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
    return LoadedImage(str(p), img, depth, 1)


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
