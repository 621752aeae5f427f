"""The one place where the Drakes differ: whether a dropped diagram of Python systems is
freed, and the weak calc that keeps an abstract output port from holding its system."""

import gc
import weakref

from pydrake.common.value import Value
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from pegbot.models.drake_compat import drake_version, frees_python_systems, weak_calc


class _Source(LeafSystem):
    def __init__(self):
        super().__init__()
        self.DeclareAbstractOutputPort("out", lambda: Value(0), weak_calc(self._calc))

    def _calc(self, context, output):
        output.set_value(41 + int(context.get_time()))


def test_a_weak_calc_computes_what_the_method_computes():
    builder = DiagramBuilder()
    source = builder.AddSystem(_Source())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    context.SetTime(1.0)
    assert source.get_output_port(0).Eval(source.GetMyContextFromRoot(context)) == 42


def test_the_probe_answers_as_each_supported_drake_behaves():
    # 1.51.1 keeps every Python system (RobotLocomotion/drake#23161); 1.58 frees them
    if drake_version().startswith("1.51."):
        assert frees_python_systems() is False
    else:
        assert frees_python_systems() is True


def test_a_weak_calc_does_not_keep_its_system_alive_where_drake_frees_systems():
    def build():
        builder = DiagramBuilder()
        ref = weakref.ref(builder.AddSystem(_Source()))
        builder.Build()
        return ref

    ref = build()
    gc.collect()
    assert (ref() is None) == frees_python_systems()
