"""``python -m furuta_jax.cli``."""

import sys

from furuta_jax.cli.main import main

sys.exit(main())
