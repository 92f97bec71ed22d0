"""Periodic orbits: the gait boundary-value problem, its solution and stability.

:mod:`~edubot_opt.orbit.transcription` (event schedules, multiple shooting),
:mod:`~edubot_opt.orbit.solve` (IPOPT, admissibility, verification),
:mod:`~edubot_opt.orbit.gaits` (guesses from simulation, :func:`solve_gait`)
and :mod:`~edubot_opt.orbit.floquet` (multipliers from saltation products).
"""
