"""Helpers shared by several test modules (not collected: the name starts with ``_``)."""

from __future__ import annotations

import numpy as np

import tetherbar as tb
from tetherbar.rigid import VehicleParams
from tetherbar.state import X, thrust_directions, z_of

#: The paper's exact-mode setup, and the default rigid vehicles sized for it.
SETUP = tb.paper.setup("exact")
VEHICLES = VehicleParams.for_system(SETUP.params)


def heading(t):
    """A heading that varies in time: +-0.3 sin(0.5 t) rad (written so CasADi can differentiate
    it)."""
    return (0.3 * np.sin(0.5 * t), -0.3 * np.sin(0.5 * t) + 0.2)


def perturbed_zbar(params: tb.SystemParams, zbar_star: np.ndarray, rng: np.random.Generator):
    """An admissible state near ``zbar_star``: bar, cable and thrust directions turned, positions
    and rates offset, at random (seeded by ``rng``)."""
    x = tb.transforms.to_cascade(params, z_of(zbar_star))
    n = x[X.n] + 0.3 * rng.normal(size=3)
    n1 = x[X.n1] + 0.3 * rng.normal(size=3)
    n2 = x[X.n2] + 0.3 * rng.normal(size=3)
    r = thrust_directions(zbar_star) + 0.2 * rng.normal(size=(2, 3))
    return tb.transforms.admissible_state(
        params, x[X.p] + 0.5 * rng.normal(size=3), n / np.linalg.norm(n),
        n1 / np.linalg.norm(n1), n2 / np.linalg.norm(n2),
        v=x[X.v] + 0.5 * rng.normal(size=3), omega=x[X.omega] + 0.5 * rng.normal(size=3),
        omega1=x[X.omega1] + 0.5 * rng.normal(size=3),
        omega2=x[X.omega2] + 0.5 * rng.normal(size=3), r=r,
    )  # fmt: skip
