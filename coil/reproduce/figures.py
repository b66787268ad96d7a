"""The figures and the claims table of ``coil reproduce``, from finished run directories only.

Reads what a committed run keeps (``config.json``, ``summary.json``, the CSVs and
``recommendation.json``), never a policy or checkpoint, so it regenerates in seconds. Curves and
numbers are mean ± population std over the *finished* seeds; a claim with fewer than 3 finished
seeds per method is "not decidable yet".

Verdict rules (W₁, each run's final evaluation, as the paper plots):
- "A ends well below B": holds when mean_A + std_A < mean_B − std_B; does not hold when
  mean_A ≥ mean_B; otherwise not decidable at this budget (the spreads overlap).
- "all methods end even": holds when the range of the means is at most the largest std; does not
  hold otherwise.
- "shin or foot toward zero": per seed and leg, min(shin, foot) of the reported body below
  ``NEAR_ZERO`` × that segment's default; holds when every seed does so in both legs (a 2-segment
  leg exactly), does not hold when some seed does it in neither leg, else not decidable.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coil.results.plots import (
    RunRecord,
    distance_figure,
    load_run,
    mean_std_over_seeds,
    task_space,
)
from coil.tasks import get_method
from coil.train.sweep import RunSpec

MIN_SEEDS = 3
NEAR_ZERO = 0.2  # of the segment's default length
HOLDS, FAILS, UNDECIDED = "holds", "does not hold", "not decidable"


@dataclass
class Stat:
    """Mean ± population std over seeds."""

    values: list[float]

    @property
    def n(self) -> int:
        return len(self.values)

    @property
    def mean(self) -> float:
        return float(np.mean(self.values)) if self.values else math.nan

    @property
    def std(self) -> float:
        return float(np.std(self.values)) if self.values else math.nan

    def text(self, digits: int = 3) -> str:
        if not self.values:
            return "—"
        return f"{self.mean:.{digits}f} ± {self.std:.{digits}f} (n={self.n})"


# ----------------------------------------------------------------------------------- verdicts
def below_verdict(a: Stat, b: Stat, min_seeds: int = MIN_SEEDS) -> str:
    """Whether A ends well below B (see the module text)."""
    if min(a.n, b.n) < min_seeds:
        return f"{UNDECIDED} yet (n < {min_seeds})"
    if a.mean >= b.mean:
        return FAILS
    if a.mean + a.std < b.mean - b.std:
        return HOLDS
    return f"{UNDECIDED} at this budget (spreads overlap)"


def even_verdict(stats: Sequence[Stat], min_seeds: int = MIN_SEEDS) -> str:
    """Whether every method ends even: the means' range within the largest std."""
    if min(s.n for s in stats) < min_seeds:
        return f"{UNDECIDED} yet (n < {min_seeds})"
    means = [s.mean for s in stats]
    return HOLDS if max(means) - min(means) <= max(s.std for s in stats) else FAILS


def near_zero_legs(morphology: dict[str, float], defaults: dict[str, float]) -> dict[str, float]:
    """Per leg (b, f): min(shin, foot) / its default, the smaller ratio of the two."""
    out = {}
    for leg in ("b", "f"):
        ratios = [morphology[f"{leg}{seg}"] / defaults[f"{leg}{seg}"] for seg in ("shin", "foot")]
        out[leg] = float(min(ratios))
    return out


def shin_foot_verdict(legs: Sequence[dict[str, float]], min_seeds: int = MIN_SEEDS) -> str:
    if len(legs) < min_seeds:
        return f"{UNDECIDED} yet (n < {min_seeds})"
    both = [all(r < NEAR_ZERO for r in seed.values()) for seed in legs]
    neither = [all(r >= NEAR_ZERO for r in seed.values()) for seed in legs]
    if all(both):
        return HOLDS
    if any(neither):
        return FAILS
    return f"{UNDECIDED} (some seeds in one leg only)"


# ----------------------------------------------------------------------------------- inputs
def runs_folder(specs: Sequence[RunSpec]) -> Path | None:
    """The folder that holds the runs' ``TASK/METHOD/sSEED`` directories (``--out``)."""
    return specs[0].dir.parent.parent.parent if specs else None


