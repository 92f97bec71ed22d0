"""Packaging: what the wheel built from this tree contains, and package data at run time.

The wheel is built once per module from a copy of the tree without ``build/`` and
``*.egg-info`` (setuptools would otherwise put stale modules from ``build/lib``
into it); building it takes about 5 s. The end-to-end smoke test (install the
wheel in a fresh venv, run the command line outside the checkout) is
``.ci/wheel_smoke.sh``, which ``.ci/run`` calls; it takes about a minute, so its
test here is marked slow.
"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
import zipfile
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

SUBPACKAGES = ("core", "model", "sim", "orbit", "continuation", "study", "io", "viz", "cli",
               "paper")
TABLE1 = "edubot_opt/paper/data/table1_edubot_roll.csv"
_NOT_SOURCES = shutil.ignore_patterns(".git", "build", "dist", "*.egg-info", ".venv*",
                                      "__pycache__", ".pytest_cache", ".ruff_cache")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=_NOT_SOURCES)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", str(src),
                    "-w", str(tmp / "dist")], check=True)
    (whl,) = (tmp / "dist").glob("edubot_opt-*.whl")
    return whl


@pytest.fixture(scope="module")
def wheel_names(wheel) -> set[str]:
    with zipfile.ZipFile(wheel) as zf:
        return set(zf.namelist())


def test_wheel_contains_every_package(wheel_names):
    missing = [f"edubot_opt/{p}/__init__.py" for p in SUBPACKAGES
               if f"edubot_opt/{p}/__init__.py" not in wheel_names]
    assert not missing, f"subpackages missing from the wheel: {missing}"
    assert "edubot_opt/__init__.py" in wheel_names
    assert "edubot_opt/__main__.py" in wheel_names
    assert "edubot_opt_problems/__init__.py" in wheel_names
    assert "edubot_opt_problems/edubot.py" in wheel_names
    # every module of the source tree is shipped (a new file in a new folder that
    # pyproject's package list forgets fails here)
    tree = {p.relative_to(ROOT).as_posix() for p in (ROOT / "edubot_opt").rglob("*.py")}
    tree |= {"edubot_opt_problems/" + p.name for p in (ROOT / "problems").glob("*.py")}
    assert tree <= wheel_names, f"modules missing from the wheel: {sorted(tree - wheel_names)}"


def test_wheel_contains_package_data_and_license(wheel_names):
    assert TABLE1 in wheel_names
    assert "edubot_opt/paper/data/README.md" in wheel_names
    licenses = [n for n in wheel_names if n.endswith(".dist-info/licenses/LICENSE")]
    assert licenses, "LICENSE missing from the wheel's dist-info"
    # the wheel is the library, not the repository
    assert not [n for n in wheel_names if n.startswith(("tests/", "notebooks/", "benchmarks/"))]


def test_wheel_metadata(wheel):
    with zipfile.ZipFile(wheel) as zf:
        dist = next(n.split("/")[0] for n in zf.namelist() if n.endswith(".dist-info/METADATA"))
        meta = zf.read(f"{dist}/METADATA").decode()
        entry = zf.read(f"{dist}/entry_points.txt").decode()
    assert "License-Expression: MIT" in meta
    assert "edubot-opt = edubot_opt.cli.main:main" in entry
    for dep in ("casadi", "numpy", "scipy", "matplotlib", "control", "tqdm", "xarray"):
        assert f"Requires-Dist: {dep}" in meta, dep


def _table1_rows(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(text.splitlines()))


def test_load_table1_reads_the_package_resource():
    from edubot_opt.paper.figures import TABLE1_CSV, load_table1

    resource = resources.files("edubot_opt.paper").joinpath("data", "table1_edubot_roll.csv")
    assert resource.is_file()
    assert str(TABLE1_CSV) == str(resource)
    rows = _table1_rows(resource.read_text())
    table = load_table1()
    # the values as printed in the paper's Table 1
    np.testing.assert_array_equal(table.k1, [300.0, 450.0, 600.0])
    np.testing.assert_array_equal(table.roll_deg, [4.1, 2.5, 1.9])
    np.testing.assert_array_equal(table.plus_minus_deg, [0.4, 0.6, 0.5])
    np.testing.assert_array_equal(table.n_samples, [42, 42, 68])
    assert [float(r["k1_N_per_m"]) for r in rows] == list(table.k1)


def test_load_table1_from_the_unpacked_wheel(wheel, tmp_path):
    """The wheel's own copy is found through importlib.resources, not the source tree."""
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as zf:
        zf.extractall(site)
    code = (
        "import edubot_opt, edubot_opt.paper.figures as f\n"
        "t = f.load_table1()\n"
        "print(edubot_opt.__file__)\n"
        "print(t.source)\n"
        "print(t.k1.tolist(), t.n_samples.tolist())\n"
    )
    env = {**os.environ, "PYTHONPATH": str(site), "MPLBACKEND": "Agg"}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, check=True,
                         capture_output=True, text=True).stdout.splitlines()
    assert Path(out[0]).is_relative_to(site), out[0]
    assert Path(out[1]).is_relative_to(site), out[1]
    assert out[2] == "[300.0, 450.0, 600.0] [42, 42, 68]"


@pytest.mark.slow
def test_wheel_smoke_script(wheel):
    """``.ci/wheel_smoke.sh`` on this wheel: fresh venv, CLI outside the checkout (~1 min)."""
    proc = subprocess.run(["bash", str(ROOT / ".ci" / "wheel_smoke.sh"), str(wheel)],
                          env={**os.environ, "PYTHON": sys.executable}, capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "smoke test passed" in proc.stdout


def test_wheel_version_is_the_package_version(wheel):
    import edubot_opt

    with zipfile.ZipFile(wheel) as zf:
        meta = next(zf.read(n).decode() for n in zf.namelist()
                    if n.endswith(".dist-info/METADATA"))
    assert f"\nVersion: {edubot_opt.__version__}\n" in meta
    assert wheel.name.startswith(f"edubot_opt-{edubot_opt.__version__}-")


def test_import_is_cheap_and_public_names_resolve():
    """``import edubot_opt`` loads neither matplotlib nor the solver stack; the lazy
    names (PEP 562) all resolve, to the objects of their defining modules."""
    code = (
        "import sys, importlib, edubot_opt as e\n"
        "heavy = [m for m in ('matplotlib', 'edubot_opt.orbit.solve', 'edubot_opt.study.sweep',"
        " 'edubot_opt.io.report', 'edubot_opt_problems') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "for name, mod in e._LAZY.items():\n"
        "    assert getattr(e, name) is getattr(importlib.import_module(mod), name), name\n"
        "assert set(e._LAZY) <= set(e.__all__) and set(e._LAZY) <= set(dir(e))\n"
        "try:\n"
        "    e.no_such_name\n"
        "except AttributeError as exc:\n"
        "    assert 'no_such_name' in str(exc)\n"
        "else:\n"
        "    raise AssertionError('no AttributeError')\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "MPLBACKEND": "Agg"})
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
