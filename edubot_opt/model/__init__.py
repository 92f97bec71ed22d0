"""Hybrid-system description: what a model is, independent of how it is solved.

:mod:`~edubot_opt.model.hybrid` (states, parameters, modes, guarded
transitions with resets, terminal conditions, Poincaré section, symmetry),
:mod:`~edubot_opt.model.presets` (named parameter sets with provenance) and
:mod:`~edubot_opt.model.registry` (how a model is rebuilt from its record and
what the command line needs of it). Models themselves live in
``edubot_opt_problems``.
"""
