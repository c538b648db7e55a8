"""Export a sampled-data controller to run on a rig: C99 or standard-library Python.

:class:`SampledController` is the controller a ``--ts`` simulation runs, as a pure
``init`` / ``step`` pair in JAX; :func:`build_program` writes the same computation as a
:class:`~furuta_jax.export.program.Program`, and :func:`write_controller` renders it into
``furuta_controller.h`` / ``.c`` or ``furuta_controller.py`` (docs/guide/export.md).
"""

from furuta_jax.export.laws import LAWS, build_program
from furuta_jax.export.program import Program, render_c, render_python
from furuta_jax.export.step import ControllerState, SampledController
from furuta_jax.export.write import TARGETS, write_controller

__all__ = ["SampledController", "ControllerState", "build_program", "Program", "render_c", "render_python",
           "write_controller", "TARGETS", "LAWS"]
