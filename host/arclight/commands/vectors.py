"""`arclight vectors`: check the protocol test vectors against the reference, or regenerate them."""

from __future__ import annotations

import argparse
from pathlib import Path

from arclight.cli import CliError
from arclight.paths import repo_root


def register(parser: argparse.ArgumentParser) -> None:
    """Add the vectors options."""
    parser.add_argument("--dir", type=Path, default=None, help="vector directory (default protocol/vectors)")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--check", action="store_true", help="compare the files with the reference (default)")
    group.add_argument("--write", action="store_true", help="regenerate the files from the reference")


def run(args: argparse.Namespace) -> int:
    """Check or write the vectors; exit 1 when a check finds differences. A write that fails half-way (a full disk,
    Ctrl-C) leaves every vector file either old or new, never partial (`vectors.write`)."""
    from arclight.protocol import vectors

    directory = args.dir or repo_root() / "protocol" / "vectors"
    if args.write:
        try:
            paths = vectors.write(directory)
        except OSError as exc:
            raise CliError(f"cannot write the vectors into {directory}: {exc.strerror or exc}; give a writable "
                           "--dir") from None
        for path in paths:
            print(f"wrote {path}")
        return 0
    if not directory.is_dir():
        raise CliError(f"no vector directory {directory} (pass --dir, or --write to create it)")
    problems, failed, extra = vectors.check_cases(directory)
    total = sum(len(content["cases"]) for content in vectors.generate().values())
    for problem in problems:
        print(problem)
    print(f"{total - failed} passed, {failed} failed" + (f", {extra} not in the reference" if extra else ""))
    return 1 if problems else 0
