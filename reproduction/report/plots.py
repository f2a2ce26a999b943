"""What the report's plots share: how a figure is saved, and the page's lines for a plot (its image
under ``docs/img/reproduction/``, or nothing when it had nothing to draw), drawn once per section. Figures come from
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


class Canvas:
    """Where a section's plots go (``img_dir``), each drawn once: a section is rendered again until its
    families settle, and its plots depend on its trials only, not on the verdicts."""

    def __init__(self, img_dir: Path):
        self.img_dir = img_dir
        self._lines: dict[str, list[str]] = {}

    def plotted(self, name: str, plot: Callable[[Path], Path | None]) -> list[str]:
        """Draws ``plot`` into ``img_dir/<name>.png`` the first time it is asked for; the page's lines
        that show it (none if it drew nothing)."""
        if name not in self._lines:
            self.img_dir.mkdir(parents=True, exist_ok=True)
            drawn = plot(self.img_dir / f"{name}.png") is not None
            self._lines[name] = ["", f"![{name}](img/reproduction/{name}.png)"] if drawn else []
        return self._lines[name]
