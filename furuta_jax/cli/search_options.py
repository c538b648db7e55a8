"""The ``tune`` options of the search strategy, its coordinates and its stopping rule."""

from __future__ import annotations

from furuta_jax.cli.options import _choice, _integer, _number

__all__ = ["add_search_options", "SEARCH_FLAGS"]

SEARCH_FLAGS = {"search": "search", "space": "space", "starts": "starts", "sigma": "sigma", "tol": "tol",
                "window": "window", "patience": "patience", "max_rollouts": "max_rollouts",
                "max_seconds": "max_seconds", "classify": "classify"}
"""tune option dests -> ``tuning.TuneConfig`` fields of the search."""


def add_search_options(tp) -> None:
    """Add --search, --space, --starts, --sigma, the stopping rule and --classify to the tune parser."""
    from furuta_jax.tuning.parametrization import SPACES
    from furuta_jax.tuning.search_config import SEARCHES

    g = tp.add_argument_group("search")
    g.add_argument("--search", type=_choice("--search", SEARCHES), metavar="NAME",
                   help="multistart (--starts gradient runs from spread starts, one batch), adam (one gradient run; "
                        "the only one --resume continues), cmaes (CMA-ES, a population of --starts a batch; needs "
                        "evosax) or cmaes+adam (CMA-ES, then gradient polishing) (default: multistart; --resume: "
                        "the run's own)")
    g.add_argument("--space", type=_choice("--space", SPACES), metavar="NAME",
                   help="coordinates: design (observer poles and sliding-motion poles: every point a stable design, "
                        "where all of p1..p4, all of K1..K4 are tuned; other gains as in gains) or gains (log gains) "
                        "(default: design; --resume: the run's own)")
    g.add_argument("--starts", type=_integer("--starts", 1, 256), metavar="S",
                   help="starts of multistart, population of cmaes (default: 8)")
    g.add_argument("--sigma", type=_number("--sigma"), metavar="X",
                   help="spread of the starts and CMA-ES's first step, in log-gain units, > 0 (default: 0.5)")
    g.add_argument("--tol", type=_number("--tol", positive=False), metavar="X",
                   help="stop (converged) when the best loss falls by less than this fraction over --window steps; "
                        "0: never (default: 0)")
    g.add_argument("--window", type=_integer("--window", 1), metavar="N", help="steps of the --tol test (default: 20)")
    g.add_argument("--patience", type=_integer("--patience", 0), metavar="N",
                   help="stop (stalled) after N steps without a new best loss; 0: never (default: 0)")
    g.add_argument("--max-rollouts", type=_integer("--max-rollouts", 0), metavar="N",
                   help="stop (budget) after N simulated trajectories; 0: no limit (default: 0)")
    g.add_argument("--max-seconds", type=_number("--max-seconds", positive=False), metavar="S",
                   help="stop (budget) after S seconds of search; 0: no limit (default: 0)")
    g.add_argument("--classify", action="store_true", default=None,
                   help="with --u-max: tune on the training cases some candidate recovers at that limit and report the "
                        "others with the torque they need (default: tune on all)")
