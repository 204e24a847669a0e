"""clearance-hbm: harmonic balance for torsional systems with clearances (application layer)."""

__version__ = "0.1.0"
