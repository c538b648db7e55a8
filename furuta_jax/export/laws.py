"""The built-in laws written into a :class:`~furuta_jax.export.program.Program`.

Each function mirrors its law's JAX methods (``sampled_init``, ``sampled_control``,
``sampled_update``) operation by operation and in the same order, so the generated code rounds
as the simulation does; a law's constants become named constants of the program. Zero entries
of the constant matrices are left out of the sums (adding 0 * x changes no finite value).
"""

from __future__ import annotations

import math

import numpy as np

from furuta_jax.controllers.coupled_smc import CoupledSmc
from furuta_jax.controllers.ndo_smc import NdoSmc
from furuta_jax.controllers.observer import channel_gains
from furuta_jax.controllers.state_feedback import StateFeedback
from furuta_jax.controllers.swing_up import SwingUp
from furuta_jax.export.program import Expr, Program, both, call, clip, either, fmod_floor, lift, sign, where
from furuta_jax.export.step import SampledController

__all__ = ["build_program", "LAWS", "law_title"]


def _vector(prog: Program, name: str, values) -> list:
    """Constants name_0, name_1, ... (``None`` for an exact zero: left out of sums)."""
    return [None if float(v) == 0.0 else prog.const(f"{name}_{i}", v) for i, v in enumerate(np.asarray(values, float))]


def _matrix(prog: Program, name: str, values) -> list:
    values = np.asarray(values, float)
    return [[None if float(v) == 0.0 else prog.const(f"{name}_{i}_{j}", v) for j, v in enumerate(row)]
            for i, row in enumerate(values)]


def _dot(a: list, b: list) -> Expr:
    """sum_i a_i b_i in index order (``linalg.dot``), the zero constants left out."""
    out = None
    for x, y in zip(a, b):
        if x is None or y is None:
            continue
        out = x * y if out is None else out + x * y
    return lift(0.0) if out is None else out


def _sat(x):
    return clip(x, -1.0, 1.0)


def _safe_power(prog: Program, x, gamma):
    ax = prog.let(call("fabs", x), "ax")
    return where(ax > 0.0, call("exp", gamma * call("log", ax)), 0.0)


# ----------------------------------------------------------------------------- state feedback


def _state_feedback(prog: Program, law: StateFeedback, aux, z):
    return [], None, -_dot(_vector(prog, "K", law.K), z), lambda u: []


# ----------------------------------------------------------------------------- NDO-SMC


class _Ndo:
    """The NDO-SMC's constants in a program, and its three sampled methods as emitters."""

    def __init__(self, prog: Program, law: NdoSmc, aux, prefix: str = ""):
        self.prog, self.law = prog, law
        P = prefix
        self.K = _vector(prog, P + "K", law.K)
        self.A = _matrix(prog, P + "A", law.A)
        self.B = _vector(prog, P + "B", law.B)
        kd, kz = (np.asarray(g, float) for g in channel_gains(np.asarray(law.p, float), law.assignment))
        self.kd, self.kz = _vector(prog, P + "kd", kd), _vector(prog, P + "kz", kz)
        self.c1, self.c2 = prog.const(P + "c1", law.c1), prog.const(P + "c2", law.c2)
        self.gamma, self.Omega = prog.const(P + "gamma", law.gamma), prog.const(P + "Omega", law.Omega)
        Phi, Gamma = aux
        self.Phi, self.Gamma = _matrix(prog, P + "Phi", Phi), _matrix(prog, P + "Gamma", Gamma)

    @staticmethod
    def initial(z):
        return [z[1], lift(0.0), z[3], lift(0.0)]

    def control(self, s, z):
        prog, law, K = self.prog, self.law, self.K
        xc = [prog.let(s[0] - z[1], "e2"), s[1], prog.let(s[2] - z[3], "e4"), s[3]]
        KB = prog.let(_dot(K, self.B), "KB")
        sigma = prog.let(_dot(K, z), "sigma")
        if law.compensation == "consistent":
            comp = _dot([K[1], K[3]], [xc[1], xc[3]])
        elif law.compensation == "unweighted":
            comp = xc[1] + xc[3]
        else:
            comp = _dot([self.kd[0], self.kd[1]], [xc[0], xc[2]])
        comp = prog.let(comp, "comp")
        switching = prog.let(-self.c1 * _safe_power(prog, sigma, self.gamma) * _sat(sigma / self.Omega) - self.c2 * sigma,
                             "switching")
        Az = [prog.let(_dot(row, z), "Az") for row in self.A]
        return (-_dot(K, Az) + comp + switching) / KB

    def update(self, s, z, u):
        w = []
        for j, row in enumerate((1, 3)):
            nominal = _dot(self.A[row], z) + _dot([self.B[row]], [u])
            kz, kd = self.kz[j], self.kd[j]
            w += [self.prog.let(nominal + _dot([kz], [z[row]]), "w"), self.prog.let(_dot([None if kd is None else -kd], [z[row]]), "w")]
        return [_dot(self.Phi[i], s) + _dot(self.Gamma[i], w) for i in range(4)]


