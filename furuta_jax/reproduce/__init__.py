"""Reproduce the paper: Table 1, Figs. 3-6 (also at a stated budget), the sensitivity tables and the claims report.
"""

from furuta_jax.reproduce.pipeline import *  # noqa: F401,F403
from furuta_jax.reproduce.pipeline import __all__  # noqa: F401
