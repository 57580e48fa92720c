"""`arclight map export LAYOUT`: the positioning map receivers need (JSON, `arclight.map/1`) and a PNG floor
plan of the site: every luminaire's disc to scale, its ID, its mark M (the direction of its azimuth), rooms."""

from __future__ import annotations

import argparse
from pathlib import Path

from arclight.cli import CliError


def register(parser: argparse.ArgumentParser) -> None:
    """Add `map export` and its options."""
    sub = parser.add_subparsers(dest="map_command", metavar="WHAT")
    export = sub.add_parser("export", help="the map as JSON and a PNG floor plan",
                            description="Write the positioning map (JSON) and a PNG floor plan of a layout.")
    export.add_argument("layout", type=Path, help="site layout (.toml, .json or .csv; see docs/site-layout.md)")
    export.add_argument("--json", type=Path, default=None, metavar="FILE", help="map file (default LAYOUT-map.json)")
    export.add_argument("--png", type=Path, default=None, metavar="FILE",
                        help="floor plan (default LAYOUT-plan.png)")


def floor_plan(layout: object, path: Path) -> None:
    """Draw the plan: discs to scale (enlarged when too small to see), IDs, marks, rooms as shaded boxes."""
    from arclight.studies.plots import pyplot

    plt = pyplot()
    from matplotlib.patches import Circle, Rectangle

    lums = layout.luminaires  # type: ignore[attr-defined]
    xs = [p.settings.gx / 1e3 for p in lums]
    ys = [p.settings.gy / 1e3 for p in lums]
    span = max(max(xs) - min(xs), max(ys) - min(ys), 1.0)
    fig, ax = plt.subplots(figsize=(8, 8 * (max(ys) - min(ys) + 1) / (max(xs) - min(xs) + 1) if span else 8))
    rooms: dict[str, list] = {}
    for p in lums:
        rooms.setdefault(p.room, []).append(p)
    colours = plt.get_cmap("tab10")
    for k, (room, members) in enumerate(sorted(rooms.items())):
        if not room:
            continue
        rx = [m.settings.gx / 1e3 for m in members]
        ry = [m.settings.gy / 1e3 for m in members]
        pad = 0.04 * span + max(m.settings.radius for m in members) / 1e3
        ax.add_patch(Rectangle((min(rx) - pad, min(ry) - pad), max(rx) - min(rx) + 2 * pad,
                               max(ry) - min(ry) + 2 * pad, color=colours(k % 10), alpha=0.12, zorder=0))
        ax.text(min(rx) - pad, max(ry) + pad, f" {room}", va="bottom", fontsize=9, color=colours(k % 10))
    for p in lums:
        s = p.settings
        g = (s.gx / 1e3, s.gy / 1e3)
        scale = max(1.0, 0.012 * span / (s.radius / 1e3))  # small luminaires drawn larger, marks kept in direction
        r = s.radius / 1e3 * scale
        ax.add_patch(Circle(g, r, fill=False, lw=1.5, color="0.2"))
        m = (g[0] + (s.mx - s.gx) / 1e3 * scale, g[1] + (s.my - s.gy) / 1e3 * scale)
        ax.plot([g[0], m[0]], [g[1], m[1]], color="tab:red", lw=1.2)
        ax.plot(*m, "o", color="tab:red", ms=3)
        ax.text(g[0], g[1] - r * 1.3, str(s.id), ha="center", va="top", fontsize=8)
    ax.set_aspect("equal")
    ax.margins(0.08)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{Path(layout.source).name}: {len(lums)} luminaires (red: mark M; "  # type: ignore[attr-defined]
                 f"discs enlarged where small)", fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120, format="png")
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    """Check the layout, write the JSON map and the PNG plan."""
    if getattr(args, "map_command", None) != "export":
        raise CliError("say what to do with the map: `arclight map export LAYOUT` (see `arclight map export --help`)")
    from arclight.commands.provision import checked_layout, refuse_layout_as_output, write_atomic, write_json_atomic
    from arclight.layout import layout_map

    layout = checked_layout(args.layout)
    stem = args.layout.with_suffix("")
    json_path = args.json or Path(f"{stem}-map.json")
    png_path = args.png or Path(f"{stem}-plan.png")
    if not png_path.parent.is_dir():
        raise CliError(f"cannot write {png_path}: folder {png_path.parent} does not exist")
    if png_path.suffix.lower() != ".png" or png_path.is_dir():
        raise CliError(f"--png {png_path}: the floor plan is a PNG file: give a file name ending in .png")
    for out in (json_path, png_path):
        refuse_layout_as_output(out, args.layout)
    write_json_atomic(json_path, layout_map(layout.luminaires))
    write_atomic(png_path, lambda tmp: floor_plan(layout, tmp))
    print(f"wrote {json_path} ({len(layout.luminaires)} luminaires) and {png_path}")
    return 0
