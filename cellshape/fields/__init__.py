"""Layer 5, fields: the meshes (`mesh`), points <-> fields (`coupling`), the signal
(`signal`), the morphoelastic substrate (`substrate`) and their factorisations (`cholesky`).
"""
