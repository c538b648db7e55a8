"""The one table of controllers by name, used by reproduce, evaluate, map and tune.

An entry holds a factory (keyword options -> :class:`~furuta_jax.controllers.Controller`),
a label for tables and plots, and the names of the options the factory accepts. A user
adds a law with :func:`register_controller`; every command then accepts its name::

    fj.register_controller("pendulum_pd", lambda kp=2.0, kd=0.2: PendulumPD(kp, kd),
                           label="pendulum PD", options=("kp", "kd"))
"""

from __future__ import annotations

from typing import Any, Callable, Mapping, NamedTuple

__all__ = ["ControllerEntry", "RigDesign", "register_controller", "unregister_controller", "controller_names", "controller_entry",
           "make_controller", "controller_label", "BUILTIN_CONTROLLERS", "SWING_UP_OPTIONS"]


class RigDesign(NamedTuple):
    """What a rig preset hands a controller to redesign itself (:attr:`ControllerEntry.redesign`).

    Attributes:
        A, B: the preset plant's upright linearization (4, 4), (4,).
        K: K_LQR (4,) of (A, B) with the paper's Q, R.
        params: the preset's plant (:class:`~furuta_jax.model.params.FurutaParams`).
        options: options the preset sets by hand for this controller (e.g. the swing-up's pump gains).
    """

    A: Any
    B: Any
    K: Any
    params: Any
    options: Mapping[str, Any]


class ControllerEntry(NamedTuple):
    """A registered controller.

    Attributes:
        name: the key (``--controller NAME``). factory: options -> controller.
        label: human-readable name for tables and plots. options: accepted option names.
        description: one line for ``--help``.
        redesign: ``(RigDesign, assignment) -> options`` for a rig preset (``--preset``), or
            ``None``: the law runs with its defaults on every rig.
    """

    name: str
    factory: Callable[..., Any]
    label: str
    options: tuple[str, ...]
    description: str
    redesign: Callable[[RigDesign, str], dict] | None = None


_REGISTRY: dict[str, ControllerEntry] = {}


def register_controller(name: str, factory: Callable[..., Any], *, label: str | None = None,
                        options: tuple[str, ...] = (), description: str = "", replace: bool = False,
                        redesign: Callable[[RigDesign, str], dict] | None = None) -> ControllerEntry:
    """Add a controller factory under ``name`` (``replace=True`` to overwrite an entry); ``redesign``:
    its options for a rig preset (see :class:`ControllerEntry`)."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"controller name must be an identifier like 'my_law'; got {name!r}")
    if name in _REGISTRY and not replace:
        raise ValueError(f"controller {name!r} is already registered (pass replace=True to overwrite)")
    if not callable(factory):
        raise ValueError(f"factory of {name!r} must be callable")
    if redesign is not None and not callable(redesign):
        raise ValueError(f"redesign of {name!r} must be callable or None")
    entry = ControllerEntry(name, factory, label or name, tuple(options), description, redesign)
    _REGISTRY[name] = entry
    return entry


def unregister_controller(name: str) -> None:
    """Remove a user-registered controller (built-ins stay)."""
    if not isinstance(name, str):
        raise ValueError(f"name must be a string; got {type(name).__name__}")
    if name in BUILTIN_CONTROLLERS:
        raise ValueError(f"{name!r} is built in and cannot be removed")
    _REGISTRY.pop(name, None)


def controller_names() -> tuple[str, ...]:
    """Registered names, built-ins first."""
    return tuple(_REGISTRY)


def controller_entry(name: str) -> ControllerEntry:
    """The entry of ``name``; ``ValueError`` lists the registered names."""
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"controller must be one of {list(_REGISTRY)}; got {name!r}") from None


def controller_label(name: str) -> str:
    """The label of a registered controller (e.g. ``"NDO-SMC"``)."""
    return controller_entry(name).label


def make_controller(name: str, **options: Any):
    """Build the controller ``name`` from its options (unknown options raise ``ValueError``)."""
    entry = controller_entry(name)
    unknown = sorted(set(options) - set(entry.options))
    if unknown:
        raise ValueError(f"controller {name!r}: unknown option(s) {unknown}; allowed: {list(entry.options)}")
    return entry.factory(**options)


def _ndo_smc(**options):
    from furuta_jax.controllers import NdoSmc

    return NdoSmc.paper(**options)


def _coupled_smc(params=None):
    from furuta_jax.controllers import CoupledSmc

    return CoupledSmc.paper(params)


def _lqr(K=None):
    from furuta_jax.controllers import StateFeedback

    return StateFeedback.lqr() if K is None else StateFeedback(K=K)


SWING_UP_OPTIONS = ("k_energy", "a_max", "k_p", "k_d", "e_target", "catch_angle", "catch_rate", "catch_arm_rate", "release_angle",
                    "u_limit", "observer")
"""Option names of the ``swing_up`` controller that go to :class:`furuta_jax.SwingUp` (the others go to its NDO-SMC)."""
_NDO_OPTIONS = ("K", "A", "B", "p", "c1", "c2", "gamma", "Omega", "assignment", "compensation")


def _swing_up(params=None, **options):
    from furuta_jax.controllers import NdoSmc, SwingUp
    from furuta_jax.model.params import FurutaParams

    swing = {k: options.pop(k) for k in SWING_UP_OPTIONS if k in options}
    return SwingUp(balance=NdoSmc.paper(**options), params=FurutaParams.paper() if params is None else params, **swing)


def _ndo_smc_redesign(design: RigDesign, assignment: str) -> dict:
    # the preset's linear model and K_LQR; observer error poles of the paper's gains read "swapped"
    from furuta_jax.controllers.observer import observer_gains_for_poles
    from furuta_jax.model import paper

    return {"A": design.A, "B": design.B, "K": design.K, "p": observer_gains_for_poles(assignment), "c1": paper.C1,
            "c2": paper.C2, "gamma": paper.GAMMA}


def _swing_up_redesign(design: RigDesign, assignment: str) -> dict:
    return {**_ndo_smc_redesign(design, assignment), "params": design.params, **design.options}


register_controller("ndo_smc", _ndo_smc, label="NDO-SMC", redesign=_ndo_smc_redesign,
                    options=_NDO_OPTIONS,
                    description="the paper's NDO-based sliding mode controller (printed gains by default)")
register_controller("coupled_smc", _coupled_smc, label="coupled SMC", options=("params",),
                    redesign=lambda design, assignment: {"params": design.params},
                    description="the coupled SMC of the paper's reference [23], as printed")
register_controller("lqr", _lqr, label="LQR", options=("K",), redesign=lambda design, assignment: {"K": design.K},
                    description="state feedback u = -K z with K_LQR of the paper's Q, R by default")
register_controller("swing_up", _swing_up, label="swing-up + NDO-SMC", options=("params",) + SWING_UP_OPTIONS + _NDO_OPTIONS,
                    redesign=_swing_up_redesign,
                    description="energy swing-up from hanging that hands over to the NDO-SMC in its catch box")
BUILTIN_CONTROLLERS = ("ndo_smc", "coupled_smc", "lqr")
"""Names of the built-in controllers (always registered; cannot be unregistered)."""
