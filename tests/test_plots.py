"""``coil plot``: figures from tiny runs carry the expected axes, lines and labels."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from matplotlib.collections import PolyCollection

from coil.cli import main
from coil.errors import IntegrityError
from coil.results.plots import (
    distance_figure,
    find_runs,
    load_runs,
    mean_std_over_seeds,
    method_colour,
    morphology_figure,
    plot_runs,
)
from coil.runs.manifest import Manifest
from coil.tasks import METHODS

pytestmark = pytest.mark.xdist_group("tiny_runs")


@pytest.fixture
def runs(tiny_runs) -> Path:
    """Two seeds of CoIL with random search and one of SAIL on cheetah-2to3, as
    ``ROOT/METHOD/sSEED`` (the session's ``tiny_runs``)."""
    return tiny_runs


def _evaluations(run: Path) -> dict[str, np.ndarray]:
    rows = np.genfromtxt(run / "evaluations.csv", delimiter=",", names=True)
    return {name: np.atleast_1d(rows[name]) for name in rows.dtype.names}


def test_coil_plot_writes_png_and_pdf(runs, tmp_path, capsys):
    prefix = tmp_path / "fig" / "tiny"
    assert (
        main(
            [
                "plot",
                str(runs / "coil-rs" / "s0"),
                str(runs / "coil-rs" / "s1"),
                str(runs / "sail" / "s0"),
                "-o",
                str(prefix),
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out.split()
    for name in (
        "tiny_distance.png",
        "tiny_distance.pdf",
        "tiny_morphology.png",
        "tiny_morphology.pdf",
    ):
        path = prefix.parent / name
        assert path.stat().st_size > 1000, name
        assert str(path) in printed
    import imageio.v3 as iio

    image = iio.imread(prefix.parent / "tiny_distance.png")
    assert image.ndim == 3 and image.shape[0] > 300 and image.std() > 0
    assert (prefix.parent / "tiny_distance.pdf").read_bytes().startswith(b"%PDF")


def test_distance_figure_groups_seeds_by_method(runs):
    fig = distance_figure(load_runs([runs]))
    (ax,) = fig.axes
    assert ax.get_xlabel() == "environment steps"
    assert "Wasserstein distance W₁" in ax.get_ylabel()
    assert "Euclidean ground cost" in ax.get_ylabel()  # the runs' metric.ground
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["coil-rs (2 seeds)", "sail (1 seed)", "demonstrations (between episodes)"]
    assert "cheetah-2to3" in ax.get_title()
    lines = {line.get_label(): line for line in ax.get_lines()}
    a, b = _evaluations(runs / "coil-rs" / "s0"), _evaluations(runs / "coil-rs" / "s1")
    np.testing.assert_allclose(lines["coil-rs (2 seeds)"].get_xdata(), a["steps"])
    np.testing.assert_allclose(
        lines["coil-rs (2 seeds)"].get_ydata(), (a["distance_stacked"] + b["distance_stacked"]) / 2
    )
    baseline = json.loads((runs / "coil-rs" / "s0" / "summary.json").read_text())
    np.testing.assert_allclose(
        lines["demonstrations (between episodes)"].get_ydata(),
        baseline["demonstrations_baseline"],
        rtol=1e-9,
    )
    assert lines["demonstrations (between episodes)"].get_linestyle() == "--"
    bands = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert len(bands) == 1  # ± std for the method with two seeds only


def test_morphology_figure_has_a_panel_per_parameter_with_units(runs):
    coil_runs = load_runs([runs / "coil-rs"])
    fig = morphology_figure(coil_runs)
    panels = [ax for ax in fig.axes if ax.get_visible()]
    names = ("bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot")  # cheetah3's ξ
    assert [ax.get_ylabel() for ax in panels] == [f"{n} (m)" for n in names]
    assert all(ax.get_xlabel() == "environment steps" for ax in panels[3:])
    for ax in panels:
        seeds = [line for line in ax.get_lines() if line.get_label().startswith("coil-rs s")]
        assert len(seeds) == 2  # one line per seed
    morph = np.genfromtxt(runs / "coil-rs" / "s1" / "morphologies.csv", delimiter=",", names=True)
    line = next(li for li in panels[0].get_lines() if li.get_label() == "coil-rs s1")
    np.testing.assert_allclose(line.get_ydata()[1:], morph["xi_bthigh"])


def test_plot_runs_finds_runs_in_folders_and_skips_fixed_bodies(runs, tmp_path):
    assert len(find_runs([runs])) == 3
    written = plot_runs([runs / "sail"], tmp_path / "sail")
    assert [p.name for p in written] == ["sail_distance.png", "sail_distance.pdf"]


def _retasked(runs: Path, tmp_path: Path, recorded: bool) -> Path:
    """A copy of the sail run whose config.json says cheetah-3to2; ``recorded``: its manifest
    records the new file (a run of the other task, as coil would have written it)."""
    other = tmp_path / "other"
    shutil.copytree(runs / "sail" / "s0", other)
    config = json.loads((other / "config.json").read_text())
    config["task"] = "cheetah-3to2"
    (other / "config.json").write_text(json.dumps(config))
    if recorded:
        manifest = Manifest.read(other)
        manifest.record("config.json")
        manifest.write()
    return other


def test_runs_of_different_tasks_are_not_mixed(runs, tmp_path):
    other = _retasked(runs, tmp_path, recorded=True)
    with pytest.raises(ValueError, match=r"different tasks \(cheetah-2to3, cheetah-3to2\)"):
        plot_runs([runs / "coil-rs" / "s0", other], tmp_path / "mixed")
    assert main(["plot", str(runs / "coil-rs" / "s0"), str(other), "-o", str(tmp_path / "m")]) == 2
    assert not list(tmp_path.glob("m*"))


def test_a_changed_config_json_is_refused(runs, tmp_path):
    """The figures read a run's files as it wrote them (checked against its manifest)."""
    other = _retasked(runs, tmp_path, recorded=False)
    with pytest.raises(IntegrityError, match="config.json"):
        plot_runs([other], tmp_path / "changed")


def test_method_colours_follow_the_registry():
    """A colour per named method, all different, stable across figures; a rewarder+optimiser
    pair gets one from the places of its parts in their registries; an unknown name still gets
    one (from its name)."""
    colours = [method_colour(m) for m in METHODS]
    assert len(set(colours)) == len(METHODS)
    assert method_colour("coil") == colours[0]
    assert method_colour("my-method") == method_colour("my-method")
    pairs = {method_colour("gail+cmaes"), method_colour("pwil+random")}  # from the two registries
    assert len(pairs) == 2 and not pairs & set(colours)


def test_mean_std_over_seeds_aligns_different_steps():
    steps, mean, std = mean_std_over_seeds(
        [
            (np.array([100.0, 200.0, 300.0]), np.array([1.0, 2.0, 3.0])),
            (np.array([150.0, 250.0]), np.array([3.0, 3.0])),
        ]
    )
    np.testing.assert_allclose(steps, [150, 200, 250])  # the range both seeds cover
    np.testing.assert_allclose(mean, [2.25, 2.5, 2.75])
    np.testing.assert_allclose(std, [0.75, 0.5, 0.25])
