"""Layer 10, runs: a scenario driven to its end into a run directory (`runner`; its records
`recorder`, its figures `drawing`), the kernels' warm-up (`warmup`) and the step benchmark (`bench`).
"""
