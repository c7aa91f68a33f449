"""Diagrams are freed once dropped (issue 34, item 3): a built diagram's systems keep no cycle
through Drake's C++ that Python's collector cannot see (systems/caching.py). Memory, not time:
the growth per build is bench/bench_build_memory.py's."""

import gc
import weakref

import pytest
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from conftest import scenario_path
from partial_servo import pipeline
from partial_servo.scenario import load_scenario


def _drake_frees_python_systems():
    """Whether this Drake frees a plain Python system's Diagram at all (1.51.1 keeps every one:
    Drake's issue #22515)."""

    class Bare(LeafSystem):
        pass

    builder = DiagramBuilder()
    system = weakref.ref(builder.AddSystem(Bare()))
    builder.Build()
    del builder
    gc.collect()
    return system() is None


needs_freeing_drake = pytest.mark.skipif(
    not _drake_frees_python_systems(), reason="this drake keeps every Python system alive (its issue #22515)"
)


@needs_freeing_drake
# The IBVS diagram and the robot cell are not freed yet (docs/PERFORMANCE.md, "Diagrams that are
# not freed"): this holds the ones that are.
@pytest.mark.parametrize("name", ["rod_3d.yaml", "point_2d.yaml", "rod_3d_fewest_looks.yaml", "stereo_occluded.yaml"])
def test_a_dropped_build_is_freed(name):
    built = pipeline.build(load_scenario(scenario_path(name)))
    refs = [weakref.ref(built.diagram)] + [weakref.ref(system) for system in built.systems.values()]
    del built
    gc.collect()
    assert [ref for ref in refs if ref() is not None] == []


@needs_freeing_drake
def test_a_run_is_freed_too():
    record = pipeline.run(load_scenario(scenario_path("rod_3d.yaml"), ["stop.max_steps=5"]))
    diagram = weakref.ref(record.built.diagram)
    del record
    gc.collect()
    assert diagram() is None
