"""Layer 11, studies: Monte Carlo, sweeps and sensitivity (`montecarlo`), calibration
(`calibration`) and the substrate's mesh-convergence study (`verification`).
"""
