"""Plots of gaits, branches and sweep maps (matplotlib, imported on use).

:mod:`~edubot_opt.viz.gait`, :mod:`~edubot_opt.viz.branch` (bifurcation
diagrams, spectral radius, maximum roll) and :mod:`~edubot_opt.viz.sweep`
(existence and stability maps). Names and units come from the model.
"""
