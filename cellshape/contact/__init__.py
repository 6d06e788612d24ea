"""Layer 4, contact and walls: the Hertz contact law (`law`: E*, compliance, Q), cell-cell
contact and Hertz repulsion (`cellcell`), the walls' Hertz loads (`walls`, compiled pass
`wall_kernels`) and the point forces on the substrate (`forces`).
"""
