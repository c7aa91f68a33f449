"""The figures say what they show (issue 23, item 2): fig5.png draws the swept values and marks
runs that hit max_steps; by_parameter.png is a grid of named parameters without seeds and one
legend; cycle_lambda.png keeps one colour per policy and says what N and its two curves are;
estimate.png puts metres and slopes on axes of their own. (fig9/fig11's insertion goal:
tests/test_failure_paths_model.py and tests/test_robot_cell.py.)"""

import json
import os

import numpy as np
import pytest

from conftest import DIAGRAMS, scenario_path
from partial_servo.campaign import load_campaign
from partial_servo.campaign.sweep import FIG5_LAMBDAS, fig5_rows, parse_values, run_sweep
from partial_servo.pipeline import run
from partial_servo.report.analysis_figures import plot_cycle_lambda
from partial_servo.report.campaign_report import plot_by_parameter
from partial_servo.report.outputs import plot_sweep_rows
from partial_servo.report.plotting import plot_estimate
from partial_servo.scenario import load_scenario


def _row_names(fig):
    """The first line of each row's name (the image-error panels' y labels)."""
    return [ax.get_ylabel().split("\n")[0] for ax in fig.axes[0::3]]


def _end_marks(ax):
    return [line for line in ax.lines if line.get_marker() == "X"]


def test_fig5_draws_the_swept_values_and_marks_the_runs_that_hit_max_steps():
    values = parse_values("0.1,0.3,0.5")
    # At 60 steps lam = 0.1 (68 steps to converge) and 0.5 (98) stop at max_steps; 0.3 converges (26).
    records = run_sweep(scenario_path("point_2d.yaml"), "controller.lam", values, ["stop.max_steps=60"], progress=False)
    assert [r.converged for r in records] == [False, True, False]
    rows = [records[index] for index in fig5_rows(values)]
    fig = plot_sweep_rows("controller.lam", values, rows)
    assert _row_names(fig) == ["lam = 0.1", "lam = 0.3", "lam = 0.5"]
    names = [ax.get_ylabel() for ax in fig.axes[0::3]]
    assert ["hit max_steps" in name for name in names] == [True, False, True]
    for row, hit in zip(np.reshape(fig.axes, (-1, 3)), [True, False, True]):
        assert len(_end_marks(row[0])) == hit and len(_end_marks(row[2])) == hit  # image error and path
    (legend,) = fig.legends
    assert legend.get_title().get_text() == "rows: lam = 0.1, 0.3, 0.5 (every value of sweep.csv)"
    labels = [text.get_text() for text in legend.get_texts()]
    assert sum("max_steps = 60 (not converged)" in label for label in labels) == 1


def test_fig5_rows_are_values_of_the_sweep():
    assert fig5_rows([0.1, 0.3, 0.5]) == [0, 1, 2]
    assert fig5_rows([0.5, 0.1, 0.5, 0.3]) == [0, 1, 3]  # a repeated value once, in the sweep's order
    paper = parse_values("0.05:0.95:0.05")
    assert [paper[i] for i in fig5_rows(paper)] == sorted(FIG5_LAMBDAS)
    values = parse_values("0.11:1.01:0.1")  # ten values, none of the paper's four
    chosen = [values[i] for i in fig5_rows(values)]
    assert len(chosen) == 4 and chosen[0] == min(values) and chosen[-1] == max(values)
    assert set(chosen) <= set(values)


def _campaign_rows(campaign, variants, trials=30):
    rows = {}
    for v, name in enumerate(variants):
        rows[name] = [
            {
                **{path: json.dumps(value) for path, value in campaign.draws(trial).items()},
                "status": "ok",
                "converged": "1" if (trial + v) % 4 else "0",
                "looks": str(10 + trial % 7 + 5 * v),
            }
            for trial in range(trials)
        ]
    return rows


