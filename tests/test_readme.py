"""The README's code: every ```python block runs, and the Quick start is what CI runs.

The blocks run in order in one namespace (later blocks use names of earlier
ones, as a reader pasting them into one session would), with ``MPLBACKEND=Agg``
and a temporary working directory for the files they write. A block whose first
line is ``# slow`` runs only under ``-m slow``, where every block runs.
"""

from __future__ import annotations

import re
import textwrap
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"

_FENCE = re.compile(r"^(?P<indent>[ \t]*)```(?P<lang>[\w+-]*)[ \t]*\n(?P<body>.*?)^(?P=indent)```",
                    re.MULTILINE | re.DOTALL)


def blocks(lang: str) -> list[tuple[int, str]]:
    """``(line number, dedented source)`` of every fenced block of ``lang``, in order."""
    text = README.read_text(encoding="utf-8")
    return [(text.count("\n", 0, m.start()) + 1, textwrap.dedent(m.group("body")))
            for m in _FENCE.finditer(text) if m.group("lang") == lang]


def is_slow(source: str) -> bool:
    return source.lstrip().splitlines()[0].strip() == "# slow"


def run_blocks(selected: list[tuple[int, str]], tmp_path, monkeypatch) -> dict[str, float]:
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__readme__"}
    timings = {}
    for line, source in selected:
        t0 = time.perf_counter()
        try:
            exec(compile(source, f"README.md:{line}", "exec"), namespace)
        except Exception as exc:
            raise AssertionError(f"README block at line {line} failed: {exc!r}") from exc
        timings[f"line {line}"] = time.perf_counter() - t0
    return timings


def test_readme_has_python_blocks():
    py = blocks("python")
    assert len(py) >= 6, f"only {len(py)} python blocks found in README.md"
    assert [b for b in py if not is_slow(b[1])], "every python block is marked slow"


def test_readme_python_blocks(tmp_path, monkeypatch):
    fast = [b for b in blocks("python") if not is_slow(b[1])]
    timings = run_blocks(fast, tmp_path, monkeypatch)
    print("README block times (s):", {k: round(v, 1) for k, v in timings.items()})


@pytest.mark.slow
def test_readme_python_blocks_all(tmp_path, monkeypatch):
    run_blocks(blocks("python"), tmp_path, monkeypatch)


def test_quick_start_is_two_commands_and_ci_runs_the_test_one():
    text = README.read_text(encoding="utf-8")
    section = text[text.index("## Quick start"):]
    section = section[:section.index("\n## ", 1)]
    (bash,) = [m.group("body") for m in _FENCE.finditer(section) if m.group("lang") == "bash"]
    commands = [c for c in bash.splitlines() if c.strip()]
    assert len(commands) == 2, commands
    install_run, install_test = commands
    assert install_run.startswith("python -m pip install -e . && edubot-opt "), install_run
    assert install_test == 'python -m pip install -e ".[test]" && python -m pytest', install_test
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    for part in install_test.split(" && "):
        assert part in ci, f".ci/run does not run the README's {part!r}"


# ------------------------------------------------------------------ docs/model.md
MODEL_DOC = ROOT / "docs" / "model.md"


def _preset_table(preset: str) -> dict[str, tuple[str, str]]:
    """``name -> (value cell, unit cell)`` of the table after "Preset `<preset>`"."""
    text = MODEL_DOC.read_text(encoding="utf-8")
    start = text.index(f"Preset `{preset}` (")
    rows = {}
    for line in text[start:].splitlines()[1:]:
        if rows and not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 4 and cells[0].startswith("`") and cells[0] != "parameter":
            rows[cells[0].strip("`")] = (cells[1], cells[2])
    return rows


@pytest.mark.parametrize("preset", ["edubot", "edubot-paper"])
def test_model_doc_parameter_tables_match_the_presets(preset):
    """Every parameter of the preset is documented with the preset's value and unit."""
    from edubot_opt_problems.edubot import edubot_model

    from edubot_opt import get_preset

    values = get_preset(preset).resolve()
    units = {p.name: p.unit or "-" for p in edubot_model("damped").parameters}
    table = _preset_table(preset)
    assert set(table) == set(values), (sorted(table), sorted(values))
    for name, (value, unit) in table.items():
        number = float(value.rsplit("=", 1)[-1])  # "`M w^2 / 3` = 0.00704" -> 0.00704
        assert number == pytest.approx(values[name], rel=1e-3), (name, value, values[name])
        assert unit == units[name], (name, unit, units[name])


def test_model_doc_static_equilibrium_and_energy_numbers():
    """The numbers quoted in docs/model.md are the toolkit's."""
    from edubot_opt_problems.edubot import EDUBOT, default_energy, static_equilibrium

    text = MODEL_DOC.read_text(encoding="utf-8")
    h0, _, th0, _ = static_equilibrium(EDUBOT.resolve())
    assert f"`h0 = {h0:.6f}` m and `th0 = {th0:.6f}` rad" in text
    assert f"{default_energy(EDUBOT.resolve()):.4f} J for the presets below" in text
