"""External disturbances d_c1, d_c2 added to the arm and pendulum accelerations z2', z4'.

A disturbance is a pytree dataclass deriving from :class:`Disturbance` whose
``__call__(t)`` maps times ``t`` (any shape, s) to an array of shape ``t.shape + (2,)``
in rad/s^2: ``[..., 0]`` enters z2' (arm), ``[..., 1]`` enters z4' (pendulum). It depends
on time only, so the simulator evaluates it for every step of a chunk up front, outside
the per-trajectory loop. Built in: :class:`Sinusoids` (the paper's), :class:`NoDisturbance`,
:class:`Step`, :class:`SumOfSines`, :class:`BandLimitedNoise`, :class:`TimeFunction`;
they compose with ``d1 + d2`` (:class:`Sum`) and ``factor * d`` (:class:`Scaled`).
Write your own by subclassing::

    @fj.pytree_dataclass
    class Ramp(fj.Disturbance):
        rate: float = 0.1

        def __call__(self, t):
            t = jnp.asarray(t)
            return jnp.stack([jnp.zeros_like(t), self.rate * t], axis=-1)

Fields given as Python numbers and tuples are checked, not converted, so a
:class:`~furuta_jax.sim.simulation.SimConfig` holding them stays hashable.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.pytree import check, pytree_dataclass, set_fields, static_field

__all__ = ["Disturbance", "Sinusoids", "NoDisturbance", "Scaled", "Sum", "Step", "SumOfSines", "BandLimitedNoise",
           "TimeFunction", "MAX_NOISE_TERMS"]

MAX_NOISE_TERMS = 5000
"""Most sinusoids in a :class:`BandLimitedNoise` (``cutoff * t_max``); evaluating it on M
times takes ~2 M N floats of memory."""


def _finite(shape):
    return lambda v: v.shape == shape and np.all(np.isfinite(v))


class Disturbance:
    """Base class of external disturbances (see the module docstring for the contract)."""

    def __call__(self, t) -> jnp.ndarray:  # pragma: no cover - the contract
        raise NotImplementedError

    def validate(self) -> "Disturbance":
        """Raise ``ValueError`` for fields outside their range (none by default)."""
        return self

    def scaled(self, factor) -> "Scaled":
        """This disturbance multiplied by ``factor`` (0 switches it off; a leaf, so a batch
        of cases can switch it per case without retracing)."""
        return Scaled(self, factor)

    def __add__(self, other):
        if not isinstance(other, Disturbance):
            return NotImplemented
        terms = lambda d: d.terms if isinstance(d, Sum) else (d,)  # noqa: E731
        return Sum(terms(self) + terms(other))

    def __radd__(self, other):
        # ``sum([d1, d2])`` starts from 0.
        if isinstance(other, (int, float)) and other == 0:
            return self
        return NotImplemented

    def __mul__(self, factor):
        if isinstance(factor, Disturbance):
            return NotImplemented
        return Scaled(self, factor)

    __rmul__ = __mul__


def _sines(t, amplitude, omega, phase):
    """sum_k amplitude[k, j] sin(omega[k] t + phase[k, j]) for j = 0, 1: shape t.shape + (2,).

    Written as sin(w t) (a cos p) + cos(w t) (a sin p), so memory is 2 M n, not 2 M n 2."""
    wt = jnp.asarray(t)[..., None] * omega
    return jnp.sin(wt) @ (amplitude * jnp.cos(phase)) + jnp.cos(wt) @ (amplitude * jnp.sin(phase))


@pytree_dataclass
class Sinusoids(Disturbance):
    """The paper's form: d_cj = amplitude[j] sin(omega t + phase[j]).

    The defaults are the paper's d_c1 = sin(0.3 t), d_c2 = 0.5 sin(pi/2 + 0.3 t).

    Attributes:
        amplitude: (2,) amplitudes (rad/s^2). omega: angular frequency (rad/s).
        phase: (2,) phases (rad).
    """

    amplitude: Any = (1.0, 0.5)
    omega: Any = 0.3
    phase: Any = (0.0, math.pi / 2)

    def __check_init__(self) -> None:
        check("Sinusoids.amplitude", self.amplitude, _finite((2,)), "2 finite numbers (rad/s^2)")
        check("Sinusoids.phase", self.phase, _finite((2,)), "2 finite numbers (rad)")
        check("Sinusoids.omega", self.omega, _finite(()), "a finite number (rad/s)")

    def __call__(self, t) -> jnp.ndarray:
        t = jnp.asarray(t)
        return jnp.asarray(self.amplitude) * jnp.sin(self.omega * t[..., None] + jnp.asarray(self.phase))


@pytree_dataclass
class NoDisturbance(Disturbance):
    """No external disturbance."""

    def __call__(self, t) -> jnp.ndarray:
        t = jnp.asarray(t)
        return jnp.zeros(t.shape + (2,), dtype=t.dtype)


@pytree_dataclass
class Scaled(Disturbance):
    """``factor`` times another disturbance (``d.scaled(factor)`` or ``factor * d``).

    Attributes:
        disturbance: the disturbance scaled. factor: a scalar multiplier (0 switches it off).
    """

    disturbance: Disturbance
    factor: Any = 1.0

    def __check_init__(self) -> None:
        if not isinstance(self.disturbance, Disturbance):
            raise ValueError(f"Scaled.disturbance must be a Disturbance; got {type(self.disturbance).__name__}")
        check("Scaled.factor", self.factor, lambda v: np.all(np.isfinite(v)), "a finite number")

    def validate(self) -> "Scaled":
        self.disturbance.validate()
        return self

    def __call__(self, t) -> jnp.ndarray:
        return self.factor * self.disturbance(t)


@pytree_dataclass
class Sum(Disturbance):
    """The sum of several disturbances (``d1 + d2 + ...`` builds one, flattening nested sums).

    Attributes:
        terms: a non-empty tuple of disturbances (a list is converted).
    """

    terms: tuple

    def __check_init__(self) -> None:
        terms = tuple(self.terms) if isinstance(self.terms, (list, tuple)) else None
        if not terms or not all(isinstance(d, Disturbance) for d in terms):
            raise ValueError(f"Sum.terms must be a non-empty tuple of Disturbances; got {self.terms!r}")
        set_fields(self, terms=terms)

    def validate(self) -> "Sum":
        for d in self.terms:
            d.validate()
        return self

    def __call__(self, t) -> jnp.ndarray:
        out = self.terms[0](t)
        for d in self.terms[1:]:
            out = out + d(t)
        return out


@pytree_dataclass
class Step(Disturbance):
    """A step: d_cj = size[j] for t >= t0[j], 0 before (rad/s^2).

    Linear in ``size`` (differentiable there); the jump in t is hard, so the gradient with
    respect to ``t0`` is 0.

    Attributes:
        t0: switch-on time (s), a number or (2,) per channel. size: (2,) step sizes (rad/s^2).
    """

    t0: Any = 1.0
    size: Any = (0.0, 0.3)

    def __check_init__(self) -> None:
        check("Step.t0", self.t0, lambda v: v.shape in ((), (2,)) and np.all(np.isfinite(v)),
              "a finite number or 2 finite numbers (s)")
        check("Step.size", self.size, _finite((2,)), "2 finite numbers (rad/s^2)")

    def __call__(self, t) -> jnp.ndarray:
        t = jnp.asarray(t)
        size = jnp.asarray(self.size, t.dtype)
        return jnp.where(t[..., None] >= jnp.asarray(self.t0), size, jnp.zeros_like(size))


@pytree_dataclass
class SumOfSines(Disturbance):
    """n sinusoids per channel: d_cj = sum_k amplitude[k, j] sin(omega[k] t + phase[k, j]).

    The defaults are the paper's :class:`Sinusoids` as one term.

    Attributes:
        amplitude: (n, 2) amplitudes (rad/s^2). omega: (n,) angular frequencies (rad/s).
        phase: (n, 2) phases (rad).
    """

    amplitude: Any = ((1.0, 0.5),)
    omega: Any = (0.3,)
    phase: Any = ((0.0, math.pi / 2),)

    def __check_init__(self) -> None:
        check("SumOfSines.omega", self.omega, lambda v: v.ndim == 1 and v.size >= 1 and np.all(np.isfinite(v)),
              "n >= 1 finite numbers (rad/s)")
        n = np.shape(self.omega)[0]
        check("SumOfSines.amplitude", self.amplitude, _finite((n, 2)), f"({n}, 2) finite numbers (rad/s^2), n = len(omega)")
        check("SumOfSines.phase", self.phase, _finite((n, 2)), f"({n}, 2) finite numbers (rad), n = len(omega)")

    def __call__(self, t) -> jnp.ndarray:
        t = jnp.asarray(t)
        return _sines(t, jnp.asarray(self.amplitude, t.dtype), jnp.asarray(self.omega, t.dtype),
                      jnp.asarray(self.phase, t.dtype))


@pytree_dataclass
class BandLimitedNoise(Disturbance):
    """Seeded band-limited noise, a random-phase multisine: a function of t only.

    Per channel j, d_cj(t) = std[j] sqrt(2/N) sum_{k=1..N} cos(2 pi k t / t_max + phi_kj),
    N = floor(cutoff * t_max), the phases phi uniform in [0, 2 pi) drawn from ``seed`` (the
    two channels independent). The spectrum is flat up to ``cutoff`` and exactly 0 above;
    the standard deviation over any window of length t_max (and over the phases) is
    ``std``; the values are nearly Gaussian for large N. The signal repeats with period
    t_max, so set t_max to at least the simulation horizon.

    ``seed`` is a leaf (an integer, not differentiated): the same seed gives identical
    values (also with and without float64: phases are drawn in float32), and a Monte Carlo
    over noise seeds is a ``vmap``, e.g. ``jax.vmap(lambda s: rollout(ctrl, params, z0,
    SimConfig(disturbance=BandLimitedNoise(seed=s))))(jnp.arange(64))``. ``cutoff`` and
    ``t_max`` are static (they set N). For ``jax.grad`` with respect to ``std``,
    differentiate a function of ``std``, not of the whole object (its integer seed).

    Attributes:
        std: (2,) standard deviations (rad/s^2), >= 0. cutoff: bandwidth (Hz), static.
        seed: integer >= 0, a leaf. t_max: period (s), static; 1 <= cutoff * t_max <= 5000.
    """

    std: Any = (0.1, 0.1)
    cutoff: float = static_field(default=5.0)
    seed: Any = 0
    t_max: float = static_field(default=20.0)

    def __check_init__(self) -> None:
        check("BandLimitedNoise.std", self.std, lambda v: v.shape == (2,) and np.all(np.isfinite(v) & (v >= 0)),
              "2 finite numbers >= 0 (rad/s^2)")
        check("BandLimitedNoise.seed", self.seed,
              lambda v: v.shape == () and np.issubdtype(v.dtype, np.integer) and v >= 0, "an integer >= 0")
        for name in ("cutoff", "t_max"):
            value = getattr(self, name)
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0
            check(f"BandLimitedNoise.{name}", value, ok,
                  f"a finite number > 0 ({'Hz' if name == 'cutoff' else 's'}), static (no array)")
        check("BandLimitedNoise.cutoff", self.cutoff, 1 <= self.n_terms <= MAX_NOISE_TERMS,
              f"such that 1 <= cutoff * t_max <= {MAX_NOISE_TERMS} (t_max = {self.t_max:g} s)")

    @property
    def n_terms(self) -> int:
        """N, the number of sinusoids per channel (floor(cutoff * t_max))."""
        return int(math.floor(self.cutoff * self.t_max * (1 + 1e-12)))

    def phases(self) -> jnp.ndarray:
        """The (N, 2) phases (rad) drawn from ``seed``."""
        key = jax.random.PRNGKey(jnp.asarray(self.seed))
        return jax.random.uniform(key, (self.n_terms, 2), jnp.float32, 0.0, 2 * math.pi)

    def __call__(self, t) -> jnp.ndarray:
        t = jnp.asarray(t)
        n = self.n_terms
        omega = jnp.arange(1, n + 1, dtype=t.dtype) * (2 * math.pi / self.t_max)
        amplitude = jnp.broadcast_to(jnp.asarray(self.std, t.dtype) * math.sqrt(2.0 / n), (n, 2))
        # cos(x + p) = sin(x + p + pi/2)
        return _sines(t, amplitude, omega, self.phases().astype(t.dtype) + math.pi / 2)


@pytree_dataclass
class TimeFunction(Disturbance):
    """A user function of time: d(t) = fn(t), broadcast to t.shape + (2,) (rad/s^2).

    ``fn`` must be traceable by JAX (``jnp``, not ``np``) and return an array broadcastable
    to ``t.shape + (2,)``; this is checked once, at construction, on a probe time array.
    It is a static field: define it once (a new lambda each time recompiles).

    Attributes:
        fn: callable t -> (..., 2) array, static.
    """

    fn: Callable = static_field()

    def __check_init__(self) -> None:
        if not callable(self.fn):
            raise ValueError(f"TimeFunction.fn must be a callable of t; got {self.fn!r}")
        probe = jax.ShapeDtypeStruct((5,), jnp.result_type(float))
        try:
            shape = jax.eval_shape(self.fn, probe).shape
        except Exception as err:  # noqa: BLE001 - any failure of the user's function
            raise ValueError(f"TimeFunction.fn must be a JAX-traceable function of t; calling it on t of shape (5,) "
                             f"raised {type(err).__name__}: {err}") from None
        try:
            ok = np.broadcast_shapes(shape, (5, 2)) == (5, 2)
        except ValueError:
            ok = False
        if not ok:
            raise ValueError("TimeFunction.fn must return an array broadcastable to t.shape + (2,); "
                             f"on t of shape (5,) it returned shape {shape}")

    def __call__(self, t) -> jnp.ndarray:
        t = jnp.asarray(t)
        return jnp.broadcast_to(jnp.asarray(self.fn(t), t.dtype), t.shape + (2,))
