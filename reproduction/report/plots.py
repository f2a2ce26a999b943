"""What the report's plots share: how a figure is saved, and the page's lines for a plot (its image
under ``docs/img/reproduction/``, or nothing when it had nothing to draw). Figures come from
:func:`rllib_damarl.analysis.plotting.pyplot` (matplotlib on the Agg backend, imported on first use)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from rllib_damarl.analysis.plotting import pyplot

if TYPE_CHECKING:  # matplotlib itself is imported on first use, by pyplot()
    from matplotlib.figure import Figure


def save(fig: Figure, out: Path) -> Path:
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    pyplot().close(fig)
    return out


def plotted(name: str, plot: Callable[[Path], Path | None], img_dir: Path) -> list[str]:
    """Draws ``plot`` into ``img_dir/<name>.png``; the page's lines that show it (none if it drew nothing)."""
    img_dir.mkdir(parents=True, exist_ok=True)
    if plot(img_dir / f"{name}.png") is None:
        return []
    return ["", f"![{name}](img/reproduction/{name}.png)"]