def finished_runs(specs: Sequence[RunSpec]) -> tuple[list[RunRecord], list[RunSpec]]:
    """The finished runs of ``specs`` (read) and the specs that are not finished."""
    done, missing = [], []
    for spec in specs:
        if (spec.dir / "summary.json").exists():
            done.append(load_run(spec.dir))
        else:
            missing.append(spec)
    return done, missing


def _select(runs: Sequence[RunRecord], task: str, *methods: str) -> list[RunRecord]:
    return [r for r in runs if r.task == task and (not methods or r.method in methods)]


def _recommendation(run: RunRecord) -> dict[str, Any] | None:
    from coil.reproduce.spec import read_recommendation

    return read_recommendation(run.path)


def reported_key(run: RunRecord) -> str:
    """Which body of ``recommendation.json`` the run reported (box for runs from before the
    rule option; the default body without adaptation)."""
    rec = _recommendation(run)
    if rec is not None and "reported" in rec:
        return rec["reported"]
    return "box" if get_method(run.method).adapts_morphology else "default"


def headline_key(run: RunRecord) -> str:
    """The body the claims compare for every run alike: the README's default rule (BO's
    ``auto``: the GP-mean minimiser over the box from 10 observations per parameter, else the
    best tried body) applied to the run's observation count, whatever rule the run itself
    used; a run without BO: the body it reported."""
    from coil.morpho.bo import BayesianOptimizer

    rec = _recommendation(run)
    if rec is None or "box" not in rec.get("bodies", {}):
        return reported_key(run)
    return BayesianOptimizer(task_space(run.task), recommend="auto").rule(rec["observations"])


def eval_stat(
    runs: Sequence[RunRecord], task: str, method: str, ground: str, label: str | None = None
) -> Stat:
    """The 10-episode re-evaluation (``recommendation.json``) of the reported body, or of the
    body labelled ``label`` (``default``, ``tried``, ``box``)."""
    values = []
    for r in _select(runs, task, method):
        rec = _recommendation(r)
        body = (rec or {}).get("bodies", {}).get(label or reported_key(r))
        if body and ground in body:
            values.append(float(body[ground]["distance_stacked"]))
    return Stat(values)


# ----------------------------------------------------------------------------------- figures
def _save_png(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    return path


DISTANCE_FIGURES = (
    (
        "fig4_3to2_gail_sail",
        "cheetah-3to2",
        ("gail", "sail"),
        "Fig. 4: cheetah-3to2, no adaptation",
    ),
    ("fig5a_2to3", "cheetah-2to3", ("coil", "sail"), "Fig. 5a: cheetah-2to3"),
    ("fig5b_3to2", "cheetah-3to2", ("coil", "sail", "gail"), "Fig. 5b: cheetah-3to2"),
)


def distance_figures(runs: Sequence[RunRecord], folder: Path) -> list[Path]:
    """Figs. 4, 5a, 5b: distance over steps, mean ± std over the finished seeds."""
    written = []
    for stem, task, methods, title in DISTANCE_FIGURES:
        chosen = _select(runs, task, *methods)
        if not chosen:
            continue
        n = {m: len(_select(chosen, task, m)) for m in methods}
        seeds = ", ".join(f"{m} {k}" for m, k in n.items())
        fig = distance_figure(chosen, title=f"{title} (finished seeds: {seeds}; mean ± std)")
        written.append(_save_png(fig, folder / f"{stem}.png"))
    return written


def morphology_best_figure(runs: Sequence[RunRecord], task: str):
    """Fig. 8: each parameter over steps per seed, BO's best so far (the GP-mean minimiser at
    each evaluation, ``evaluations.csv``) solid, the proposals (``morphologies.csv``) as dots."""
    from coil.results.plots import UNIT_TEXT, _new_figure

    space = task_space(task)
    cols = min(3, space.dim)
    rows = math.ceil(space.dim / cols)
    fig = _new_figure((3.6 * cols, 2.6 * rows + 0.6))
    axes = np.atleast_1d(fig.subplots(rows, cols, sharex=True, squeeze=False)).ravel()
    for i, (name, unit) in enumerate(zip(space.names, space.units, strict=True)):
        ax = axes[i]
        for j, r in enumerate(sorted(runs, key=lambda r: r.seed)):
            colour = f"C{j}"
            ev, mo = r.evaluations, r.morphologies
            if len(ev.get("steps", [])):
                ax.plot(
                    ev["steps"], ev[f"xi_{name}"], color=colour, lw=1.6, label=f"s{r.seed} best"
                )
            if len(mo.get("steps", [])):
                ax.plot(
                    mo["steps"], mo[f"xi_{name}"], "o", color=colour, ms=3, alpha=0.5,
                    label=f"s{r.seed} proposed",
                )  # fmt: skip
        ax.axhline(space.defaults[i], color="0.5", ls=":", lw=1.0, label="default")
        span = space.upper[i] - space.lower[i]
        ax.set_ylim(space.lower[i] - 0.03 * span, space.upper[i] + 0.03 * span)
        ax.set_ylabel(f"{name} ({UNIT_TEXT.get(unit, unit)})")
        ax.grid(alpha=0.3)
    for ax in axes[space.dim :]:
        ax.set_visible(False)
    for ax in axes[max(0, space.dim - cols) : space.dim]:
        ax.set_xlabel("environment steps")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(7, len(labels)), fontsize=8)
    fig.suptitle(
        f"Fig. 8: {task}, coil — best morphology so far (BO's GP-mean minimiser, lines) and "
        "proposals (dots)",
        fontsize=10,
    )
    return fig


