"""Scripted studies of the reference paper's figures and tables (see studies/README.md)."""
