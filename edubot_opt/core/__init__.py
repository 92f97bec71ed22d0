"""Bottom layer: what every other layer uses and that knows nothing of models.

:mod:`~edubot_opt.core.errors` (the ``ValueError`` subclasses of the API),
:mod:`~edubot_opt.core.options` (range and choice checks for option
dataclasses), :mod:`~edubot_opt.core.files` (atomic writes),
:mod:`~edubot_opt.core.jsonio` (the one JSON encoding of results) and
:mod:`~edubot_opt.core.cache` (the function cache each owner keeps).
"""
