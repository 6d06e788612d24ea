"""Layer 7, observation: transit phases read from a run (`phases`) and the binomial
statistics of Monte Carlo proportions (`stats`).
"""
