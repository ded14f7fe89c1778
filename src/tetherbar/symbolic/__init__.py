"""The formula layer: every formula of the model, written once on CasADi symbols.

- :mod:`~tetherbar.symbolic.geometry`: cross and dot products, projection, normalisation,
  skew matrices, saturation (theory §1);
- :mod:`~tetherbar.symbolic.dynamics`: tensions, vector fields, the constraint residual and
  projection, the rigid-vehicle field (theory §2, §9.1);
- :mod:`~tetherbar.symbolic.cascade`: ``g3``, its inverse, the input map, ``X3`` (theory §3);
- :mod:`~tetherbar.symbolic.backend`: evaluating formulas on arrays, :class:`FastFunction`,
  compiled C and its on-disk cache.

Public inside the package: the controller, the simulators and the cross-checks build their
graphs from these functions. The NumPy front ends are :mod:`tetherbar.model` and
:mod:`tetherbar.transforms`.
"""

from . import backend, cascade, dynamics, geometry

__all__ = ["backend", "cascade", "dynamics", "geometry"]
