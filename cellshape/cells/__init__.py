"""Layer 3, cells and their motion: the cell state and its template (`cell`), the node
step of Eq 7.12 (`spring`), the active rate a_j (`motility`) and the compiled membrane
step (`step`).
"""
