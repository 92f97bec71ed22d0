"""Startup: a command imports its own command module, not the others."""

from __future__ import annotations

import json
import subprocess
import sys

from edubot_opt.cli.main import COMMAND_MODULES, build_parser

PROBE = """
import json, sys
from edubot_opt.cli.main import build_parser
build_parser(sys.argv[1])
print(json.dumps(sorted(m for m in sys.modules if m.startswith("edubot_opt.cli."))))
"""


def test_a_command_imports_only_its_own_command_module():
    out = subprocess.run([sys.executable, "-c", PROBE, "fixed-point"], capture_output=True,
                         text=True, timeout=120, check=True)
    loaded = set(json.loads(out.stdout))
    assert "edubot_opt.cli.fixed_point" in loaded
    # fixed-point reuses the simulate command's helpers; no other command is loaded
    others = set(COMMAND_MODULES.values()) - {"edubot_opt.cli.fixed_point",
                                              "edubot_opt.cli.simulate"}
    assert loaded.isdisjoint(others), loaded & others


def test_the_full_parser_has_every_command():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert list(sub.choices) == list(COMMAND_MODULES)
    one = next(a for a in build_parser("sweep")._actions if a.dest == "command")
    assert list(one.choices) == ["sweep"]
