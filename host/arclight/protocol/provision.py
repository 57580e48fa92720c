"""Settings from people's input (key=value pairs, JSON layout entries), validated by the console's own rules."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from arclight.protocol.console import ConsoleError, parse_value
from arclight.protocol.settings import Settings, consistency_error

ORDER_FIRST = ("grid",)  # `code` is checked against the grid, so the grid goes first


def settings_from_pairs(pairs: Mapping[str, object] | Iterable[tuple[str, object]],
                        base: Settings | None = None) -> Settings:
    """Apply key/value pairs as SET would; raises ValueError naming the key and the rule."""
    items = list(pairs.items()) if isinstance(pairs, Mapping) else list(pairs)
    items.sort(key=lambda kv: 0 if kv[0] in ORDER_FIRST else 1)
    s = base or Settings()
    for key, value in items:
        key = str(key).lower()
        if key not in s.keys():
            raise ValueError(f"unknown setting '{key}' (known: {', '.join(s.keys())})")
        try:
            s = s.with_value(key, parse_value(key, str(value), s))
        except ConsoleError as err:
            raise ValueError(f"{key}: {err.message}") from None
    return s


def checked(s: Settings) -> Settings:
    """`s` if SAVE would accept it, else ValueError with SAVE's reason."""
    problem = consistency_error(s)
    if problem:
        raise ValueError(f"inconsistent settings: {problem}")
    return s


def parse_pairs(texts: Iterable[str]) -> list[tuple[str, str]]:
    """`key=value` strings to pairs; raises ValueError for a malformed one."""
    out = []
    for text in texts:
        if "=" not in text:
            raise ValueError(f"'{text}' is not key=value (for example id=17)")
        key, value = text.split("=", 1)
        out.append((key.strip(), value.strip()))
    return out
