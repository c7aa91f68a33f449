"""Benchmark: what a built diagram leaves behind once it is dropped (issue 34, item 3).

    .venv/bin/python bench/bench_build_memory.py [--builds 100] [--out out/bench]

Prints, and writes to OUT/bench_build_memory.json:

- the process's growth per ``pipeline.build`` of ``diagrams/rod_3d.yaml`` and
  ``diagrams/point_2d.yaml`` (``--builds`` builds after 10 warm-up ones, ``gc.collect()`` before
  each reading of the resident set);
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

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def growth(build, builds):
    """kB of resident memory per call of ``build`` (after 10 warm-up calls)."""
    import psutil

    process = psutil.Process()
    for _ in range(10):
        build()
    gc.collect()
    before = process.memory_info().rss
    for _ in range(builds):
        build()
    gc.collect()
    return (process.memory_info().rss - before) / builds / 1024.0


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
    for name in ("rod_3d", "point_2d"):
        scenario = load_scenario(os.path.join(ROOT, "diagrams", f"{name}.yaml"))
        built = pipeline.build(scenario)
        refs = {key: weakref.ref(system) for key, system in built.systems.items()}
        diagram = weakref.ref(built.diagram)
        del built
        gc.collect()
        results[name] = {
            "kB_per_build": growth(lambda scenario=scenario: pipeline.build(scenario), args.builds),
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
            "kB_per_build": growth(build, args.builds * 10),
        }
    print(json.dumps(results, indent=2))
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "bench_build_memory.json")
    with open(path, "w") as handle:
        json.dump(results, handle, indent=2)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
