"""Layer 9, files and figures: the run directory (`files`, `manifest`, `snapshots`,
`vtk`), reading it back (`rundata`), figures and the animation, progress and interrupts.
"""
