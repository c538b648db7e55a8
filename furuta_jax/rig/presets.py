"""Rig presets: the plant, motor, friction, encoder and sample period of a real pendulum,
and the controllers redesigned for it.

``qube_servo2`` is the Quanser QUBE-Servo 2 rotary pendulum. Sources (all public):

* Quanser's parameter file ``qube2_rotpen_param.m`` in the GitHub repository
  ``quanser/Quanser_Interactive_Labs_Resources``: motor Rm = 8.4 ohm, kt = 0.042 N m/A,
  km = 0.042 V s/rad; rotary arm mr = 0.095 kg, total length r = 0.085 m,
  Jr = mr r^2 / 3 about its pivot, viscous damping br = 1e-3 N m s/rad; pendulum
  mp = 0.024 kg, total length Lp = 0.129 m, viscous damping bp = 5e-5 N m s/rad; g = 9.81 m/s^2.
  Quanser's swing-up example limits the torque to tau_max = kt 10 V / Rm (the amplifier's
  10 V limit).
* The QUBE-Servo 2 user manual: encoders with 2048 counts per revolution in quadrature.

Our mapping (not Quanser's numbers): m2 = mp, l1 = r, l2 = Lp / 2 (the rod's centre of
mass), J1 = Jr (arm inertia about its axis), J2 = mp Lp^2 / 12 (the rod about its centre of
gravity); DCMotor(R = Rm, kt = kt, ke = km, gear = 1, v_max = 10 V); Friction(b1 = br,
b2 = bp, no Coulomb terms); a 1 ms sample period (a typical rig loop, our choice).

The arm's inertia is disputed (:data:`ARM_INERTIA`, ``--arm-inertia``): ``"rod-end"`` (default) is
the mapping above, the arm a rod about its end plus the pendulum's mass at its tip, D11 at upright
= mr r^2 / 3 + mp r^2 = 4.02e-4 kg m^2; ``"published"`` is what Quanser's linear model,
BlueRiverTech/quanser-openai-driver and TU Darmstadt's quanser_robots act as if it were, about
2.3e-4 kg m^2: here J1 = mr r^2 / 12 (the arm as a rod about its centre) with the tip mass,
D11 = 2.306e-4 kg m^2 (leaving the tip mass out of mr r^2 / 3 instead gives 2.288e-4, 0.8 % less).
Only the rig's data can settle which is right.

The redesign (:func:`design_options`): the NDO-SMC's nominal model (A, B) is the preset's
upright linearization, K is K_LQR of it with the paper's Q, R; the observer gains p are
chosen for every assignment so that the observer error poles are those of the paper's
gains under the ``"swapped"`` assignment (roots of s^2 + 600 s + 28000 and s^2 + 50 s +
1500); c1, c2, gamma are the paper's. The coupled SMC uses the preset's parameters, the
LQR K_LQR of the preset's linearization. See docs/presets.md.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import numpy as np

from furuta_jax.model import paper
from furuta_jax.controllers.observer import observer_gains_for_poles  # noqa: F401 (re-exported)
from furuta_jax.model.params import FIELDS, FurutaParams

__all__ = ["Preset", "PRESETS", "ARM_INERTIA", "preset", "preset_plant", "design_options", "make_controller",
           "observer_gains_for_poles"]

ARM_INERTIA = ("rod-end", "published")
"""Readings of a preset's arm inertia (module docstring); the first is the default."""


