"""Layer 4, contact and walls: cell-cell contact and Hertz repulsion (`cellcell`), the
walls' Hertz loads (`walls`) and the point forces on the substrate (`forces`).
"""
