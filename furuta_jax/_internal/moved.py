"""Old module paths of the flat layout, kept importable for one release with a ``DeprecationWarning``.

``import furuta_jax.simulation`` (say) returns the module now at ``furuta_jax.sim.simulation``:
the same module object, so its names, pytrees and registries are shared, not copied.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

MOVED = {
    "furuta_jax._batching": "furuta_jax._internal.batching",
    "furuta_jax._figure": "furuta_jax.output.figure",
    "furuta_jax._linalg": "furuta_jax._internal.linalg",
    "furuta_jax._loop": "furuta_jax.sim.loops",
    "furuta_jax._pytree": "furuta_jax._internal.pytree",
    "furuta_jax._version": "furuta_jax._internal.version",
    "furuta_jax.actuator": "furuta_jax.rig.actuator",
    "furuta_jax.animation": "furuta_jax.output.animation",
    "furuta_jax.closed_loop": "furuta_jax.sim.closed_loop",
    "furuta_jax.dynamics": "furuta_jax.model.dynamics",
    "furuta_jax.evaluate": "furuta_jax.sim.evaluate",
    "furuta_jax.friction": "furuta_jax.rig.friction",
    "furuta_jax.interop": "furuta_jax.output.interop",
    "furuta_jax.io": "furuta_jax.output.io",
    "furuta_jax.linear": "furuta_jax.model.linear",
    "furuta_jax.markdown": "furuta_jax.output.markdown",
    "furuta_jax.metrics": "furuta_jax.sim.metrics",
    "furuta_jax.observer": "furuta_jax.controllers.observer",
    "furuta_jax.paper": "furuta_jax.model.paper",
    "furuta_jax.params": "furuta_jax.model.params",
    "furuta_jax.presets": "furuta_jax.rig.presets",
    "furuta_jax.progress": "furuta_jax.output.progress",
    "furuta_jax.registry": "furuta_jax.controllers.registry",
    "furuta_jax.reproduce_figures": "furuta_jax.reproduce.figures",
    "furuta_jax.reproduce_report": "furuta_jax.reproduce.report",
    "furuta_jax.reproduce_runs": "furuta_jax.reproduce.runs",
    "furuta_jax.result": "furuta_jax.sim.result",
    "furuta_jax.rundir": "furuta_jax.output.rundir",
    "furuta_jax.sampled": "furuta_jax.sim.sampled",
    "furuta_jax.simulation": "furuta_jax.sim.simulation",
    "furuta_jax.step_checks": "furuta_jax.sim.step_checks",
    "furuta_jax.stepsize": "furuta_jax.sim.stepsize",
    "furuta_jax.xla_setup": "furuta_jax.cli.xla_setup",
}
"""Old dotted module name -> the module's name in the layout by architecture."""


class _Alias(importlib.abc.Loader):
    def __init__(self, new: str):
        self.new = new

    def create_module(self, spec):
        return importlib.import_module(self.new)

    def exec_module(self, module) -> None:
        pass  # the target module is already executed


class MovedModuleFinder(importlib.abc.MetaPathFinder):
    """Resolve the old names of :data:`MOVED` to the modules at their new paths."""

    def find_spec(self, fullname, path=None, target=None):
        new = MOVED.get(fullname)
        if new is None:
            return None
        warnings.warn(f"{fullname} moved to {new}; the old path will be removed in the next release",
                      DeprecationWarning, stacklevel=2)
        return importlib.util.spec_from_loader(fullname, _Alias(new))


def install() -> None:
    """Put the finder on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, MovedModuleFinder) for f in sys.meta_path):
        sys.meta_path.append(MovedModuleFinder())