def morphology_figures(runs: Sequence[RunRecord], folder: Path) -> list[Path]:
    written = []
    for task in ("cheetah-2to3", "cheetah-3to2"):
        chosen = _select(runs, task, "coil")
        if chosen:
            fig = morphology_best_figure(chosen, task)
            written.append(_save_png(fig, folder / f"fig8_{task}_morphology.png"))
    return written


def diagnostics_figure(runs: Sequence[RunRecord], task: str, check: dict[str, Any] | None):
    """The checks behind a claim that does not hold, per run: BO's observations (the mean
    training distance of each body tried), the SAIL critic's Wasserstein estimate between agent
    and demonstrations (the imitation reward is standardised per batch, so its mean says
    nothing), and the distance of each training episode (5-episode running mean)."""
    from coil.results.plots import _new_figure, _read_csv, method_colour

    fig = _new_figure((13.0, 3.8))
    ax_bo, ax_critic, ax_train = fig.subplots(1, 3)
    for r in sorted(runs, key=lambda r: (r.method, r.seed)):
        colour, style = method_colour(r.method), ("-", "--", ":")[r.seed % 3]
        label = f"{r.method} s{r.seed}"
        mo = r.morphologies
        if get_method(r.method).adapts_morphology and len(mo.get("steps", [])):
            ax_bo.plot(mo["steps"], mo["y"], style, marker="o", ms=3, color=colour, label=label)
        losses = _read_csv(r.path / "losses.csv")
        if "rewarder_critic_w_estimate" in losses:
            ax_critic.plot(
                losses["steps"], losses["rewarder_critic_w_estimate"], style, color=colour,
                label=label,
            )  # fmt: skip
        ep = r.episodes
        if len(ep.get("distance", [])) >= 5:
            smooth = np.convolve(ep["distance"], np.ones(5) / 5, mode="valid")
            ax_train.plot(ep["steps"][4:], smooth, style, color=colour, label=label)
    references = [(r.baseline, "demonstrations", "k") for r in runs[:1]]
    if check is not None:
        own = check["bodies"]["demonstrator"]["W1"]["distance_stacked"]
        references.append((own, "demonstrator's policy on the imitator at its body", "0.4"))
    for ax in (ax_bo, ax_train):
        for value, text, colour in references:
            ax.axhline(value, color=colour, ls="--", lw=1.0, label=text)
    ax_bo.set_title("BO observations (mean training W₁ per body)", fontsize=9)
    ax_critic.set_title("SAIL critic's W estimate, agent vs demonstrations", fontsize=9)
    ax_train.set_title("training-episode W₁ (5-episode running mean)", fontsize=9)
    for ax in (ax_bo, ax_critic, ax_train):
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
    handles, labels = ax_train.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(8, len(labels)), fontsize=8)
    fig.suptitle(f"{task}: checks (per run)", fontsize=10)
    return fig


