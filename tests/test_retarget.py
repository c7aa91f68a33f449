"""A campaign's trial process reuses the cell's diagram (pipeline.DiagramReuse, cell/retarget.py):
the trajectories are those of a diagram built for each trial, bit for bit."""

import contextlib
import os

import numpy as np
import pytest

from conftest import ROOT
from partial_servo.campaign.spec import load_campaign
from partial_servo.campaign.trial import reuse_key
from partial_servo.pipeline import DiagramReuse, run
from partial_servo.scenario import ScenarioError, load_scenario, variant

TIGHT = os.path.join(ROOT, "diagrams", "campaigns", "insertion_tight.yaml")
CELLS = os.path.join(ROOT, "diagrams", "campaigns", "insertion.yaml")


def _quiet_run(scenario, reuse=None):
    with contextlib.redirect_stderr(open(os.devnull, "w")):
        return run(scenario, progress=False, reuse=reuse)


def _same_run(one, two):
    for name in ("pose", "theta", "image_error", "valid", "move", "camera_step"):
        assert np.array_equal(getattr(one, name), getattr(two, name)), name
    assert sorted(one.extra) == sorted(two.extra)
    for name in one.extra:
        assert np.array_equal(np.asarray(one.extra[name]), np.asarray(two.extra[name]), equal_nan=True), name
    assert {k: v for k, v in one.summary.items() if k != "wall_time_s"} == {
        k: v for k, v in two.summary.items() if k != "wall_time_s"
    }


def _trials(path, variant_name, trials):
    campaign = load_campaign(path, trials=max(trials) + 1)
    for trial in trials:
        overrides = campaign.overrides(trial, variant_name)
        yield overrides, variant(campaign.base, overrides, warn=False)


@pytest.mark.parametrize(
    "path, variant_name, trials",
    [(TIGHT, "chamfer", [0, 1, 2, 3]), (CELLS, "seed", [0, 1]), (CELLS, "fewest_looks", [0, 1])],
    ids=["tight-estimating-force", "paper-law", "fewest-looks"],
)
def test_a_reused_diagram_runs_the_trials_of_diagrams_built_for_them(path, variant_name, trials):
    reuse = DiagramReuse()
    diagrams = []
    for overrides, scenario in _trials(path, variant_name, trials):
        reused = _quiet_run(scenario, reuse.keyed(reuse_key(path, (), overrides, scenario)))
        built = _quiet_run(scenario)
        _same_run(reused, built)
        diagrams.append(reused.built.diagram)
    assert all(diagram is diagrams[0] for diagram in diagrams)  # one diagram ran them all


def test_a_refused_draw_leaves_the_kept_diagram_for_the_next_trial():
    reuse = DiagramReuse()
    (first_overrides, first), (overrides, second) = _trials(TIGHT, "no_chamfer", [0, 1])
    kept = _quiet_run(first, reuse.keyed(reuse_key(TIGHT, (), first_overrides, first))).built.diagram
    far = {**overrides, "task.p0": [0.5, 0.5, 0.3, 0.0, 0.0]}  # out of the arm's reach and the camera's view
    with pytest.raises(ScenarioError, match="task.p0"):
        _quiet_run(
            variant(second, {"task.p0": far["task.p0"]}, warn=False), reuse.keyed(reuse_key(TIGHT, (), far, second))
        )
    reused = _quiet_run(second, reuse.keyed(reuse_key(TIGHT, (), overrides, second)))
    assert reused.built.diagram is kept
    _same_run(reused, _quiet_run(second))


def test_another_key_builds_anew():
    reuse = DiagramReuse()
    ((overrides, scenario),) = _trials(TIGHT, "chamfer", [0])
    first = _quiet_run(scenario, reuse.keyed(reuse_key(TIGHT, (), overrides, scenario))).built.diagram
    other = {**overrides, "task.chamfer": 0.0}  # another variant: not a resettable key
    changed = variant(scenario, {"task.chamfer": 0.0}, warn=False)
    assert reuse_key(TIGHT, (), other, changed) != reuse_key(TIGHT, (), overrides, scenario)
    again = _quiet_run(changed, reuse.keyed(reuse_key(TIGHT, (), other, changed))).built.diagram
    assert again is not first
    assert _quiet_run(changed, reuse.keyed(None)).built.diagram is not again  # no key: no reuse


def test_variants_in_turn_each_reuse_their_own_diagram():
    # A campaign runs its variants in turn: trial 0 chamfer, trial 0 no_chamfer, trial 1 chamfer...
    reuse = DiagramReuse(capacity=2)
    campaign = load_campaign(TIGHT, trials=2)
    diagrams = {}
    for trial in (0, 1):
        for name in ("chamfer", "no_chamfer"):
            overrides = campaign.overrides(trial, name)
            scenario = variant(campaign.base, overrides, warn=False)
            record = _quiet_run(scenario, reuse.keyed(reuse_key(TIGHT, (), overrides, scenario)))
            diagrams.setdefault(name, []).append(record.built.diagram)
            if trial == 1:
                _same_run(record, _quiet_run(scenario))
    assert all(d[0] is d[1] for d in diagrams.values()) and diagrams["chamfer"][0] is not diagrams["no_chamfer"][0]


def test_a_kinematic_task_is_never_reused():
    scenario = load_scenario(os.path.join(ROOT, "diagrams", "rod_3d.yaml"))
    assert reuse_key("rod_3d", (), {"camera.theta0": 0.1}, scenario) is None
    reuse = DiagramReuse()
    one = run(scenario, reuse=reuse.keyed(None)).built.diagram
    assert run(scenario, reuse=reuse.keyed(None)).built.diagram is not one
