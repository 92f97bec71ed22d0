"""Simulation: event-driven integration of a hybrid system and its return maps.

:mod:`~edubot_opt.sim.simulate` (adaptive ``solve_ivp`` per mode, guards as
events), :mod:`~edubot_opt.sim.returnmap` (Poincaré maps on the section),
:mod:`~edubot_opt.sim.batch` (many return maps in one CasADi call),
:mod:`~edubot_opt.sim.tableau` (the Runge-Kutta tableaux shared with the
shooting flows) and :mod:`~edubot_opt.sim.fast` (fast numeric evaluation).
"""