def diagnostics_figures(runs: Sequence[RunRecord], folder: Path, out: Path | None) -> list[Path]:
    from coil.reproduce.spec import read_demonstrator_check

    written = []
    for task in ("cheetah-2to3", "cheetah-3to2"):
        chosen = _select(runs, task)
        if not chosen:
            continue
        fig = diagnostics_figure(chosen, task, read_demonstrator_check(out, task))
        written.append(_save_png(fig, folder / f"checks_{task}.png"))
    return written


# ----------------------------------------------------------------------------------- crossover
def crossover(
    runs: Sequence[RunRecord], task: str = "cheetah-2to3", a: str = "coil", b: str = "sail"
) -> dict[str, Any]:
    """Where ``a``'s mean distance over its seeds falls below ``b``'s over steps."""
    curves = {}
    for method in (a, b):
        chosen = _select(runs, task, method)
        curves[method] = mean_std_over_seeds(
            [(r.evaluations["steps"], r.evaluations["distance_stacked"]) for r in chosen]
        )
    (sa, ma, _), (sb, mb, _) = curves[a], curves[b]
    if not len(sa) or not len(sb):
        return {"text": f"not measurable: {a} or {b} has no finished seed"}
    grid = np.intersect1d(sa, sb)
    if not len(grid):
        return {"text": f"not measurable: {a} and {b} share no evaluation step"}
    below = np.interp(grid, sa, ma) < np.interp(grid, sb, mb)
    first = int(grid[np.argmax(below)]) if below.any() else None
    stays = None
    for k in range(len(grid)):
        if below[k:].all():
            stays = int(grid[k])
            break
    n = f"{a} {len(_select(runs, task, a))}, {b} {len(_select(runs, task, b))} seeds"
    if first is None:
        text = f"{a}'s mean never falls below {b}'s up to {int(grid[-1])} steps ({n})"
    elif stays is None:
        text = f"first below at {first} steps, above again by the end ({n})"
    else:
        text = (
            f"first below at {first} steps; below from {stays} steps to the end "
            f"({int(grid[-1])}) ({n})"
        )
    return {"first_below": first, "below_from": stays, "last_step": int(grid[-1]), "text": text}


# ----------------------------------------------------------------------------------- the report
def _f(x: float | None, digits: int = 3) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def headline_stat(runs: Sequence[RunRecord], task: str, method: str, ground: str = "W1") -> Stat:
    """10-episode distances of each run's :func:`headline_key` body (one rule for all)."""
    values = []
    for r in _select(runs, task, method):
        body = ((_recommendation(r) or {}).get("bodies") or {}).get(headline_key(r), {})
        if ground in body:
            values.append(float(body[ground]["distance_stacked"]))
    return Stat(values)


