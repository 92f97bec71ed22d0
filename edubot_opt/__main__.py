"""``python -m edubot_opt``: the ``edubot-opt`` command line."""

from edubot_opt.cli.main import main

raise SystemExit(main())
