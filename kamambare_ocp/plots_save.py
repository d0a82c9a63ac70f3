"""Saving a figure as PNG with its layout computed once.

``Figure.savefig`` of a figure with a layout engine (constrained layout) draws the whole figure
once without rendering, only to run the layout, then again to render it.
:func:`save_png` runs the layout itself, at the dpi of the file, and saves the figure without
the engine: the same pixels (tests/test_figures.py) for one drawing instead of two
(docs/performance.md, "The trot cycle on forked workers").
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure


def save_png(fig: Figure, path: str | Path, dpi: float = 110) -> Path:
    """Write ``fig`` to ``path`` as ``fig.savefig(path, dpi=dpi)`` would; returns ``path``.

    The figure keeps its layout, and no longer has a layout engine, afterwards.
    """
    engine = fig.get_layout_engine()
    if engine is not None and fig.axes:
        fig.set_dpi(dpi)  # the text is measured at the file's resolution, as savefig does
        try:
            engine.execute(fig)
        except ValueError:  # what Figure.draw does when the layout cannot be made
            pass
        fig.set_layout_engine(None)
    fig.savefig(path, dpi=dpi)
    return Path(path)


__all__ = ["save_png"]
