"""Metrics of simulation results: comparison with the authors' run, trajectory tables, and the
taut-cable certificate (:mod:`tetherbar.analysis.certificate`, docs/certificate.md).

Computing only: nothing here simulates or draws. Import the modules explicitly, e.g.
``from tetherbar.analysis.compare import deviation_from_authors``.
"""