def _ndo_smc(prog: Program, law: NdoSmc, aux, z):
    ndo = _Ndo(prog, law, aux)
    s = [prog.declare(f"s{i}") for i in range(4)]
    return s, ndo.initial, ndo.control(s, z), lambda u: ndo.update(s, z, u)


# ----------------------------------------------------------------------------- coupled SMC


def _params(prog: Program, params, prefix: str):
    return {n: prog.const(prefix + n, getattr(params, n)) for n in ("m2", "l1", "l2", "J1", "J2", "g")}


def _coupled_smc(prog: Program, law: CoupledSmc, aux, z):
    p = _params(prog, law.params, "")
    c_p, c_c, lam, k = (prog.const(n, getattr(law, n)) for n in ("c_p", "c_c", "lam", "k"))
    sin2, cos2 = prog.let(call("sin", z[2]), "sin"), prog.let(call("cos", z[2]), "cos")
    d11 = prog.let(p["J1"] + p["m2"] * (p["l1"] * p["l1"] + p["l2"] * p["l2"] * (sin2 * sin2)), "d11")
    d12 = prog.let(p["m2"] * p["l1"] * p["l2"] * cos2, "d12")
    d22 = prog.let(p["J2"] + p["m2"] * (p["l2"] * p["l2"]), "d22")
    det = prog.let(d11 * d22 - d12 * d12, "det")
    c12 = prog.let(-p["m2"] * p["l2"] * p["l1"] * sin2 * z[3], "c12")
    g2 = prog.let(-p["m2"] * p["g"] * p["l2"] * sin2, "g2")
    g_p, g_c = prog.let(d22 / det, "g_p"), prog.let(-d12 / det, "g_c")
    f_p = prog.let(-(c12 * d22 * z[3] - d12 * g2) / det, "f_p")
    f_c = prog.let((c12 * d12 * z[3] - d11 * g2) / det, "f_c")
    sigma = prog.let(lam * (z[1] + c_p * z[0]) + (z[3] + c_c * z[2]), "sigma")
    num = prog.let(lam * (-f_p - c_p * z[1]) + (-f_c - c_c * z[3]) - k * sign(sigma), "num")
    return [], None, num / (lam * g_p + g_c), lambda u: []


# ----------------------------------------------------------------------------- swing-up


