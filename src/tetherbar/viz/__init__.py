"""Figures of simulation results (matplotlib). Drawing only: nothing here simulates.

Importing :mod:`tetherbar` does not import this package (nor matplotlib); import it explicitly,
``from tetherbar.viz import fig4``. Every figure is written by :func:`save_figure` (PNG, PDF,
SVG) in the house style of :mod:`tetherbar.viz.style`. No module here imports pyplot: a drawing
function called without ``ax`` draws on a new :class:`~matplotlib.figure.Figure`.
"""

from .figures import *  # noqa: F403 - the panels are this package's public names
from .figures import __all__ as _panels
from .style import save_figure

__all__ = [*_panels, "save_figure"]
