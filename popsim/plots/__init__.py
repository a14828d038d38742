"""Figures for papers: popsim.plots.figures names them all (one module per family: style,
gradient_area, groups, beat, sobol, calibration); popsim.plots.trial draws a trial's."""
