"""``coil plot`` and the reproduction's figures: figures from tiny runs carry the expected
axes, lines and labels, in words (no code names), laid out for the number of parameters, one
colour per method in every figure; TensorBoard holds the run's hyper-parameters."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from matplotlib.collections import PolyCollection

from coil.cli import main
from coil.config.keys import flatten
from coil.demos.format import Demonstrations
from coil.errors import IntegrityError
from coil.reproduce.figures import diagnostics_figure, morphology_best_figure
from coil.results.plots import (
    demonstrator_body,
    distance_figure,
    find_runs,
    load_runs,
    mean_std_over_seeds,
    morphology_figure,
    panel_grid,
    parameter_panels,
    plot_runs,
)
from coil.results.style import method_colour, task_title
from coil.robots.morphology import MorphologySpace
from coil.runs.manifest import Manifest, record_run_start
from coil.tasks import METHODS, SHIPPED_DEMOS, body_task_name, task_space

CHEETAH3_WORDS = (
    "back thigh",
    "back shin",
    "back foot",
    "front thigh",
    "front shin",
    "front foot",
)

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


def _texts(fig) -> list[str]:
    """Every title, axis label, tick label and legend entry of ``fig`` (drawn first)."""
    fig.canvas.draw()
    out = [t.get_text() for t in fig.texts]
    for legend in fig.legends:
        out += [t.get_text() for t in legend.get_texts()]
    for ax in fig.axes:
        out += [ax.get_title(), ax.get_xlabel(), ax.get_ylabel()]
        out += [t.get_text() for t in ax.get_xticklabels() + ax.get_yticklabels()]
        if ax.get_legend() is not None:
            out += [t.get_text() for t in ax.get_legend().get_texts()]
    return [t for t in out if t]


def _no_code_names(fig) -> None:
    """No feature flavour, parameter code name or run status in any text of ``fig``."""
    codes = ("pos_", "bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot", "finished", "(s)")
    for text in _texts(fig):
        assert not any(code in text for code in codes), text


def _step_ticks(ax) -> list[str]:
    """The visible environment-steps tick labels of ``ax`` (drawn)."""
    ax.figure.canvas.draw()
    return [t.get_text() for t in ax.get_xticklabels() if t.get_visible() and t.get_text()]


def test_distance_figure_groups_seeds_by_method(runs):
    fig = distance_figure(load_runs([runs]))
    (ax,) = fig.axes
    assert ax.get_xlabel() == "environment steps"
    assert ax.get_ylabel() == "W₁ to the demonstrations\n(marker positions, normalised)"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == [
        "coil-rs (mean ± std of 2 seeds)",
        "sail (1 seed)",
        "W₁ between demonstration episodes",
    ]
    assert ax.get_title() == (
        "cheetah-2to3: distance to the demonstrations (all evaluation frames stacked)"
    )
    _no_code_names(fig)
    lines = {line.get_label(): line for line in ax.get_lines()}
    a, b = _evaluations(runs / "coil-rs" / "s0"), _evaluations(runs / "coil-rs" / "s1")
    coil = lines["coil-rs (mean ± std of 2 seeds)"]
    np.testing.assert_allclose(coil.get_xdata(), a["steps"])
    np.testing.assert_allclose(
        coil.get_ydata(), (a["distance_stacked"] + b["distance_stacked"]) / 2
    )
    baseline = json.loads((runs / "coil-rs" / "s0" / "summary.json").read_text())
    demos = lines["W₁ between demonstration episodes"]
    np.testing.assert_allclose(demos.get_ydata(), baseline["demonstrations_baseline"], rtol=1e-9)
    assert demos.get_linestyle() == "--"
    bands = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert len(bands) == 1  # ± std for the method with two seeds only
    assert ax.xaxis.get_major_formatter()(20000) == "20k"  # as every figure's, not 20000


def test_one_seed_per_method_draws_no_band_and_says_one_seed(runs):
    fig = distance_figure(load_runs([runs / "coil-rs" / "s0", runs / "sail"]))
    (ax,) = fig.axes
    assert not [c for c in ax.collections if isinstance(c, PolyCollection)]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[:2] == ["coil-rs (1 seed)", "sail (1 seed)"]
    assert not any("mean" in t or "std" in t for t in _texts(fig))


def test_morphology_figure_has_a_panel_per_parameter_in_words(runs):
    coil_runs = load_runs([runs / "coil-rs"])
    fig = morphology_figure(coil_runs)
    panels = fig.axes
    assert len(panels) == 6  # cheetah3's ξ, no empty panel
    assert [ax.get_ylabel() for ax in panels] == [f"{w} half-length (m)" for w in CHEETAH3_WORDS]
    assert [ax.get_xlabel() for ax in panels] == [""] * 3 + ["environment steps"] * 3
    assert [bool(_step_ticks(ax)) for ax in panels] == [False] * 3 + [True] * 3
    assert fig.texts[0].get_text() == (
        "cheetah-2to3: morphology parameters over training (one line per seed)"
    )
    _no_code_names(fig)
    for ax in panels:
        seeds = [line for line in ax.get_lines() if line.get_label().startswith("coil-rs s")]
        assert len(seeds) == 2  # one line per seed
    morph = np.genfromtxt(runs / "coil-rs" / "s1" / "morphologies.csv", delimiter=",", names=True)
    line = next(li for li in panels[0].get_lines() if li.get_label() == "coil-rs s1")
    np.testing.assert_allclose(line.get_ydata()[1:], morph["xi_bthigh"])


def test_morphology_figures_mark_the_demonstrators_body(runs):
    """cheetah-2to3's demonstrator is cheetah2 (its shipped demonstrations' body: HalfCheetah's
    thigh and foot lengths, no shins): its line sits there, the shins at their lower bound."""
    coil_runs = load_runs([runs / "coil-rs"])
    expected = [0.145, 1e-6, 0.094, 0.133, 1e-6, 0.07]
    for fig in (morphology_figure(coil_runs), morphology_best_figure(coil_runs, "cheetah-2to3")):
        for ax, value in zip(fig.axes, expected, strict=True):
            (line,) = [li for li in ax.get_lines() if li.get_label().startswith("demonstrator")]
            assert line.get_label() == "demonstrator's body (cheetah2; segments it lacks at 0)"
            np.testing.assert_allclose(line.get_ydata(), [value, value])


def test_panels_fit_the_number_of_parameters():
    """cheetah-3to2's 4 parameters on 2 × 2 (not 2 × 3 with two empty panels); 5 on 2 × 3,
    the top-right panel, with nothing below it, carries the steps ticks and label."""
    assert [panel_grid(n) for n in (1, 2, 3, 4, 5, 6, 7, 8, 9)] == [
        (1, 1), (1, 2), (1, 3), (2, 2), (2, 3), (2, 3), (2, 4), (2, 4), (3, 3),
    ]  # fmt: skip
    space = task_space("cheetah-3to2")
    fig, axes = parameter_panels(space, (3.0, 2.0), 0.4)
    assert len(fig.axes) == len(axes) == space.dim == 4
    words = ("back thigh", "back foot", "front thigh", "front foot")
    assert [ax.get_ylabel() for ax in axes] == [f"{w} half-length (m)" for w in words]
    assert [ax.get_subplotspec().get_geometry()[:2] for ax in axes] == [(2, 2)] * 4
    five = MorphologySpace(
        ("a_b", "c", "d", "e", "f"), (1.0,) * 5, (0.0,) * 5, (2.0,) * 5, ("m", "x", "m", "m", "m")
    )
    fig, axes = parameter_panels(five, (3.0, 2.0), 0.4)
    assert len(fig.axes) == 5
    assert (
        axes[0].get_ylabel() == "a b length (m)" and axes[1].get_ylabel() == "c scale (× default)"
    )
    for ax in axes:
        ax.plot([0, 20000, 40000], [1, 1, 1])
    assert [ax.get_xlabel() for ax in axes] == ["", "", "environment steps"] * 1 + [
        "environment steps"
    ] * 2
    assert _step_ticks(axes[2]) and _step_ticks(axes[3]) and not _step_ticks(axes[0])
    assert "20k" in _step_ticks(axes[4])


def test_reproduction_figures_share_colours_ticks_and_words(runs):
    """Fig. 8 and the checks figure use ``coil plot``'s colours (a method's, its first seed's),
    its 20k ticks and its words; no code names, no run status."""
    records = load_runs([runs])
    distance = {
        li.get_label().split(" (")[0]: li.get_color()
        for li in distance_figure(records).axes[0].get_lines()
    }
    fig8 = morphology_best_figure([r for r in records if r.method == "coil-rs"], "cheetah-2to3")
    _no_code_names(fig8)
    first = next(
        li for li in fig8.axes[0].get_lines() if li.get_label() == "coil-rs s0, best so far"
    )
    assert first.get_color() == distance["coil-rs"] == method_colour("coil-rs")
    assert all(ax.xaxis.get_major_formatter()(20000) == "20k" for ax in fig8.axes)
    checks = diagnostics_figure(records, "cheetah-2to3", None)
    _no_code_names(checks)
    sail = next(li for li in checks.axes[2].get_lines() if li.get_label() == "sail s0")
    assert sail.get_color() == distance["sail"] == method_colour("sail")
    assert checks.axes[0].get_ylabel().startswith("W₁ to the demonstrations")


def test_titles_name_a_robot_given_by_files_by_its_name(tmp_path):
    walker = Path(__file__).resolve().parents[1] / "examples" / "walker" / "walker.toml"
    assert task_title(body_task_name(walker)) == "walker"
    assert task_title("cheetah-2to3") == "cheetah-2to3"
    assert task_title(f"::{tmp_path / 'moved' / 'hopper.toml'}") == "hopper"  # file gone: stem


def test_tensorboard_holds_the_runs_hyper_parameters(runs):
    """The event file has the run's flattened config.json as hyper-parameters and its
    evaluation W₁ as their metric (TensorBoard's HPARAMS tab), read back as TensorBoard does."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    from tensorboard.plugins.hparams import plugin_data_pb2

    run = runs / "coil-rs" / "s1"
    events = EventAccumulator(str(run / "tensorboard"))
    events.Reload()
    content = events.PluginTagToContent("hparams")
    experiment = plugin_data_pb2.HParamsPluginData.FromString(content["_hparams_/experiment"])
    start = plugin_data_pb2.HParamsPluginData.FromString(content["_hparams_/session_start_info"])
    assert [m.name.tag for m in experiment.experiment.metric_infos] == ["eval/distance_stacked"]
    config = flatten(json.loads((run / "config.json").read_text()))
    stored = start.session_start_info.hparams
    assert set(stored) == set(config)
    assert stored["method"].string_value == "coil-rs" and stored["seed"].number_value == 1
    assert stored["sac.lr"].number_value == pytest.approx(config["sac.lr"])
    last = events.Scalars("eval/distance_stacked")[-1]
    final = _evaluations(run)
    assert last.step == final["steps"][-1]
    assert last.value == pytest.approx(final["distance_stacked"][-1], rel=1e-5)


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


def test_method_colours_are_fixed_per_method():
    """A colour per named method, all different, the paper's three fixed (coil blue, sail
    orange, gail green: tab10's first three, whatever the registry's order); a
    rewarder+optimiser pair gets one from the places of its parts in their registries; an
    unknown name still gets one (from its name)."""
    colours = [method_colour(m) for m in METHODS]
    assert len(set(colours)) == len(METHODS)
    from matplotlib import colormaps

    assert [method_colour(m) for m in ("coil", "sail", "gail")] == [
        colormaps["tab10"](i) for i in range(3)
    ]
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


def test_a_runs_own_demonstrations_name_the_demonstrators_body(tmp_path):
    """A run's own demonstrations (its manifest), not the task's shipped ones, say whose body
    is marked: a robot given by files records its demonstrator only there (issue 26)."""
    shipped = Demonstrations.load(SHIPPED_DEMOS / "cheetah2_expert.npz")
    names, values = shipped.provenance["morphology_names"], shipped.provenance["morphology"]
    body = dict(zip(names, values, strict=True))
    body["bthigh"] = 0.2
    own = dataclasses.replace(
        shipped, provenance={**shipped.provenance, "morphology": list(body.values())}
    )
    run = tmp_path / "run"
    run.mkdir()
    own.save(run / "demos.npz")
    record_run_start(run, Demonstrations.load(run / "demos.npz"), b"{}")
    who, marked = demonstrator_body("cheetah-2to3", run)
    assert who == "cheetah2" and marked["bthigh"] == 0.2
    assert demonstrator_body("cheetah-2to3")[1]["bthigh"] == pytest.approx(0.145)
    assert demonstrator_body("no-such-task", tmp_path / "not-a-run") is None
