"""Diagrams are freed once dropped (issue 34, item 3): a built diagram's systems keep no cycle
through Drake's C++ that Python's collector cannot see (systems/caching.py). Memory, not time:
the growth per build is bench/bench_build_memory.py's."""

import gc
import json
import subprocess
import sys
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


def collect():
    """Full collections until nothing more is freed: a diagram whose handles (a plant's bodies and
    frames) keep their plant through pybind11's keep-alive, which the collector does not see, is
    freed one layer a collection (three for the robot cell)."""
    while gc.collect():
        pass


@needs_freeing_drake
# The IBVS diagram is not freed yet (docs/PERFORMANCE.md, "Diagrams that are not freed"): this
# holds the ones that are.
@pytest.mark.parametrize(
    "name",
    ["rod_3d.yaml", "point_2d.yaml", "rod_3d_fewest_looks.yaml", "stereo_occluded.yaml", "rod_insertion_tight.yaml"],
)
def test_a_dropped_build_is_freed(name):
    built = pipeline.build(load_scenario(scenario_path(name)))
    refs = [weakref.ref(built.diagram)] + [weakref.ref(system) for system in built.systems.values()]
    del built
    collect()
    assert [ref for ref in refs if ref() is not None] == []


# The measurement, in a fresh interpreter: pytest keeps every log record a build makes (its
# captured output), which is not the build's.
GROWTH = """
import gc, json, sys, tracemalloc, ctypes
from partial_servo import pipeline
from partial_servo.scenario import load_scenario

class MallInfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd",
                                               "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]

libc = ctypes.CDLL("libc.so.6")
libc.mallinfo2.restype = MallInfo2

def in_use():
    info = libc.mallinfo2()
    return info.uordblks + info.hblkhd

def collect():
    while gc.collect():
        pass

scenario, builds = load_scenario(sys.argv[1]), int(sys.argv[2])
for _ in range(20):  # the heap's own first growth (its high-water mark), not a leak
    pipeline.build(scenario)
collect()
tracemalloc.start()
before, traced = in_use(), tracemalloc.get_traced_memory()[0]
for _ in range(builds):
    pipeline.build(scenario)
collect()
print(json.dumps({"c_heap": in_use() - before, "python": tracemalloc.get_traced_memory()[0] - traced}))
"""


def _has_mallinfo2():
    import ctypes

    try:
        return hasattr(ctypes.CDLL("libc.so.6"), "mallinfo2")
    except OSError:
        return False


@needs_freeing_drake
@pytest.mark.skipif(not _has_mallinfo2(), reason="needs glibc's mallinfo2")
@pytest.mark.parametrize("name, builds", [("rod_3d.yaml", 200), ("rod_insertion_tight.yaml", 40)])
def test_200_builds_grow_the_heap_by_at_most_10_kB_each(name, builds):
    done = subprocess.run(
        [sys.executable, "-c", GROWTH, scenario_path(name), str(builds)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    growth = json.loads(done.stdout.strip().splitlines()[-1])
    # What the builds leave behind: the C heap's bytes in use (glibc's mallinfo2: Drake's C++ and
    # pybind11) and Python's traced allocations; before the fixes of systems/caching.py, 877 kB a
    # build of rod_3d.yaml, and 14 MB a build of the robot cell before its systems kept copies.
    assert growth["c_heap"] < builds * 10_000 and growth["python"] < builds * 10_000, {
        k: v / builds for k, v in growth.items()
    }


@needs_freeing_drake
def test_a_run_is_freed_too():
    record = pipeline.run(load_scenario(scenario_path("rod_3d.yaml"), ["stop.max_steps=5"]))
    diagram = weakref.ref(record.built.diagram)
    del record
    collect()
    assert diagram() is None
