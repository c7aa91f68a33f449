"""A faster, equal module lookup for pydrake's templates (start-up; docs/PERFORMANCE.md).

pydrake names each instantiation of a template after the module that made it, found by
``pydrake.common.cpp_template._get_module_from_stack``: ``inspect.getmodule(inspect.stack()[2][0])``.
``inspect.stack()`` builds a frame record of every frame on the stack, each with its source
file, module and line read, and pydrake calls it twice for each scalar type of each
TemplateSystem (its ``ToScalarType`` and ``ToScalarTypeMaybe`` methods) when the system class is
first made: about 0.1 s of the default ``simulate`` (its five system classes), most of it
reading sources that are thrown away. :func:`install` replaces it with the same lookup of the
same frame (``sys._getframe``), which returns the same module (tests/test_startup.py), where
pydrake still has the function; otherwise nothing changes.
"""

import inspect
import sys

_INSTALLED = []


def _module_from_stack(frame=2):
    """``inspect.getmodule`` of the frame ``frame`` levels above this call's (pydrake's
    ``inspect.stack()[frame][0]``: [0] is the lookup's own frame)."""
    return inspect.getmodule(sys._getframe(frame))


def install():
    """Use :func:`_module_from_stack` in pydrake's template modules (idempotent); returns
    whether it is in use."""
    if _INSTALLED:
        return True
    from pydrake.common import cpp_template
    from pydrake.systems import scalar_conversion

    modules = [module for module in (cpp_template, scalar_conversion) if hasattr(module, "_get_module_from_stack")]
    if cpp_template not in modules:
        return False  # another pydrake: leave it as it is
    for module in modules:
        module._get_module_from_stack = _module_from_stack
    _INSTALLED.append(True)
    return True
