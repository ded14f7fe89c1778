"""The domain's margins: one table, read by every engine and by the C export.

A run leaves the model's domain when a margin reaches its threshold (at or below it). The
first two rows are the plant's (the tensions, which need the plant's parameters); the other
six are the controller's, in the order its ``vehicle`` function returns them (and the C
wrapper's ``margins[6]``): ``n_i . r_i`` (the throttle law), ``|T_icl|`` (the desired cable
forces) and ``|ucl_i|`` (the desired vehicle forces).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control.controller import DOMAIN_TOLERANCE
from .result import Status

__all__ = [
    "Margin",
    "MARGINS",
    "MARGIN_NAMES",
    "THRESHOLDS",
    "MARGIN_STATUS",
    "CONTROLLER_MARGINS",
    "DOMAIN_TOLERANCE",
]


@dataclass(frozen=True)
class Margin:
    """One edge of the domain.

    Attributes
    ----------
    name : str
        The margin's name in messages and result files (``"n1_dot_r1"``).
    threshold : float
        The run leaves the domain when the margin is at or below this value.
    status : Status
        How a run that reaches this edge ends.
    message : str
        What happened, for the run's message.
    unit : str
        Unit of the margin (``"N"`` or ``"-"``).
    c_flag : str or None
        The C wrapper's return-code flag for this edge (``None``: not checked there); its
        bit is ``1 << k`` for the ``k``-th row of :data:`CONTROLLER_MARGINS`.
    c_text : str
        The flag's comment in the C header.
    """

    name: str
    threshold: float
    status: Status
    message: str
    unit: str
    c_flag: str | None = None
    c_text: str = ""

    @property
    def advice(self) -> str:
        """What to try after a run that reached this edge."""
        return self.status.advice


#: The table: every margin, in the order the engines' monitors return them.
MARGINS: tuple[Margin, ...] = (
    Margin("T1", 0.0, Status.CABLE_SLACK, "cable 1 went slack (tension T1 reached 0 N)", "N"),
    Margin("T2", 0.0, Status.CABLE_SLACK, "cable 2 went slack (tension T2 reached 0 N)", "N"),
    Margin("n1_dot_r1", 0.0, Status.THROTTLE_UNDEFINED,
           "n1 . r1 reached 0: the throttle law of vehicle 1 is undefined", "-", "THROTTLE_1",
           "n1 . r1 <= 0"),
    Margin("n2_dot_r2", 0.0, Status.THROTTLE_UNDEFINED,
           "n2 . r2 reached 0: the throttle law of vehicle 2 is undefined", "-", "THROTTLE_2",
           "n2 . r2 <= 0"),
    Margin("T1cl_norm", DOMAIN_TOLERANCE, Status.ILL_POSED,
           "the desired force of cable 1 vanished", "N", "CABLE_FORCE_1", "|T1cl| vanished"),
    Margin("T2cl_norm", DOMAIN_TOLERANCE, Status.ILL_POSED,
           "the desired force of cable 2 vanished", "N", "CABLE_FORCE_2", "|T2cl| vanished"),
    Margin("ucl1_norm", DOMAIN_TOLERANCE, Status.ILL_POSED,
           "the desired force of vehicle 1 vanished", "N", "VEHICLE_FORCE_1", "|ucl1| vanished"),
    Margin("ucl2_norm", DOMAIN_TOLERANCE, Status.ILL_POSED,
           "the desired force of vehicle 2 vanished", "N", "VEHICLE_FORCE_2", "|ucl2| vanished"),
)  # fmt: skip

#: The margins' names, in the table's order.
MARGIN_NAMES: tuple[str, ...] = tuple(m.name for m in MARGINS)
#: The margins' thresholds, in the table's order.
THRESHOLDS = np.array([m.threshold for m in MARGINS])
#: The status of each margin's edge, in the table's order.
MARGIN_STATUS: tuple[Status, ...] = tuple(m.status for m in MARGINS)
#: The controller's margins (the rows after the tensions), in the order of its ``vehicle``
#: function's ``margins`` output.
CONTROLLER_MARGINS: tuple[Margin, ...] = MARGINS[2:]