def _swing_up(prog: Program, law: SwingUp, aux, z):
    ndo = _Ndo(prog, law.balance, aux)
    p = _params(prog, law.params, "sw_")
    names = ("k_energy", "a_max", "k_p", "k_d", "e_target", "catch_angle", "catch_rate", "catch_arm_rate", "u_limit")
    c = {n: prog.const(n, getattr(law, n)) for n in names}
    s = [prog.declare(f"s{i}") for i in range(4)] + [prog.declare("latch")]

    def wrap(phi):  # swing_up.wrap_angle: pi - mod(pi - phi, 2 pi)
        return math.pi - fmod_floor(math.pi - phi, 2.0 * math.pi)

    def initial(z0):
        zw = [z0[0], z0[1], wrap(z0[2]), z0[3]]
        return ndo.initial(zw) + [lift(0.0)]

    zw = [z[0], z[1], prog.let(wrap(z[2]), "phi2_wrapped"), z[3]]
    phi2w = zw[2]
    box = both(both(call("fabs", phi2w) <= c["catch_angle"], call("fabs", z[3]) <= c["catch_rate"]),
               call("fabs", z[1]) <= c["catch_arm_rate"])
    inside = both(box, phi2w * z[3] <= 0.0)
    on = prog.let(where(either(s[4] > 0.0, inside), 1.0, 0.0), "handed_over")
    is_on = on > 0.0
    if law.observer == "running":
        ndo_s = s[:4]
    else:
        fresh = ndo.initial(zw)
        ndo_s = [prog.let(where(s[4] > 0.0, s[i], fresh[i]), "ndo") for i in range(4)]
    balance = prog.let(ndo.control(ndo_s, zw), "u_balance")
    # swing_torque on the raw state (computed torque of the nominal model)
    sin2, cos2 = prog.let(call("sin", z[2]), "sin"), prog.let(call("cos", z[2]), "cos")
    mgl = prog.let(p["m2"] * p["g"] * p["l2"], "mgl")
    direction = where(z[3] * cos2 >= 0.0, 1.0, -1.0)
    inertia = p["J2"] + p["m2"] * (p["l2"] * p["l2"])
    energy = 0.5 * inertia * (z[3] * z[3]) + p["m2"] * p["g"] * p["l2"] * (call("cos", z[2]) - 1.0)
    error = prog.let(energy / mgl - c["e_target"], "energy_error")
    acc = prog.let(c["a_max"] * _sat(c["k_energy"] * error * direction) - c["k_p"] * z[0] - c["k_d"] * z[1], "a")
    b = prog.let(p["m2"] * p["l1"] * p["l2"], "b")
    cc = prog.let(p["J2"] + p["m2"] * (p["l2"] * p["l2"]), "c")
    h = prog.let(p["m2"] * (p["l2"] * p["l2"]) * sin2 * cos2, "h")
    d11 = prog.let(p["J1"] + p["m2"] * (p["l1"] * p["l1"] + p["l2"] * p["l2"] * (sin2 * sin2)), "d11")
    phi2dd = prog.let((h * (z[1] * z[1]) + mgl * sin2 - b * cos2 * acc) / cc, "phi2dd")
    swing = d11 * acc + b * cos2 * phi2dd + 2.0 * h * z[1] * z[3] - b * sin2 * (z[3] * z[3])
    swing = prog.let(clip(swing, -c["u_limit"], c["u_limit"]), "u_swing")

    def update(u):
        new = ndo.update(ndo_s, zw, u)
        if law.observer == "reset":
            new = [where(is_on, n, o) for n, o in zip(new, ndo_s)]
        return new + [on]

    return s, initial, where(is_on, balance, swing), update


LAWS = {StateFeedback: _state_feedback, NdoSmc: _ndo_smc, CoupledSmc: _coupled_smc, SwingUp: _swing_up}
"""The laws that can be exported, by class."""


def law_title(controller) -> str:
    names = {StateFeedback: "state feedback u = -K z", NdoSmc: "NDO-based sliding mode controller",
             CoupledSmc: "coupled sliding mode controller", SwingUp: "energy swing-up handing over to an NDO-SMC"}
    return names[type(controller)]


def build_program(sampled: SampledController) -> Program:
    """The :class:`Program` of a sampled controller: velocity filter, law, torque limit, state update
    (the order of :meth:`SampledController.step`). ``ValueError`` for a law not in :data:`LAWS`."""
    law = sampled.controller
    emit = LAWS.get(type(law))
    if emit is None:
        raise ValueError(f"export supports the controllers {sorted(c.__name__ for c in LAWS)}; got {type(law).__name__}")
    aux = sampled.prepare()
    prog = Program(f"furuta-jax sampled controller: {law_title(law)}, Ts = {sampled.Ts:g} s", sampled.Ts)
    a = prog.const("a", float(sampled.filter_pole()))
    ts = prog.const("Ts", sampled.Ts)
    u_max = prog.const("u_max", float(sampled.u_max))
    prev = [prog.declare("prev1"), prog.declare("prev2")]
    vel = [prog.declare("vel1"), prog.declare("vel2")]
    phi = [prog.input("phi1"), prog.input("phi2")]
    v = [prog.let(a * vel[i] + (1.0 - a) * (phi[i] - prev[i]) / ts, f"v{i + 1}") for i in range(2)]
    z = [phi[0], v[0], phi[1], v[1]]
    state, initial, u_cmd, update = emit(prog, law, aux, z)
    u = prog.let(clip(prog.let(u_cmd, "u_cmd"), -u_max, u_max), "u")
    new = update(u)
    z0 = [prog.input("phi1_0"), lift(0.0), prog.input("phi2_0"), lift(0.0)]
    for name, e in zip(("prev1", "prev2", "vel1", "vel2"), (z0[0], z0[2], lift(0.0), lift(0.0))):
        prog.set_initial(name, e)
    if initial is not None:
        for var, e in zip(state, initial(z0)):
            prog.set_initial(var.args[0], e)
    for var, e in zip(state, new):
        prog.update(var.args[0], e)
    for var, e in zip(prev + vel, phi + v):
        prog.update(var.args[0], e)
    prog.output(u)
    return prog
