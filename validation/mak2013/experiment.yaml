# Experimental reference for the SNB10 transit: Mak, Reinhart-King & Erickson (2013),
# "Elucidating mechanical transition effects of invading cancer cells with a subnucleus-
# scaled microfluidic serial dimensional modulation device", Lab Chip 13:340-348,
# doi:10.1039/c2lc41117b.  MDA-MB-231 cells; LC 15 um wide, SNB 3.3 um wide, SNB10 = 10 um
# long (device sizes as given in the thesis, section 7.3.5).
#
# The thesis (Figs 7.14-7.16) plots the experimental P(phase 3) and phase durations but does
# not state their values, and the stored public corpora searched for this project hold only
# the paper's abstract.  No value below is filled in without a source we could read: every
# entry is null with the reason, and the report says "missing" instead of comparing with a
# guess.  To add a value, give it with the figure/table it comes from in `source`.
citation: "Mak M, Reinhart-King CA, Erickson D. Lab Chip 2013;13(3):340-348. doi:10.1039/c2lc41117b"
device: {lc_width_um: 15.0, snb_width_um: 3.3, snb_length_um: 10.0}
p_phase3:
  value: null
  error: null
  source: null
  missing: "not stated in the thesis text (Fig 7.14 shows it only as a bar) and not in the available copy of the paper (abstract only)"
phase_durations_min:
  "1": {mean: null, error: null, source: null, missing: "thesis Fig 7.15 plots it; no value stated"}
  "2": {mean: null, error: null, source: null, missing: "thesis Fig 7.15 plots it; no value stated"}
  "3": {mean: null, error: null, source: null, missing: "thesis Fig 7.15 plots it; no value stated"}
  "4": {mean: null, error: null, source: null, missing: "thesis Fig 7.15 plots it; no value stated"}
