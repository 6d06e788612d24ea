"""Layer 6, simulation: the time loop that orchestrates the layers below (`loop`), the
cells' behaviours (`behaviours`) and the per-cell state beside the polygon (`state`).
"""
