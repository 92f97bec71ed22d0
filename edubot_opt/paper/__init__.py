"""Reproduction of the EduBot roll paper: experiments, claims and figures.

:mod:`~edubot_opt.paper.analysis` (gaits, perturbations, stiffness sweeps and
the claims table) and :mod:`~edubot_opt.paper.figures` (every figure and
``summary.md``); Table 1 of the paper ships in ``data/``. This layer may use
the EduBot model; the layers below it may not.
"""