@dataclasses.dataclass(frozen=True)
class Preset:
    """A real rig.

    Attributes:
        name: the key (``--preset NAME``).
        params: the plant (:class:`~furuta_jax.model.params.FurutaParams`, SI units).
        motor: (R ohm, kt N m/A, ke V s/rad, gear, v_max V) of a :class:`~furuta_jax.rig.actuator.DCMotor`.
        friction: (b1 N m s/rad, tau_c1 N m, b2 N m s/rad, tau_c2 N m).
        encoder_counts: counts per revolution of both encoders.
        ts: sample period of the control loop (s).
        source: where the numbers come from (text).
        base: for a plant file (:mod:`furuta_jax.rig.plant_file`), the preset whose motor, encoder
            and sample period it uses (``None``: a preset itself, or a plant file on no preset's rig,
            whose ``motor``, ``encoder_counts`` and ``ts`` are then ``None``).
        published_J1: J1 (kg m^2) of the ``"published"`` arm-inertia reading (None: the preset has one reading).
    """

    name: str
    params: FurutaParams
    motor: tuple[float, float, float, float, float] | None
    friction: tuple[float, float, float, float]
    encoder_counts: int | None
    ts: float | None
    source: str
    base: str | None = None
    published_J1: float | None = None

    @property
    def tau_max(self) -> float:
        """Stall torque at the voltage limit, kt v_max gear / R (N m; inf without a motor)."""
        if self.motor is None:
            return float("inf")
        R, kt, _, gear, v_max = self.motor
        return kt * v_max * gear / R


def _qube_servo2() -> Preset:
    mr, r = 0.095, 0.085  # rotary arm: mass (kg), total length (m)
    mp, Lp = 0.024, 0.129  # pendulum: mass (kg), total length (m)
    Rm, kt, km = 8.4, 0.042, 0.042  # motor: ohm, N m/A, V s/rad
    params = FurutaParams(m2=mp, l1=r, l2=Lp / 2, J1=mr * r**2 / 3, J2=mp * Lp**2 / 12, g=9.81)
    return Preset(name="qube_servo2", params=params, motor=(Rm, kt, km, 1.0, 10.0), friction=(1e-3, 0.0, 5e-5, 0.0),
                  encoder_counts=2048, ts=1e-3, published_J1=mr * r**2 / 12,
                  source="Quanser QUBE-Servo 2: qube2_rotpen_param.m in github.com/quanser/Quanser_Interactive_Labs_Resources "
                         "(motor, arm, pendulum, damping, 10 V limit); QUBE-Servo 2 user manual (2048 counts/rev); "
                         "Ts = 1 ms and the FurutaParams mapping are furuta-jax's (docs/presets.md)")


PRESETS: dict[str, Preset] = {"qube_servo2": _qube_servo2()}
"""Presets by name."""


def preset(name: str) -> Preset:
    """The preset ``name``, or the plant file at the path ``name`` (``*.json``, :mod:`furuta_jax.rig.plant_file`)
    on its rig; ``ValueError`` naming ``--preset`` and the known names (or ``--plant`` and the file's problem).
    ``"NAME/READING"`` is preset NAME with the arm-inertia reading READING (:func:`preset_plant`; how
    :class:`~furuta_jax.rig.RigSettings` names a preset with ``arm_inertia="published"``)."""
    from furuta_jax.rig.plant_file import file_stamp, is_plant_file

    if is_plant_file(name):
        return _plant_preset(name, file_stamp(name))
    base, _, reading = name.partition("/") if isinstance(name, str) else (name, "", "")
    try:
        rig = PRESETS[base]
    except (KeyError, TypeError):
        raise ValueError(f"--preset must be one of {list(PRESETS)}; got {name!r}") from None
    if not reading:
        return rig
    return dataclasses.replace(rig, name=name, params=preset_plant(base, reading))


def preset_plant(name: str, arm_inertia: str | None = None) -> FurutaParams:
    """The plant of preset ``name`` with the arm-inertia reading ``arm_inertia`` (:data:`ARM_INERTIA`;
    ``None``: the default, ``"rod-end"``). ``ValueError`` names ``--arm-inertia``."""
    rig = preset(name)
    if arm_inertia in (None, ARM_INERTIA[0]):
        return rig.params
    if _is_file(name):
        raise ValueError("--arm-inertia: a plant file (--plant) holds its own arm inertia J1; drop --arm-inertia")
    rig = preset(name.partition("/")[0])
    if arm_inertia not in ARM_INERTIA:
        raise ValueError(f"--arm-inertia must be one of {list(ARM_INERTIA)}; got {arm_inertia!r}")
    if rig.published_J1 is None:
        raise ValueError(f"--arm-inertia published: the preset {name} has one arm inertia only")
    return dataclasses.replace(rig.params, J1=rig.published_J1)


