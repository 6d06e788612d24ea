"""cellshape: spring-boundary polygon cells on a morphoelastic substrate.

A simulator of cell-shape evolution during migration and microchannel transit, after
Peng, Vermolen & Weihs (2021), thesis chapter 7.  Units: micrometre, minute, kilogram.
"""
import logging

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())
