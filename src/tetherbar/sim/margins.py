"""The domain's margins: one table, read by every engine and by the C export.

A run leaves the model's domain when a margin reaches its threshold (at or below it). The
first two rows are the plant's (the tensions, which need the plant's parameters); the next
six are the controller's, in the order its ``vehicle`` function returns them (and the C
wrapper's ``margins[6]``): ``n_i . r_i`` (the throttle law), ``|T_icl|`` (the desired cable
forces) and ``|ucl_i|`` (the desired vehicle forces). The last two are step 5's (theory
§9.6): the heading margins ``|Pi(r_i) c_i|`` of the yaw law, whose desired heading axis
``h_i = nrm(Pi(r_i) c_i)`` is undefined when the thrust axis ``r_i`` is horizontal and along
the commanded heading direction ``c_i``.

A monitor returns a prefix of the table: the point-mass loops the first
:data:`N_POINT_MASS` rows, the rigid vehicles all of them. Every reader takes the thresholds
of as many rows as its margins (``THRESHOLDS[: len(margins)]``). The heading margins are norms
that touch zero rather than cross it where a thrust axis passes through ``c_i``: the rigid plant
also searches the steps for such touches (:mod:`tetherbar.sim.rigid`).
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
    "HEADING_MARGINS",
    "HEADING_TOLERANCE",
    "N_POINT_MASS",
    "DOMAIN_TOLERANCE",
]

#: A heading margin ``|Pi(r_i) c_i|`` (dimensionless: ``c_i`` is a unit vector, the margin is
#: the sine of the angle between ``r_i`` and ``c_i``) at or below this counts as vanished. The
#: bound :meth:`tetherbar.TorqueController.torque_command` refuses to command at
#: (``DOMAIN_TOLERANCE``, used there for every vanishing norm), so that a run stops where the
#: law would raise: above it, ``h_i`` is computed from ``Pi(r_i) c_i`` to a relative error of
#: about ``eps / 1e-9 = 2e-7``, below it ``h_i`` is rounding.
HEADING_TOLERANCE = DOMAIN_TOLERANCE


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
        bit is ``1 << k`` for the ``k``-th row of :data:`CONTROLLER_MARGINS`; the torque
        export's flags of :data:`HEADING_MARGINS` come after its non-finite flags.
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
    Margin("heading1_norm", HEADING_TOLERANCE, Status.ILL_POSED,
           "the desired heading axis of vehicle 1 is undefined: its thrust axis r1 is "
           "horizontal and along the commanded heading direction c1 (Pi(r1) c1 vanished)", "-",
           "HEADING_1", "|Pi(r1) c1| vanished"),
    Margin("heading2_norm", HEADING_TOLERANCE, Status.ILL_POSED,
           "the desired heading axis of vehicle 2 is undefined: its thrust axis r2 is "
           "horizontal and along the commanded heading direction c2 (Pi(r2) c2 vanished)", "-",
           "HEADING_2", "|Pi(r2) c2| vanished"),
)  # fmt: skip

#: Rows monitored by the point-mass loops (the tensions and step 4's margins); the rigid
#: vehicles' monitors return every row.
N_POINT_MASS = 8

#: The margins' names, in the table's order.
MARGIN_NAMES: tuple[str, ...] = tuple(m.name for m in MARGINS)
#: The margins' thresholds, in the table's order.
THRESHOLDS = np.array([m.threshold for m in MARGINS])
#: The status of each margin's edge, in the table's order.
MARGIN_STATUS: tuple[Status, ...] = tuple(m.status for m in MARGINS)
#: Step 4's margins (the rows after the tensions), in the order of its ``vehicle`` function's
#: ``margins`` output (and the C wrapper's ``margins[6]``).
CONTROLLER_MARGINS: tuple[Margin, ...] = MARGINS[2:N_POINT_MASS]
#: Step 5's heading margins ``|Pi(r_i) c_i|``, in the order of the torque law's
#: ``heading_margin`` output (theory §9.6).
HEADING_MARGINS: tuple[Margin, ...] = MARGINS[N_POINT_MASS:]
