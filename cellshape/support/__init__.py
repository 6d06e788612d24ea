"""Layer 0, support: the compiled-kernel decorator (`jit`), the geometric tolerances and the
exceptions every layer raises (`errors`).  Imports nothing of cellshape.
"""