def claims(runs: Sequence[RunRecord]) -> list[dict[str, str]]:
    """Each cheetah claim of the paper: what the runs show and the verdict, every run scored
    on the same rule (:func:`headline_key`), with BO's two bodies side by side."""

    def per_body(task: str, methods: Sequence[str], label: str) -> str:
        adaptive = [m for m in methods if get_method(m).adapts_morphology]
        return "; ".join(f"{m} {eval_stat(runs, task, m, 'W1', label).text()}" for m in adaptive)

    def cols(task: str, methods: Sequence[str]) -> dict[str, str]:
        return {
            "W1": "; ".join(f"{m} {headline_stat(runs, task, m).text()}" for m in methods),
            "box": per_body(task, methods, "box"),
            "tried": per_body(task, methods, "tried"),
            "W2sq": "; ".join(
                f"{m} {headline_stat(runs, task, m, 'W2sq').text()}" for m in methods
            ),
        }

    out = []
    a, b = headline_stat(runs, "cheetah-2to3", "coil"), headline_stat(runs, "cheetah-2to3", "sail")
    out.append(
        {
            "claim": "2to3: coil ends well below sail (Fig. 5a)",
            **cols("cheetah-2to3", ("coil", "sail")),
            "verdict": below_verdict(a, b),
        }
    )
    out.append(_shin_foot_claim(runs))
    methods = ("coil", "sail", "gail")
    stats = [headline_stat(runs, "cheetah-3to2", m) for m in methods]
    out.append(
        {
            "claim": "3to2: all methods end even (Fig. 5b)",
            **cols("cheetah-3to2", methods),
            "verdict": even_verdict(stats),
        }
    )
    sail, gail = stats[1], stats[2]
    out.append(
        {
            "claim": "3to2 without adaptation: sail beats gail (Fig. 4)",
            **cols("cheetah-3to2", ("sail", "gail")),
            "verdict": below_verdict(sail, gail),
        }
    )
    return out


def _shin_foot_claim(runs: Sequence[RunRecord]) -> dict[str, str]:
    """Fig. 8's claim on the body the rule picks for each 2to3 coil seed."""
    space = task_space("cheetah-2to3")
    defaults = dict(zip(space.names, space.defaults, strict=True))
    legs = []
    seeds = []
    for r in _select(runs, "cheetah-2to3", "coil"):
        body = ((_recommendation(r) or {}).get("bodies") or {}).get(headline_key(r), {})
        ratios = near_zero_legs(body.get("xi") or r.summary["best_morphology"], defaults)
        legs.append(ratios)
        seeds.append(f"s{r.seed}: back {ratios['b']:.2f}, front {ratios['f']:.2f}")
    return {
        "claim": "2to3: every coil seed drives one of shin/foot toward zero (Fig. 8)",
        "W1": "min(shin, foot) / default of the body the rule picks, per leg: "
        + ("; ".join(seeds) or "no finished seed"),
        "box": "",
        "tried": "",
        "W2sq": "",
        "verdict": shin_foot_verdict(legs),
    }