@functools.lru_cache(maxsize=16)
def _plant_preset(path: str, stamp: tuple) -> Preset:
    """A plant file as a :class:`Preset` (cached per file version: ``stamp``)."""
    from furuta_jax.rig.plant_file import read_plant_file

    data = read_plant_file(path)
    base = None if data["preset"] is None else preset(data["preset"])
    try:
        params = FurutaParams(**data["params"])
    except ValueError as e:
        raise ValueError(f"--plant: {path}: {e}") from None
    return Preset(name=path, params=params, motor=base and base.motor, friction=data["friction"],
                  encoder_counts=base and base.encoder_counts, ts=base and base.ts,
                  source=f"plant file {path}" + (f" on the {base.name} rig" if base else ""), base=data["preset"])


_HAND_SET = {"qube_servo2": {"swing_up": {"k_energy": 20.0, "a_max": 60.0}}}
"""Options per preset and controller set by hand (:attr:`~furuta_jax.controllers.registry.RigDesign.options`):
the swing-up gains (experiments/swing_up.py --qube): on the QUBE the
default pump (k_E = 5, a_max = 20 rad/s^2) stalls at E = -0.15 m2 g l2 against the pendulum's
viscous friction."""


@functools.lru_cache(maxsize=8)
def _linear_design(values: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A (4, 4), B (4,), K_LQR (4,)) of the plant with these FurutaParams values, the paper's Q, R (cached)."""
    import jax
    import jax.numpy as jnp

    from furuta_jax.model.linear import linearize, lqr

    with jax.ensure_compile_time_eval():
        A, B = linearize(FurutaParams(**dict(zip(FIELDS, values))))
        K, _ = lqr(A, B, jnp.asarray(paper.Q), paper.R)
    return np.asarray(A, float), np.asarray(B, float), np.asarray(K, float)


def _is_file(name) -> bool:
    from furuta_jax.rig.plant_file import is_plant_file

    return is_plant_file(name)


def _values(params: FurutaParams) -> tuple:
    return tuple(float(getattr(params, n)) for n in FIELDS)


def design_options(controller: str, name: str | None, assignment: str = "as_printed",
                   plant: FurutaParams | None = None) -> dict[str, Any]:
    """The controller's options redesigned for preset ``name`` by its registry entry's ``redesign``
    ({} without a preset, or for a law registered without one): see the module docstring.
    ``plant``: the plant to redesign on in place of the preset's (an arm-inertia reading, a fitted plant)."""
    if name is None:
        return {}
    from furuta_jax.controllers.registry import RigDesign, controller_entry

    entry = controller_entry(controller)
    if entry.redesign is None:
        return {}
    rig = preset(name)
    plant = rig.params if plant is None else plant
    A, B, K = _linear_design(_values(plant))
    hand = rig.base if rig.name == name and _is_file(name) else name.partition("/")[0]  # a plant file: its rig's
    design = RigDesign(A=A, B=B, K=K, params=plant, options=_HAND_SET.get(hand, {}).get(controller, {}))
    return entry.redesign(design, assignment)


def make_controller(controller: str, preset_name: str | None = None, plant: FurutaParams | None = None, **options):
    """:func:`furuta_jax.controllers.registry.make_controller` with preset ``preset_name``'s design
    (:func:`design_options`, on ``plant`` when given) as the defaults; options given (not ``None``) win,
    except a named sliding surface (``K="printed"`` or ``"lqr"``), which a preset replaces by its K_LQR."""
    from furuta_jax.controllers import registry

    given = {k: v for k, v in options.items() if v is not None}
    if preset_name is not None and isinstance(given.get("K"), str):
        given.pop("K")
    defaults = design_options(controller, preset_name, given.get("assignment", "as_printed"), plant)
    return registry.make_controller(controller, **{**defaults, **given})