def test_by_parameter_is_a_grid_of_named_parameters_without_seeds_and_one_legend():
    campaign = load_campaign(os.path.join(DIAGRAMS, "campaigns", "rod_3d_policies.yaml"), trials=30)
    fig = plot_by_parameter(campaign, _campaign_rows(campaign, campaign.variants))
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert titles == [
        "task.p0 X [m]",
        "task.p0 Y [m]",
        "task.p0 Z [m]",
        "task.p0 dalpha",
        "task.p0 dbeta",
        "camera.theta0",
        "calibration.r_error",
        "calibration.f_error",
    ]
    names = " ".join(ax.get_title() + ax.get_xlabel() for ax in fig.axes)
    assert "seed" not in names and "[0]" not in names
    assert len(fig.axes) == 2 * len(titles)  # a success-rate and a looks panel per parameter
    width, height = fig.get_size_inches()
    assert width <= 13.0 and height <= 12.0 and width / height < 2.0  # 3 columns, 3 rows: not a strip
    (legend,) = fig.legends
    assert [text.get_text() for text in legend.get_texts()] == list(campaign.variants)
    assert all(ax.get_legend() is None for ax in fig.axes)
    colours = {}
    for ax in fig.axes:
        for line in ax.lines:
            colours.setdefault(line.get_label(), set()).add(line.get_color())
    assert set(colours) == set(campaign.variants) and all(len(c) == 1 for c in colours.values())
    fig.canvas.draw()
    for ax in fig.axes:  # readable ticks: a few per axis
        assert len([t for t in ax.get_xticklabels() if t.get_text()]) <= 6


def _cycle(policies, steps=40):
    lam = [0.1, 0.5, 1.0, 1.9, 2.1]
    curve = {name: list(0.9 + 0.01 * i + 0.02 * np.arange(5)) for i, name in enumerate(policies)}
    return {"steps": steps, "lam": lam, "against_lam": curve, "decay_along_run_against_lam": curve}


def test_cycle_lambda_keeps_one_colour_per_policy_and_says_what_it_shows():
    cycles = {
        "2-D point task": _cycle(("paper", "fixed_rotation", "static")),
        "3-D rod task": _cycle(("paper", "time_sharing", "fixed_rotation", "static")),
    }
    fig = plot_cycle_lambda(cycles)
    colours = {}
    for ax in fig.axes:
        for line in ax.lines:
            if line.get_label().startswith("_"):
                continue
            policy = line.get_label().split(",")[0]
            colours.setdefault(policy, set()).add(line.get_color())
    assert set(colours) == {"paper", "time_sharing", "fixed_rotation", "static"}
    assert all(len(c) == 1 for c in colours.values()), colours
    assert len({next(iter(c)) for c in colours.values()}) == 4
    assert [ax.get_title() for ax in fig.axes] == [f"{task}: N = 40 steps of the camera cycle" for task in cycles]
    assert "N camera angles" in fig.get_suptitle()
    texts = " ".join(text.get_text() for legend in fig.legends for text in legend.get_texts())
    assert "worst case: rho(A_N-1 ... A_0)^(1/N)" in texts and "slowest direction" in texts
    assert "along its own run: (|A_N-1 ... A_0 p0| / |p0|)^(1/N)" in texts and "task.p0" in texts


@pytest.mark.parametrize("name, panels", [("rod_3d_fewest_looks.yaml", 3), ("point_2d_fewest_looks.yaml", 2)])
def test_estimate_puts_metres_and_slopes_on_their_own_axes(name, panels):
    fig = plot_estimate(run(load_scenario(scenario_path(name))))
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert len(labels) == panels
    assert "[m]" in labels[0] and "slope" not in labels[0]
    if panels == 3:
        assert "slope" in labels[1] and "[1]" in labels[1] and "[m]" not in labels[1]
    assert "[tolerance^2]" in labels[-1]
    fig.canvas.draw()
    steps = fig.axes[-1].get_xticks()
    assert np.all(steps == np.round(steps))


def test_log_axes_are_labelled_in_plain_text_without_mathtext():
    from partial_servo.report.canvas import _power_of_ten, plain_log_labels, subplots

    assert (
        _power_of_ten(1e-3) == "10\u207b\u00b3"
        and _power_of_ten(100.0) == "10\u00b2"
        and _power_of_ten(1.0) == "10\u2070"
    )
    assert _power_of_ten(0.002) == "0.002" and _power_of_ten(0.0) == ""
    fig, (wide, narrow) = subplots(2, 1)
    wide.semilogy([0, 1], [1e-6, 1.0])  # six decades: no minor ticks
    narrow.semilogy([0, 1], [2e-3, 5e-3])  # within one decade: its minor ticks labelled
    for ax in (wide, narrow):
        plain_log_labels(ax)
    fig.canvas.draw()
    labels = [t.get_text() for ax in (wide, narrow) for t in ax.get_yticklabels(which="both") if t.get_text()]
    assert labels and not any("$" in text for text in labels)
    assert "10\u207b\u2076" in [t.get_text() for t in wide.get_yticklabels()]
    assert wide.yaxis.get_minorticklocs().size == 0
    assert {"0.002", "0.003", "0.004", "0.005"} <= {t.get_text() for t in narrow.get_yticklabels(which="minor")}


