"""The package's version, stated once (pyproject reads it: ``[tool.setuptools.dynamic]``).

A module of its own so that modules inside the package can name the version without
importing the package namespace (`cellshape/__init__`), which sits above them all.
"""
__version__ = "0.1.0"
