"""The ``edubot-opt`` command line: one module per command.

:mod:`~edubot_opt.cli.main` builds the parser and dispatches;
:mod:`~edubot_opt.cli.common` holds the shared options, argument types, exit
codes and JSON output.
"""
