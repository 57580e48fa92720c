"""GOPA landmark colour codes (SPEC §5.4): validity, packing and the number of identifiers (GOPA eq. 15)."""

from __future__ import annotations

from itertools import combinations
from math import comb, factorial

COLOURS = "RGB"
GRID_MIN, GRID_MAX, GRID_LEDS_MAX = 2, 8, 48


def grid_error(m: int, n: int) -> str | None:
    """Why an M x N grid is not allowed, or None."""
    if not (GRID_MIN <= m <= GRID_MAX and GRID_MIN <= n <= GRID_MAX):
        return f"rows and columns must be {GRID_MIN}..{GRID_MAX}"
    if m * n > GRID_LEDS_MAX or (m * n) % 3:
        return f"M*N must be a multiple of 3 and at most {GRID_LEDS_MAX}"
    return None


def code_error(code: str, m: int, n: int) -> str | None:
    """Why `code` is not a valid landmark code for an M x N grid (rules 1-3 of SPEC §5.4), or None."""
    if len(code) != m * n or any(ch not in COLOURS for ch in code):
        return f"needs {m * n} letters R, G, B"
    rows = [code[i * n : (i + 1) * n] for i in range(m)]
    if rows[0] != "R" * n:
        return "row 0 (the header) must be all R"
    if any(code.count(ch) != m * n // 3 for ch in COLOURS):
        return "needs equal numbers of R, G and B"
    if rows[-1] == "R" * n:
        return "the last row must not be all R"
    if m == n:
        west = "".join(r[0] for r in rows)
        east = "".join(r[-1] for r in rows)
        if west == "R" * m or east == "R" * m:
            return "a square grid's side columns must not be all R"
    return None


def pack_code(code: str) -> bytes:
    """16 bytes, 2 bits per LED MSB first (0 R, 1 G, 2 B, 3 unused), as in the EEPROM blob (SPEC §7)."""
    out = bytearray(16)
    for k in range(64):
        value = COLOURS.index(code[k]) if k < len(code) else 3
        out[k // 4] |= value << (6 - 2 * (k % 4))
    return bytes(out)


def unpack_code(data: bytes, leds: int) -> str | None:
    """Inverse of pack_code for `leds` LEDs; None if a used LED holds 3 or an unused one does not."""
    letters = []
    for k in range(64):
        value = (data[k // 4] >> (6 - 2 * (k % 4))) & 3
        if k < leds:
            if value == 3:
                return None
            letters.append(COLOURS[value])
        elif value != 3:
            return None
    return "".join(letters)


def eq15(m: int, n: int) -> int:
    """The GOPA paper's eq. 15 for the number of unique M x N identifiers (valid where its factorials are)."""
    third = m * n // 3
    first = factorial((m - 1) * n) // (factorial((m - 3) * n // 3) * factorial(third) ** 2)
    if m < 6:
        return first
    second = factorial((m - 2) * n) // (factorial((m - 6) * n // 3) * factorial(third) ** 2)
    return first - second


def count_codes(m: int, n: int) -> int:
    """Count valid codes by enumerating colour placements below the header (exact for any allowed grid)."""
    if grid_error(m, n):
        raise ValueError(grid_error(m, n))
    cells = (m - 1) * n
    third = m * n // 3
    reds = third - n
    if reds < 0:
        return 0
    total = 0
    positions = range(cells)
    for red_set in combinations(positions, reds):
        rest = [p for p in positions if p not in set(red_set)]
        if m != n and not _bottom_all_red(red_set, m, n):
            total += comb(len(rest), third)  # greens among the rest; no other rule can fail
            continue
        for green_set in combinations(rest, third):
            greens = set(green_set)
            code = "R" * n + "".join(
                "R" if p in set(red_set) else ("G" if p in greens else "B") for p in positions
            )
            if code_error(code, m, n) is None:
                total += 1
    return total


def _bottom_all_red(red_set: tuple[int, ...], m: int, n: int) -> bool:
    """True if the red cells fill the last row (positions counted below the header)."""
    bottom = set(range((m - 2) * n, (m - 1) * n))
    return bottom <= set(red_set)