def run_rows(runs: Sequence[RunRecord]) -> list[str]:
    lines = [
        "| run | steps | wall (min) | W₁ final (run, 5 ep.) | W₁ reported (10 ep.) | "
        "W₂² reported (10 ep.) | W₁ tried (10 ep.) | W₂² tried (10 ep.) | "
        "W₁ default body (10 ep.) | observations |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in sorted(runs, key=lambda r: (r.task, r.method, r.seed)):
        rec = _recommendation(r) or {}
        bodies = rec.get("bodies", {})
        rep, tried = bodies.get(reported_key(r), {}), bodies.get("tried", {})
        default = bodies.get("default", {})

        def d(body: dict[str, Any], key: str) -> str:
            return _f(body[key]["distance_stacked"]) if key in body else "—"

        s = r.summary
        lines.append(
            f"| {r.task} {r.method} s{r.seed} | {s['steps']} | {s['wall_s'] / 60:.1f} | "
            f"{_f(s['final_distance'])} | {d(rep, 'W1')} | {d(rep, 'W2sq')} | {d(tried, 'W1')} | "
            f"{d(tried, 'W2sq')} | {d(default, 'W1')} | "
            f"{rec.get('observations', s.get('morphologies', '—'))} |"
        )
    return lines


def recommendation_rows(runs: Sequence[RunRecord]) -> list[str]:
    """Box against tried body per coil run (``recommendation.json``), 10 episodes each."""
    lines = [
        "| run | observations | W₁ box | W₁ tried | W₂² box | W₂² tried | tried body (index, y) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in sorted(runs, key=lambda r: (r.task, r.seed)):
        rec = _recommendation(r)
        if reported_key(r) not in ("box", "tried"):
            continue
        if rec is None or "tried" not in rec["bodies"]:
            lines.append(f"| {r.task} {r.method} s{r.seed} | — | not evaluated yet | | | | |")
            continue
        box, tried = rec["bodies"]["box"], rec["bodies"]["tried"]

        def d(body: dict[str, Any], key: str) -> str:
            return _f(body[key]["distance_stacked"])

        lines.append(
            f"| {r.task} {r.method} s{r.seed} | {rec['observations']} | {d(box, 'W1')} | "
            f"{d(tried, 'W1')} | {d(box, 'W2sq')} | {d(tried, 'W2sq')} | "
            f"{tried['index']}, {_f(tried['y'])} |"
        )
    return lines


def write_report(
    rep: Any,
    specs: Sequence[RunSpec],
    sched: dict[str, Any],
    docs: Path,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Figures into ``docs/`` and the claims table ``docs.md`` (beside the folder)."""
    runs, missing = finished_runs(specs)
    figures = (
        distance_figures(runs, docs)
        + morphology_figures(runs, docs)
        + diagnostics_figures(runs, docs, runs_folder(specs))
    )
    cross = crossover(runs)
    table = docs.with_suffix(".md")
    videos = sorted(docs.glob("*.gif")) + sorted(docs.glob("*.mp4"))  # coil video's output
    text = render(
        rep,
        specs,
        sched,
        runs,
        missing,
        cross,
        [p.relative_to(docs.parent) for p in figures],
        [p.relative_to(docs.parent) for p in videos],
    )
    table.parent.mkdir(parents=True, exist_ok=True)
    table.write_text(text)
    for p in figures:
        log(f"figure: {p}")
    log(f"claims table: {table}")
    if missing:
        log(f"missing (not finished): {', '.join(str(s.dir) for s in missing)}")
    return {
        "finished": [str(r.path) for r in runs],
        "missing": [str(s.dir) for s in missing],
        "figures": [str(p) for p in figures],
        "table": str(table),
        "crossover": cross,
    }


def render(
    rep: Any,
    specs: Sequence[RunSpec],
    sched: dict[str, Any],
    runs: Sequence[RunRecord],
    missing: Sequence[RunSpec],
    cross: dict[str, Any],
    figures: Sequence[Path],
    videos: Sequence[Path] = (),
) -> str:
    """``reproduction.md``: how to regenerate it, the claims, the runs, the schedule, figures
    and the videos found beside them (``coil video`` renders those; they are not regenerated)."""
    lines = [
        *_header_lines(rep, specs, len(runs), missing),
        *_claims_lines(runs, cross),
        *_demonstrator_lines(specs),
        *_discriminator_lines(runs),
        *_runs_lines(runs),
        *_schedule_lines(sched),
        "## Figures",
        "",
        *[f"![{p.stem}]({p})" for p in figures],
        "",
    ]
    if videos:
        lines += [
            "## Videos",
            "",
            "Rendered by `coil video RUN` from a run directory that still had its policy "
            "(the committed runs do not), so not regenerated by this command.",
            "",
            *[f"![{p.stem}]({p})" if p.suffix == ".gif" else f"- [{p.name}]({p})" for p in videos],
            "",
        ]
    return "\n".join(lines)


def _header_lines(
    rep: Any, specs: Sequence[RunSpec], finished: int, missing: Sequence[RunSpec]
) -> list[str]:
    out_dir = runs_folder(specs) or Path("OUT")
    unfinished = ", ".join(f"`{_rel(s.dir, out_dir)}`" for s in missing)
    return [
        f"# Reproduction: {rep.name} (issue 16)",
        "",
        "Generated by `coil reproduce " + rep.name + "` (do not edit by hand). Regenerate "
        "(figures and this table only, no training):",
        "",
        "```bash",
        f"coil reproduce {rep.name} --figures-only --out {out_dir}",
        "```",
        "",
        f"Finished runs: {finished} of {len(specs)}."
        + (f" Missing (not finished): {unfinished}" if missing else ""),
        "",
    ]


def _claims_lines(runs: Sequence[RunRecord], cross: dict[str, Any]) -> list[str]:
    lines = [
        "## Claims",
        "",
        "Mean ± std (population) over the finished seeds of 10 deterministic episodes of each "
        "run's final policy (`recommendation.json`), all frames stacked. One rule for every "
        "run: the body the README's default rule picks (BO's `auto`: its GP-mean minimiser over "
        "the box from 10 observations per parameter on, else its best tried body — the tried "
        "body for every run here), whatever rule the run reported with; the verdict is on it. "
        "BO's two bodies side by side for every seed: *box* and *tried*. W₁: Euclidean ground "
        "cost, the paper's definition; W₂²: the squared-Euclidean cost the authors' code "
        "reported. (Each run's own last evaluation, 5 episodes on the body its rule reported, "
        "is in the runs table.)",
        "",
        "| claim | W₁ (rule: auto) | W₁ box | W₁ tried | W₂² (rule: auto) | verdict |",
        "|---|---|---|---|---|---|",
    ]
    for c in claims(runs):
        lines.append(
            f"| {c['claim']} | {c['W1']} | {c['box']} | {c['tried']} | {c['W2sq']} | "
            f"{c['verdict']} |"
        )
    baselines = []  # per task: its demonstrations' W₁ and W₂² (the first run that has them)
    for task in sorted({r.task for r in runs}):
        chosen = [r for r in _select(runs, task) if math.isfinite(r.baseline)]
        recs = [rec for r in _select(runs, task) if (rec := _recommendation(r))]
        w1 = f"{chosen[0].baseline:.3f}" if chosen else "—"
        w2 = f"{recs[0]['baseline']['W2sq']:.4f}" if recs else "—"
        baselines.append(f"{task} W₁ {w1}, W₂² {w2}")
    lines += [
        "",
        "Verdicts: *A well below B* holds when mean_A + std_A < mean_B − std_B and does not hold "
        f"when mean_A ≥ mean_B; *even* holds when the means' range is at most the largest std; "
        f"*shin/foot toward zero* holds when every seed has min(shin, foot) < {NEAR_ZERO} × "
        "default in both legs. Fewer than 3 finished seeds per method: not decidable yet.",
        "",
        f"Demonstrations baseline (between demonstration episodes): {'; '.join(baselines) or '—'}.",
        "",
        f"**Where coil overtakes sail on 2to3** (mean over finished seeds, per evaluation): "
        f"{cross['text']}.",
        "",
        "**The cost of the body search** (W₁, 10 episodes on the default body, the one the "
        "baselines train on): "
        + "; ".join(
            f"{task}: coil's final policy {eval_stat(runs, task, 'coil', 'W1', 'default').text()}"
            f", sail's {eval_stat(runs, task, 'sail', 'W1', 'default').text()}"
            for task in ("cheetah-2to3", "cheetah-3to2")
        )
        + ". Where coil's policy does as well as sail's here but worse on the body it reports, "
        "the body search chose a worse body; where it does worse here too, its policy paid "
        "for being trained on many bodies.",
        "",
    ]
    return lines


def _demonstrator_lines(specs: Sequence[RunSpec]) -> list[str]:
    """The demonstrator's own policy on the imitator (``coil.reproduce.demonstrator_check``),
    where ``coil reproduce`` computed it into the run folder."""
    from coil.reproduce.spec import read_demonstrator_check

    lines = []
    for task in sorted({s.task for s in specs}):
        check = read_demonstrator_check(runs_folder(specs), task)
        if check is None:
            continue
        own, default = check["bodies"]["demonstrator"], check["bodies"]["default"]
        lines += [
            f"**The demonstrator's own policy on the imitator** ({task}; its expert "
            f"`{check['policy']}` drives the imitator through the joints both have, the "
            f"others passive; {check['episodes']} episodes): W₁ "
            f"{_f(own['W1']['distance_stacked'])} (W₂² {_f(own['W2sq']['distance_stacked'], 4)}"
            f") on the demonstrator's body (the imitator's extra segments at ~0), "
            f"{_f(default['W1']['distance_stacked'])} (W₂² "
            f"{_f(default['W2sq']['distance_stacked'], 4)}) on the imitator's default body; "
            f"demonstrations baseline {_f(check['baseline_W1'])}. What a perfect co-imitation "
            "could reach here, and how much the body alone is worth to this gait.",
            "",
        ]
    return lines


def discriminator_stats(run: RunRecord) -> dict[str, float] | None:
    """A GAIL run's discriminator over its logged updates (``losses.csv``): the lowest and mean
    accuracy, the mean reward of the replay batches, and the reward a perfectly separated
    imitator gets at the smoothed labels' optimum, log(agent_label / expert_label)."""
    from coil.results.plots import _read_csv
    from coil.runs.rundir import RunDir

    if run.method != "gail":
        return None
    losses = _read_csv(run.path / "losses.csv")
    accuracy = losses.get("rewarder_disc_accuracy", np.array([]))
    logged = np.isfinite(accuracy)
    if not logged.any():
        return None
    reward = losses.get("sac_reward_mean", np.full(len(accuracy), math.nan))[logged]
    reward = reward[np.isfinite(reward)]  # none yet while SAC waits for the warm-up
    labels = RunDir(run.path).config().rewarder_options()
    return {
        "updates_logged": int(logged.sum()),
        "accuracy_min": float(accuracy[logged].min()),
        "accuracy_mean": float(accuracy[logged].mean()),
        "reward_mean": float(reward.mean()) if reward.size else math.nan,
        "separated_reward": math.log(labels["agent_label"] / labels["expert_label"]),
    }


def _discriminator_lines(runs: Sequence[RunRecord]) -> list[str]:
    """GAIL's discriminator per run: saturated (accuracy 1, reward at the separated optimum) means
    its reward carries next to no signal for the policy."""
    per_run = [(r, s) for r in runs if (s := discriminator_stats(r)) is not None]
    if not per_run:
        return []
    parts = [
        f"{r.task} s{r.seed}: accuracy min {s['accuracy_min']:.3f} / mean "
        f"{s['accuracy_mean']:.3f} over {s['updates_logged']} logged updates, mean reward "
        f"{_f(s['reward_mean'])}"
        for r, s in per_run
    ]
    optimum = per_run[0][1]["separated_reward"]
    return [
        "**GAIL's discriminator** (`losses.csv`): " + "; ".join(parts) + ". A discriminator "
        f"that separates the imitator perfectly gives it the reward log(agent label / expert "
        f"label) = {optimum:.3f} at the smoothed labels' optimum: where the mean reward sits "
        "there, GAIL's reward tells the policy next to nothing.",
        "",
    ]


def _runs_lines(runs: Sequence[RunRecord]) -> list[str]:
    return [
        "## Runs",
        "",
        *run_rows(runs),
        "",
        "Reported body: what the run reports (`summary.json`) — for coil BO's GP-mean "
        "minimiser over the box in runs started before the `bo.recommend` option (the paper's "
        "rule), else its rule's choice; the default body for sail and gail. Tried: the tried "
        'body with the lowest GP mean (`coil.morpho.bo`, `recommend="tried"`).',
        "",
        "## Recommended body: box against tried (coil runs)",
        "",
        "The same final policy, 10 deterministic episodes on each body. Box: BO's GP-mean "
        "minimiser over the box (what the run reports). Tried: the tried body with the lowest GP "
        "mean (the GP refitted on `morphologies.csv`).",
        "",
        *recommendation_rows(runs),
        "",
    ]


def _schedule_lines(sched: dict[str, Any]) -> list[str]:
    return [
        "## Schedule (the same for every run)",
        "",
        f"`{sched['config_file']}`; everything else the defaults (the paper's).",
        "",
        "| setting | here | paper |",
        "|---|---|---|",
        *[f"| `{k}` | {v} | {sched['paper'][k]} |" for k, v in sched["settings"].items()],
        "",
        "Deviations: " + ", ".join(f"`{d['setting']}`" for d in sched["deviations"]) + ".",
        "",
    ]


def _rel(path: Path, root: Path) -> str:
    try:
        return str(path.relative_to(root))
    except ValueError:
        return str(path)
