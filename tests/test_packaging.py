"""The wheel is what a user installs: it carries the data the tasks need, its metadata names the
distribution and its licence, and coil runs from it alone (not from this checkout)."""

from __future__ import annotations

import email
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest
from helpers import ROOT, TINY_TRAIN_SETS, build_wheel, fresh_venv, run_clean

import coil

SHIPPED = ("coil/data/demos", "coil/data/experts", "coil/data/reproduce")


@pytest.mark.slow
def test_the_wheel_ships_the_data_and_runs_coil_on_its_own(tmp_path, gait_demos):
    wheel = build_wheel(tmp_path)
    assert wheel.name == f"coil_coimitation-{coil.__version__}-py3-none-any.whl"
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        (metadata,) = [n for n in names if n.endswith(".dist-info/METADATA")]
        meta = email.message_from_bytes(z.read(metadata))
    shipped = {
        str(p.relative_to(ROOT)) for d in SHIPPED for p in (ROOT / d).iterdir() if p.is_file()
    }
    assert {p for p in shipped if p.endswith(".npz")} and shipped <= names
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    assert (meta["Name"], meta["License-Expression"]) == ("coil-coimitation", "MIT")
    assert "Programming Language :: Python :: 3.11" in meta.get_all("Classifier")

    # a fresh venv holding only the wheel; the dependencies come from this venv's site-packages
    # through a plain path line, which does not run that site's .pth files (its editable coil)
    venv = tmp_path / "venv"
    python = fresh_venv(venv)
    run_clean([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "-q",
               str(wheel)], cwd=tmp_path)  # fmt: skip
    purelib = "import sysconfig; print(sysconfig.get_path('purelib'))"
    site = Path(run_clean([str(python), "-c", purelib], cwd=tmp_path).strip())
    (site / "main_venv_dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")

    work = tmp_path / "work"
    work.mkdir()
    where = run_clean([str(python), "-c", "import coil; print(coil.__file__)"], cwd=work).strip()
    assert Path(where).is_relative_to(venv), where
    assert run_clean([str(venv / "bin" / "coil"), "--version"], cwd=work).strip() == (
        f"coil {coil.__version__}"
    )
    out = run_clean([str(venv / "bin" / "coil"), "train", "--task", "cheetah-2to3",
                     "--method", "coil", "--steps", "200", "--demos", str(gait_demos),
                     "--out", "run", "--no-progress", *TINY_TRAIN_SETS], cwd=work)  # fmt: skip
    assert "results: run/summary.json" in out
    assert (work / "run" / "summary.json").is_file()
