"""Cache entries that let their system be freed (issue 34, item 3).

On drake 1.58 a Python ``LeafSystem`` is never freed, nor is any Diagram it is built into, when
it keeps the ``CacheEntry`` that ``DeclareCacheEntry`` returns, or when that entry's
``ValueProducer`` calls a bound method of the system: each makes a cycle through pybind11's and
Drake's C++ references, which Python's collector cannot see (docs/PERFORMANCE.md, "Diagrams that
are not freed"; ``bench/bench_build_memory.py``). :func:`declare_cache_entry` declares the entry
with its calculation holding the system weakly, and returns a :class:`CacheHandle`, which keeps
only the entry's index and ticket.
"""

import weakref

from pydrake.systems.framework import CacheIndex, DependencyTicket, ValueProducer


class CacheHandle:
    """What a system keeps of a cache entry it declared: ``Eval(context)`` (the entry's value in
    the system's context) and ``ticket()`` (its dependency ticket, for the prerequisites of the
    outputs that read it), with the system held weakly."""

    __slots__ = ("_system", "_index", "_ticket")

    def __init__(self, system, entry):
        self._system = weakref.ref(system)
        self._index = CacheIndex(int(entry.cache_index()))
        self._ticket = DependencyTicket(int(entry.ticket()))

    def Eval(self, context):  # noqa: N802 (Drake's CacheEntry.Eval)
        return self._system().get_cache_entry(self._index).Eval(context)

    def ticket(self):
        return self._ticket


def weakly(method):
    """``method`` (a bound method) as a function that holds its object weakly: for the
    callbacks Drake's C++ keeps (a ``ValueProducer``'s, a ``DeclareAbstractOutputPort``'s),
    which would otherwise keep the system alive (a vector output port's callback does not)."""
    ref = weakref.WeakMethod(method)
    return lambda *args: ref()(*args)


def declare_cache_entry(system, description, allocate, calc, prerequisites):
    """``system.DeclareCacheEntry(description, ValueProducer(allocate, calc), prerequisites)``
    with ``calc``, a bound method of ``system`` ``(context, value) -> None``, held weakly;
    returns a :class:`CacheHandle`. ``allocate`` must not refer to ``system``."""
    producer = ValueProducer(allocate=allocate, calc=weakly(calc))
    return CacheHandle(system, system.DeclareCacheEntry(description, producer, prerequisites))
