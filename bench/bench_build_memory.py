"""Benchmark: what a built diagram leaves behind once it is dropped (issue 34, item 3).

    .venv/bin/python bench/bench_build_memory.py [--builds 100] [--out out/bench]

Prints, and writes to OUT/bench_build_memory.json:

- the process's growth per ``pipeline.build`` of ``diagrams/rod_3d.yaml``,
  ``diagrams/point_2d.yaml`` (``--builds`` builds) and ``diagrams/rod_insertion_tight.yaml``
  (a quarter of them), after 20 warm-up ones, full collections before each reading: of the
  resident set and of the C heap's bytes in use (glibc's ``mallinfo2``);
- for ``rod_3d.yaml``, the resident set's growth per build in five successive blocks of 100;
- whether the built diagram and each of its systems is still alive after the build is dropped
  and collected (``weakref``);
- the minimal reproduction: a ``LeafSystem`` that keeps the ``CacheEntry`` its
  ``DeclareCacheEntry`` returns as an attribute, the same system that does not keep it, and the
  system without a cache entry. Each is added to a ``DiagramBuilder`` and built. Is each still
  alive after ``gc.collect()``, and what does a build leave?
"""

import argparse
import gc
import json
import os
import platform
import sys
import weakref

from benchkit import write_result

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def collect():
    """Full collections until nothing more is freed (a diagram whose plant's handles keep the
    plant through pybind11's keep-alive is freed one layer a collection)."""
    while gc.collect():
        pass


def malloc_in_use():
    """Bytes the C heap has handed out (glibc's mallinfo2; None elsewhere)."""
    import ctypes

    class MallInfo2(ctypes.Structure):
        _fields_ = [
            (name, ctypes.c_size_t)
            for name in (
                "arena",
                "ordblks",
                "smblks",
                "hblks",
                "hblkhd",
                "usmblks",
                "fsmblks",
                "uordblks",
                "fordblks",
                "keepcost",
            )
        ]

    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallinfo2.restype = MallInfo2
    except (OSError, AttributeError):
        return None
    info = libc.mallinfo2()
    return info.uordblks + info.hblkhd


def growth(build, builds, warm_up=20):
    """{"rss_kB", "c_heap_kB"}: per call of ``build``, the growth of the resident set and of the C
    heap's bytes in use, over ``builds`` calls after ``warm_up`` ones, with full collections
    before each reading. The resident set also holds the heap's first growth to its high-water
    mark, which ``warm_up`` calls reach for the kinematic tasks but not always for the cell."""
    import psutil

    process = psutil.Process()
    for _ in range(warm_up):
        build()
    collect()
    rss, heap = process.memory_info().rss, malloc_in_use()
    for _ in range(builds):
        build()
    collect()
    return {
        "rss_kB": (process.memory_info().rss - rss) / builds / 1024.0,
        "c_heap_kB": None if heap is None else (malloc_in_use() - heap) / builds / 1024.0,
    }


def blocks(build, count=5, size=100, warm_up=10):
    """kB of resident memory per call of ``build`` in each of ``count`` successive blocks of
    ``size`` calls (after ``warm_up``; full collections between blocks): the first block holds
    the heap's growth to its high-water mark, the later ones what a build leaves behind."""
    import psutil

    process = psutil.Process()
    for _ in range(warm_up):
        build()
    per_block = []
    for _ in range(count):
        collect()
        rss = process.memory_info().rss
        for _ in range(size):
            build()
        collect()
        per_block.append((process.memory_info().rss - rss) / size / 1024.0)
    return per_block


def minimal_systems():
    """{label: LeafSystem class}: a cache entry kept on ``self``, one not kept, none."""
    from pydrake.common.value import AbstractValue
    from pydrake.systems.framework import LeafSystem, ValueProducer

    def declare(system):
        producer = ValueProducer(allocate=lambda: AbstractValue.Make(0), calc=lambda c, v: v.set_value(1))
        return system.DeclareCacheEntry("x", producer, {system.nothing_ticket()})

    class KeepsCacheEntry(LeafSystem):
        def __init__(self):
            super().__init__()
            self._entry = declare(self)  # the returned CacheEntry kept as an attribute

    class DropsCacheEntry(LeafSystem):
        def __init__(self):
            super().__init__()
            declare(self)

    class NoCacheEntry(LeafSystem):
        def __init__(self):
            super().__init__()

    return {"keeps_cache_entry": KeepsCacheEntry, "drops_cache_entry": DropsCacheEntry, "no_cache_entry": NoCacheEntry}


def alive_after_build(make_system):
    """(system alive, diagram alive) after building a Diagram of it and dropping both."""
    from pydrake.systems.framework import DiagramBuilder

    def build():
        builder = DiagramBuilder()
        system = builder.AddSystem(make_system())
        return weakref.ref(system), weakref.ref(builder.Build())

    system, diagram = build()
    gc.collect()
    return system() is not None, diagram() is not None


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--builds", type=int, default=100, help="builds measured, after 10 warm-up ones (default 100)")
    parser.add_argument("--out", default=os.path.join(ROOT, "out", "bench"), help="folder of bench_build_memory.json")
    args = parser.parse_args(argv)
    from importlib.metadata import version

    from pydrake.systems.framework import DiagramBuilder

    from partial_servo import pipeline
    from partial_servo.scenario import load_scenario

    results = {"drake": version("drake"), "python": platform.python_version()}
    for name, builds in (("rod_3d", args.builds), ("point_2d", args.builds), ("rod_insertion_tight", args.builds // 4)):
        scenario = load_scenario(os.path.join(ROOT, "diagrams", f"{name}.yaml"))
        built = pipeline.build(scenario)
        refs = {key: weakref.ref(system) for key, system in built.systems.items()}
        diagram = weakref.ref(built.diagram)
        del built
        collect()
        results[name] = {
            "builds": builds,
            **growth(lambda scenario=scenario: pipeline.build(scenario), builds),
            "rss_kB_in_blocks_of_100": blocks(lambda scenario=scenario: pipeline.build(scenario))
            if name == "rod_3d"
            else None,
            "diagram_alive_after_drop": diagram() is not None,
            "systems_alive_after_drop": sorted(key for key, ref in refs.items() if ref() is not None),
        }
    for label, cls in minimal_systems().items():
        system_alive, diagram_alive = alive_after_build(cls)

        def build(cls=cls):
            builder = DiagramBuilder()
            builder.AddSystem(cls())
            builder.Build()

        results[label] = {
            "system_alive_after_drop": system_alive,
            "diagram_alive_after_drop": diagram_alive,
            **growth(build, args.builds * 10),
        }
    print(json.dumps(results, indent=2))
    write_result(args.out, "bench_build_memory.json", results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