# The fork tests run in a fresh interpreter: the test runner's own threads (tqdm's monitor, a
# Dask loop of an earlier test) rule the fork out in this one (figure_writer.can_fork).
_FORKED = r"""
import json, os, sys
import numpy as np
from partial_servo.report.canvas import subplots
from partial_servo.report.figure_writer import can_fork, write_figures

out, processes, fail_in_child = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
parent = os.getpid()

def make(stem, k):
    if fail_in_child and os.getpid() != parent:
        os._exit(fail_in_child)
    with open(os.path.join(out, stem + ".pid"), "w") as stream:
        stream.write(str(os.getpid()))
    fig, ax = subplots(figsize=(3, 2))
    ax.plot(np.arange(20.0), np.sin(np.arange(20.0) * k))
    ax.set_title(stem)
    return fig

makers = {f"figure_{k}": (lambda stem=f"figure_{k}", k=k: make(stem, k)) for k in range(4)}
paths = write_figures(makers, out, processes=processes)
print(json.dumps({"can_fork": can_fork(), "parent": parent, "paths": [os.path.basename(p) for p in paths]}))
"""


def _write_in_a_fresh_interpreter(out, processes, fail_in_child=0, stale=False):
    """Four small figures written by ``write_figures`` in a new interpreter; each maker notes
    the process that made it (``<stem>.pid``) and, with ``fail_in_child``, a forked process
    leaves at once with that status. Returns the script's report (can_fork, parent, paths)."""
    import subprocess
    import sys

    out.mkdir()
    if stale:  # an earlier run's files in the folder
        for k in range(4):
            (out / f"figure_{k}.png").write_bytes(b"stale")
    done = subprocess.run(
        [sys.executable, "-c", _FORKED, str(out), str(processes), str(fail_in_child)],
        capture_output=True,
        text=True,
        check=True,
    )
    report = json.loads(done.stdout)
    if not report["can_fork"]:
        pytest.skip(f"a fresh interpreter cannot fork the figure writer here ({os.cpu_count()} CPUs)")
    return report


def _pids(folder):
    return {int((folder / f"figure_{k}.pid").read_text()) for k in range(4)}


def test_figures_drawn_in_two_processes_are_the_files_drawn_in_one(tmp_path):
    one = _write_in_a_fresh_interpreter(tmp_path / "one", processes=1)
    two = _write_in_a_fresh_interpreter(tmp_path / "two", processes=2)
    assert two["paths"] == [f"figure_{k}.png" for k in range(4)]
    for k in range(4):
        assert (tmp_path / "one" / f"figure_{k}.png").read_bytes() == (
            tmp_path / "two" / f"figure_{k}.png"
        ).read_bytes()
    assert _pids(tmp_path / "one") == {one["parent"]}
    pids = _pids(tmp_path / "two")
    assert len(pids) == 2 and two["parent"] in pids  # both processes drew
    assert not list((tmp_path / "two").glob("*.part"))


def test_figures_a_failed_child_took_are_drawn_by_this_process(tmp_path):
    report = _write_in_a_fresh_interpreter(tmp_path / "out", processes=2, fail_in_child=3)
    for k in range(4):
        assert (tmp_path / "out" / f"figure_{k}.png").stat().st_size > 0
    assert _pids(tmp_path / "out") == {report["parent"]}
    assert not list((tmp_path / "out").glob("*.part"))


def test_an_earlier_runs_files_are_not_taken_for_the_failed_childs(tmp_path):
    report = _write_in_a_fresh_interpreter(tmp_path / "out", processes=2, fail_in_child=3, stale=True)
    for k in range(4):
        assert (tmp_path / "out" / f"figure_{k}.png").read_bytes() != b"stale"
    assert _pids(tmp_path / "out") == {report["parent"]}


def test_a_figure_that_fails_raises_here_and_leaves_no_part_file(tmp_path):
    from partial_servo.report.figure_writer import write_figures

    def broken():
        raise ValueError("no data to draw")

    from partial_servo.report.canvas import subplots

    makers = {"fine": lambda: subplots(figsize=(3, 2))[0], "broken": broken}
    with pytest.raises(ValueError, match="no data to draw"):
        write_figures(makers, str(tmp_path), processes=2)
    assert not list(tmp_path.glob("*.part"))


