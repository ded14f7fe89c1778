"""Slack cables of the MuJoCo model: when a cable was shorter than its length, and by how much.

The slack variant (:func:`tetherbar.crosscheck.model_xml`) simulates a cable that goes slack;
:class:`SlackMonitor` watches the attachment-to-vehicle distances at every step and records
the intervals over which a cable was shorter than ``l_i - tol`` (:class:`SlackInterval`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["SLACK_TOLERANCE", "SlackInterval", "SlackMonitor", "slack_time"]

#: A cable shorter than ``l_i`` by more than this (m) counts as slack.
SLACK_TOLERANCE = 1e-6


@dataclass(frozen=True)
class SlackInterval:
    """A time interval over which a cable was slack (shorter than ``l_i - tol``)."""

    cable: int
    t_start: float
    t_end: float | None  # None: still slack at the end of the run
    min_length: float

    @property
    def duration(self) -> float | None:
        return None if self.t_end is None else self.t_end - self.t_start


class SlackMonitor:
    """Cable-length watch of the slack variant: intervals below ``l_i - tol``, the stretch.

    Parameters
    ----------
    lengths : tuple of 2 floats
        The cables' lengths ``l1, l2``, m.
    tol : float
        A cable shorter than ``l_i - tol`` is slack, m.
    """

    def __init__(self, lengths: tuple[float, float], tol: float) -> None:
        self.lengths = lengths
        self.tol = tol
        self.open: list[tuple[float, float] | None] = [None, None]  # (t_start, min_length)
        self.intervals: list[SlackInterval] = []
        self.max_stretch = [-math.inf, -math.inf]
        self.min_length = [math.inf, math.inf]

    def update(self, t: float, lengths: NDArray[np.float64]) -> bool:
        """Record the lengths at ``t``; True when a cable has just gone slack."""
        new = False
        for i in range(2):
            length = float(lengths[i])
            self.max_stretch[i] = max(self.max_stretch[i], length - self.lengths[i])
            self.min_length[i] = min(self.min_length[i], length)
            slack = length < self.lengths[i] - self.tol
            current = self.open[i]
            if slack and current is None:
                self.open[i] = (t, length)
                new = True
            elif slack and current is not None:
                self.open[i] = (current[0], min(current[1], length))
            elif not slack and current is not None:
                self.intervals.append(SlackInterval(i + 1, current[0], t, current[1]))
                self.open[i] = None
        return new

    def finish(self) -> list[SlackInterval]:
        """Every interval, by start time; one still open ends with ``t_end = None``."""
        for i in range(2):
            current = self.open[i]
            if current is not None:
                self.intervals.append(SlackInterval(i + 1, current[0], None, current[1]))
                self.open[i] = None
        return sorted(self.intervals, key=lambda s: s.t_start)


def slack_time(intervals: list[SlackInterval], t_end: float) -> tuple[float, float]:
    """Total time each cable was slack, s (an interval still open counted up to ``t_end``)."""
    total = [0.0, 0.0]
    for s in intervals:
        total[s.cable - 1] += (s.t_end if s.t_end is not None else t_end) - s.t_start
    return total[0], total[1]
