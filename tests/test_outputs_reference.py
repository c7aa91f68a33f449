"""The outputs reference (issue 35, item 1) against what runs write: every key of summary.json
and every column of trajectory.csv that a run of each kind of task writes is described in
``partial_servo.report.outputs_reference``, and every described one is written by one of these
runs; results.csv's columns likewise, from a campaign's header."""

import csv
import json

import pytest

from conftest import scenario_path
from partial_servo.campaign import load_campaign
from partial_servo.campaign.runner import columns
from partial_servo.pipeline import run
from partial_servo.report import outputs_reference as ref
from partial_servo.report.outputs import write_run
from partial_servo.scenario import load_scenario

RUNS = [
    ("point_2d.yaml", []),
    ("rod_3d.yaml", ["camera.step_error=0.05"]),
    ("rod_3d_fewest_looks.yaml", ["camera.step_error=0.05", "stop.max_steps=30"]),
    ("point_2d_fewest_looks.yaml", []),
    ("stereo_occluded.yaml", []),
    ("ibvs_4points.yaml", []),
    ("rod_insertion.yaml", ["stop.max_steps=6"]),
    ("rod_insertion_tight.yaml", ["stop.max_steps=12"]),
]


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """{file: (summary keys, trajectory columns)} of one run of each kind, as write_run writes them."""
    out = {}
    for name, overrides in RUNS:
        folder = tmp_path_factory.mktemp(name.split(".")[0])
        record = run(load_scenario(scenario_path(name), overrides))
        write_run(record, str(folder), stage=False, draw_figures=False)
        summary = json.loads((folder / "summary.json").read_text())
        with open(folder / "trajectory.csv", newline="") as stream:
            header = next(csv.reader(stream))
        out[name] = (ref.summary_keys(summary), header)
    return out


@pytest.mark.parametrize("table, index", [("SUMMARY", 0), ("TRAJECTORY", 1)], ids=["summary.json", "trajectory.csv"])
def test_every_key_or_column_a_run_writes_is_described_and_every_described_one_is_written(written, table, index):
    outputs = getattr(ref, table)
    undescribed = {
        (name, key) for name, keys in written.items() for key in keys[index] if not ref.described(outputs, key)
    }
    assert not undescribed
    every = {key for keys in written.values() for key in keys[index]}
    assert not [output.name for output in outputs if not any(output.matches(key) for key in every)]


def test_every_results_column_is_described():
    campaign = load_campaign(scenario_path("campaigns/insertion_tight.yaml"))
    drawn = set(campaign.distributions)
    header = columns(campaign)
    assert drawn and drawn <= set(header)
    named = [c for c in header if c not in drawn]
    assert [c for c in named if not ref.described(ref.RESULTS, c)] == []
    assert {o.name for o in ref.RESULTS} - {"<path>"} == set(named)


def test_the_page_lists_every_output():
    page = ref.markdown()
    assert page.startswith("# Outputs reference")
    for output in ref.SUMMARY + ref.TRAJECTORY + ref.RESULTS:
        assert f"`{output.name}`" in page