def test_the_kinematic_run_figures_are_made_only_when_called():
    from partial_servo.report.outputs import figure_makers, figures

    record = run(load_scenario(scenario_path("rod_3d.yaml")))
    makers, lazy = figure_makers(record)
    assert lazy and list(makers) == ["image_error", "camera_angle", "path", "subtask_errors"]
    assert all(callable(make) for make in makers.values())
    made = figures(record)
    assert list(made) == list(makers) and all(hasattr(fig, "savefig") for fig in made.values())


# The figure process of `simulate` (figure_writer.FigureProcess), in a fresh interpreter as above:
# started before the run, it draws the run's figures from the record's plain-data view.
_EARLY = r"""
import json, os, sys
from partial_servo.report.figure_writer import FIGURE_VIEWS, FigureProcess, can_fork

out, scenario, hook = sys.argv[1], sys.argv[2], sys.argv[3]
if hook:  # a hook the process fails on, drawn from the kinematic view
    FIGURE_VIEWS[hook] = FIGURE_VIEWS["partial_servo.report.plotting:run_figure_makers"]
figures = FigureProcess.start()
if figures is None:
    print(json.dumps({"can_fork": can_fork()}))
    sys.exit(0)
pid = figures.pid
from partial_servo.pipeline import run
from partial_servo.scenario import load_scenario

record = run(load_scenario(scenario))
hook = hook or record.scenario.kind.figures
paths = figures.draw(hook, record, out)
figures.close()
try:
    os.kill(pid, 0)
    alive = True
except ProcessLookupError:
    alive = False
matplotlib_here = "matplotlib.figure" in sys.modules
from partial_servo.report.figure_writer import write_figures
from partial_servo.report.outputs import figure_makers

here = os.path.join(out, "here")
os.mkdir(here)
write_figures(figure_makers(record)[0], here, processes=1)
print(json.dumps({"can_fork": True, "paths": paths and [os.path.basename(p) for p in paths],
                  "alive": alive, "matplotlib_here": matplotlib_here}))
"""


def _early(tmp_path, scenario, hook=""):
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-c", _EARLY, str(tmp_path), scenario_path(scenario), hook],
        capture_output=True,
        text=True,
        check=True,
    )
    report = json.loads(done.stdout.splitlines()[-1])
    if not report["can_fork"]:
        pytest.skip(f"a fresh interpreter cannot fork the figure process here ({os.cpu_count()} CPUs)")
    return report


@pytest.mark.parametrize(
    "scenario", ["rod_3d.yaml", "point_2d.yaml", "stereo_occluded.yaml", "rod_3d_fewest_looks.yaml"]
)
def test_the_figure_process_draws_the_files_this_process_draws(tmp_path, scenario):
    report = _early(tmp_path, scenario)
    assert report["paths"], "the figure process did not draw"
    assert not report["matplotlib_here"]  # drawn there, from the view alone
    assert not report["alive"]
    here = sorted(p.name for p in (tmp_path / "here").glob("*.png"))
    assert sorted(report["paths"]) == here
    for name in here:
        assert (tmp_path / name).read_bytes() == (tmp_path / "here" / name).read_bytes(), name
    assert not list(tmp_path.glob("*.part"))


def test_a_figure_process_that_fails_draws_nothing_and_is_gone(tmp_path):
    # A hook the process cannot resolve: it leaves with 1, draw() says so (the caller draws).
    report = _early(tmp_path, "rod_3d.yaml", hook="partial_servo.report.figure_view:no_such_hook")
    assert report["paths"] is None and not report["alive"]
    assert not list(tmp_path.glob("*.png")) and not list(tmp_path.glob("*.part"))


def test_the_figure_view_pickles_without_pydrake(tmp_path):
    import pickle
    import subprocess
    import sys

    from partial_servo.report.figure_view import figure_view

    record = run(load_scenario(scenario_path("rod_3d_fewest_looks.yaml")))
    (tmp_path / "view.pkl").write_bytes(pickle.dumps(figure_view(record)))
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            "import pickle, sys; view = pickle.load(open(sys.argv[1], 'rb')); "
            "print(view.scenario.task.maths.pose_labels, 'pydrake' in sys.modules, "
            "'partial_servo.maths' in sys.modules)",
            str(tmp_path / "view.pkl"),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert done.stdout.split(") ")[1].split() == ["False", "False"]
