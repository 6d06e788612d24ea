"""Layer 2, geometry: polygons (`polygon`; the simple-ring test's kernels in
`intersections`), the cells' equilibrium templates (`shapes`) and the channel's walls as
geometry (`channel`: width profile, wall constraints on a step).
"""
