"""The terminal bar fits its terminal: the training episode's distance comes first and ξ is cut
to keep a 120-column line whole, a terminal of width 0 gets plain lines, and what the bar and the
closing report show say which distance they are (a training episode's, the final evaluation's)."""

from __future__ import annotations

import io
from types import SimpleNamespace

from coil.cli.report import print_report
from coil.train.callbacks import ProgressBar
from coil.train.loop import CoImitation


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _loop(n_params: int) -> SimpleNamespace:
    """What the bar reads of a co-imitation run on a robot of ``n_params`` parameters."""
    loop = SimpleNamespace(
        title="coil my-robot::my-robot.toml",
        total_steps=100_000,
        state=SimpleNamespace(steps=0, episodes=0, xi=[0.123456 + i for i in range(n_params)]),
    )
    loop.episode_note = lambda row: CoImitation.episode_note(loop, row)
    return loop


def _run(bar: ProgressBar, loop: SimpleNamespace) -> None:
    bar.on_run_start(loop)
    for episode in range(1, 4):
        for _ in range(1000):
            loop.state.steps += 1
            bar.on_step(loop)
        loop.state.episodes = episode
        bar.on_episode(loop, {"episode": episode, "distance": 0.51234})
    bar.on_close(loop)


def test_at_120_columns_the_distance_shows_and_xi_is_cut():
    stream, loop = Terminal(), _loop(n_params=24)
    _run(ProgressBar(stream=stream, columns=120), loop)
    drawn = [d.strip("\n") for d in stream.getvalue().split("\r") if "train dist" in d]
    assert drawn, stream.getvalue()
    for line in drawn:
        assert len(line.rstrip()) <= 120, (len(line), line)
        assert "train dist 0.512 ep 3" in line or "ep 1" in line or "ep 2" in line, line
        assert "…" in line  # 24 parameters do not fit: ξ is cut
    assert "%|" in drawn[-1]  # the bar itself is still there
    # a wide terminal shows the whole body
    stream, loop = Terminal(), _loop(n_params=24)
    _run(ProgressBar(stream=stream, columns=400), loop)
    assert " 22 23]" in stream.getvalue()


def test_a_terminal_of_width_0_gets_plain_lines():
    stream, loop = Terminal(), _loop(n_params=3)
    _run(ProgressBar(stream=stream, columns=0), loop)
    text = stream.getvalue()
    assert "\r" not in text
    assert text.startswith("coil my-robot::my-robot.toml: step 3000/100000 (3.0 %), episode 3")
    assert "last training episode's distance 0.512" in text


def test_the_closing_report_names_the_final_evaluation_and_a_loose_baseline(capsys):
    summary = {
        "steps": 1000, "episodes": 10, "morphologies": 1, "method": "sail",
        "best_morphology": {"hip": 0.2}, "final_distance": 1.390,
        "demonstrations_baseline": 1.469, "ground": "euclidean", "position_features": "pos_norm",
    }  # fmt: skip
    print_report(summary, "runs/ant", 60.0)
    out = capsys.readouterr().out
    assert "final evaluation's distance to the demonstrations" in out and "1.3900" in out
    assert "below the demonstrations baseline (1.3900 < 1.4690)" in out
    assert "not mean the imitator is better than its demonstrator" in out
    print_report({**summary, "final_distance": 1.5}, "runs/ant", 60.0)
    assert "below the demonstrations baseline" not in capsys.readouterr().out


def test_a_long_title_shrinks_the_eta_before_the_distance_is_cut():
    stream, loop = Terminal(), _loop(n_params=12)
    loop.title = "coil ::/home/someone/robots/examples/ant/ant.toml"  # 49 columns
    _run(ProgressBar(stream=stream, columns=120), loop)
    last = [d for d in stream.getvalue().split("\r") if "%|" in d][-1].strip("\n")
    assert len(last) <= 120 and "train dist 0.512" in last, last


def test_a_body_file_run_is_titled_by_its_robot():
    loop = SimpleNamespace(
        config=SimpleNamespace(method="coil", task="::/home/someone/robots/ant.toml"),
        env=SimpleNamespace(unwrapped=SimpleNamespace(robot=SimpleNamespace(name="ant"))),
    )
    assert CoImitation.title.fget(loop) == "coil ant"
    loop.config.task = "cheetah-2to3"
    assert CoImitation.title.fget(loop) == "coil cheetah-2to3"
