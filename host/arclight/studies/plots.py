"""PNG plots like the papers' (matplotlib, Agg backend; written only to the folder the user names)."""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

import numpy as np


def pyplot():  # noqa: ANN201 - matplotlib.pyplot
    """matplotlib.pyplot on the Agg backend, imported quietly: its first import builds a font cache (through
    fontconfig's `fc-list`, which writes to the process's stderr) and logs when it cannot save it (a full disk):
    neither is the user's business, and a command's error must stay its one line."""
    import matplotlib

    matplotlib.use("Agg")
    logging.getLogger("matplotlib").setLevel(logging.ERROR)
    if "matplotlib.pyplot" in sys.modules:
        return sys.modules["matplotlib.pyplot"]
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            import matplotlib.pyplot as plt
    finally:
        os.dup2(saved, 2)
        os.close(saved)
    return plt



def cdf_plot(results: dict, labels: list[str], grid_cm: np.ndarray, path: Path, title: str) -> None:
    """CDF of E_loc, one curve per label (the style of the V-PA paper's Figs. 8 and 11)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for lab in labels:
        if lab in results and "cdf" in results[lab]:
            ax.plot(grid_cm, results[lab]["cdf"], label=lab)
    ax.axvline(10, color="grey", lw=0.6, ls=":")
    ax.set_xlabel("location error E_loc (cm)")
    ax.set_ylabel("CDF")
    ax.set_xlim(0, grid_cm[-1])
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    save(fig, path)


def sweep_plot(
    results: dict, xs: list, prefix_fmt: str, series: list[str], xlabel: str, path: Path, title: str
) -> None:
    """Mean E_loc (cm) and mean E_pos (%) against a swept parameter (the style of Figs. 9, 10, 12, 13)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for s in series:
        loc, pos = [], []
        for x in xs:
            r = results.get(f"{prefix_fmt.format(x)}:{s}", {})
            loc.append(r.get("mean_cm", np.nan))
            pos.append(r.get("mean_e_pos_pct", np.nan))
        # log axes with a floor: exact zero-noise results (1e-12) would squash the curves
        axes[0].plot(xs, np.maximum(loc, 1e-2), marker="o", label=s)
        axes[1].plot(xs, np.maximum(pos, 1e-3), marker="o", label=s)
    axes[0].set_ylabel("mean E_loc (cm), floor 0.01")
    axes[1].set_ylabel("mean E_pos (%), floor 0.001")
    for ax in axes:
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
        ax.set_yscale("log")
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    save(fig, path)


def bars_plot(groups: list[str], series: dict[str, list[float]], ylabel: str, path: Path, title: str) -> None:
    """Grouped bars (the GOPA Table II cases: published, arclight, the paper's hardware)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    w = 0.8 / max(len(series), 1)
    x = np.arange(len(groups))
    for k, (name, vals) in enumerate(series.items()):
        ax.bar(x + (k - (len(series) - 1) / 2) * w, vals, w, label=name)
    ax.set_xticks(x, groups, fontsize=8)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    save(fig, path)


def save(fig, path) -> None:  # noqa: ANN001 - matplotlib figure, Path
    """Lay the figure out, write it (120 dpi) and close it."""
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    pyplot().close(fig)


def save_shift_figure(fig, axes, ylabels: tuple[str, str], title: str, path) -> None:  # noqa: ANN001 - matplotlib, Path
    """The integrity and audit studies' two panels against a map entry's shift: log x (0 drawn at 0.5 cm), the
    right panel log y; labels, grid, legends and title; saved and closed."""
    axes[0].set_ylabel(ylabels[0])
    axes[1].set_ylabel(ylabels[1])
    axes[1].set_yscale("log")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xlabel("map entry moved by (cm; 0 drawn at 0.5)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    save(fig, path)
