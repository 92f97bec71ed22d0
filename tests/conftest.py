"""Suite-wide settings.

Compiled NLP kernels (:mod:`edubot_opt.core.kernels`) are off unless a test
turns them on with its own cache folder: otherwise every new gait NLP of the
suite would start a background compile into the user's cache, competing for
the cores and making solves switch kernels mid-test. The CLI tests' child
processes inherit the setting.
"""

import os

os.environ.setdefault("EDUBOT_OPT_CACHE", "off")
