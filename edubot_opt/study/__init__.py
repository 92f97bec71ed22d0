"""Studies built from many gait solves: sweeps, vector fields, control, design.

:mod:`~edubot_opt.study.sweep` (parameter grids on local or Dask workers),
:mod:`~edubot_opt.study.vectorfield` (return-map arrows on a slice of the
section), :mod:`~edubot_opt.study.control` (stride-to-stride linearisation and
LQR) and :mod:`~edubot_opt.study.design` (orbit and parameters optimised
together).
"""
