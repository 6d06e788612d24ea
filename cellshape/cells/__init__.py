"""Layer 3, cells and their motion: the cell state and node step of Eq 7.12 (`cell`),
the active rate a_j (`motility`) and the compiled membrane step (`step`).
"""
