"""Where the Drakes pegbot runs on differ: 1.51.1 (the last for Python 3.11) and the newest
(1.58 and later, Python 3.12+). The rest of the code asks here instead of checking versions.

What differs is memory, not API: pydrake 1.51 never frees a diagram that holds a Python
LeafSystem (RobotLocomotion/drake#23161); the newest frees it, except that a bound method
given as an abstract output port's calc still keeps its system alive (measured on 1.58.0:
a vector port's does not). `weak_calc` breaks that reference, and `frees_python_systems`
measures whether this Drake frees such a diagram.
"""

from __future__ import annotations

import functools
import gc
import weakref
from collections.abc import Callable
from importlib import metadata


def drake_version() -> str:
    """The installed drake distribution's version ("1.51.1"), or "unknown"."""
    try:
        return metadata.version("drake")
    except metadata.PackageNotFoundError:
        return "unknown"


def weak_calc(method: Callable) -> Callable:
    """`method` (a LeafSystem's bound calc) called through a weak reference to its system,
    so that declaring a port with it does not keep the system alive."""
    ref = weakref.WeakMethod(method)

    def calc(*args):
        return ref()(*args)

    return calc


@functools.cache
def frees_python_systems() -> bool:
    """Whether this process's pydrake frees a built diagram holding a Python LeafSystem
    (with a vector and an abstract output port declared as pegbot's systems declare them)
    once nothing refers to it: measured once per process, in about a millisecond."""
    from pydrake.common.value import Value
    from pydrake.systems.framework import DiagramBuilder, LeafSystem

    class _Probe(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorOutputPort("vector", 1, self._vector)
            self.DeclareAbstractOutputPort("abstract", lambda: Value(0), weak_calc(self._abstract))

        def _vector(self, context, output):
            output.SetAtIndex(0, 0.0)

        def _abstract(self, context, output):
            output.set_value(0)

    def build() -> weakref.ref:
        builder = DiagramBuilder()
        probe = builder.AddSystem(_Probe())
        builder.Build().CreateDefaultContext()
        return weakref.ref(probe)

    ref = build()
    gc.collect()
    return ref() is None
