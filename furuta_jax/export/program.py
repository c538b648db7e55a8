"""One description of a sampled controller's computation, written out as C99 or as Python.

A :class:`Program` holds the named constants (doubles), the state (doubles), the statements that
set the state from the first reading (``init``) and the statements of one sample (``step``: locals,
then the new state, then the torque). Expressions are built with :class:`Expr` (operators and the
functions below) in the order the JAX code evaluates them, so both outputs round like it does.
The renderers in this module are the only place that knows either language's syntax.
"""

from __future__ import annotations

import math

__all__ = ["Expr", "Program", "where", "call", "clip", "sign", "fmod_floor", "both", "either", "render_c", "render_python"]

_FUNCTIONS = ("sin", "cos", "exp", "log", "fabs", "tanh")
"""Functions of C's math.h with the same name in Python's math module."""
_HELPERS = ("clip", "sign", "fmod_floor")
"""Functions the generated file defines (prefixed ``fc_``): jnp.clip, jnp.sign, jnp.mod."""
_BINARY = ("+", "-", "*", "/", "<", "<=", ">", ">=")


class Expr:
    """A node of an expression: ``(op, args)``; leaves are numbers, constants, locals and state."""

    __slots__ = ("op", "args")

    def __init__(self, op: str, args: tuple):
        self.op, self.args = op, args

    def _bin(self, op, other, swap=False):
        other = lift(other)
        return Expr(op, (other, self) if swap else (self, other))

    __add__ = lambda self, o: self._bin("+", o)  # noqa: E731
    __radd__ = lambda self, o: self._bin("+", o, True)  # noqa: E731
    __sub__ = lambda self, o: self._bin("-", o)  # noqa: E731
    __rsub__ = lambda self, o: self._bin("-", o, True)  # noqa: E731
    __mul__ = lambda self, o: self._bin("*", o)  # noqa: E731
    __rmul__ = lambda self, o: self._bin("*", o, True)  # noqa: E731
    __truediv__ = lambda self, o: self._bin("/", o)  # noqa: E731
    __rtruediv__ = lambda self, o: self._bin("/", o, True)  # noqa: E731
    __lt__ = lambda self, o: self._bin("<", o)  # noqa: E731
    __le__ = lambda self, o: self._bin("<=", o)  # noqa: E731
    __gt__ = lambda self, o: self._bin(">", o)  # noqa: E731
    __ge__ = lambda self, o: self._bin(">=", o)  # noqa: E731

    def __neg__(self):
        return Expr("neg", (self,))


def lift(value) -> Expr:
    """A number as a literal node (an :class:`Expr` unchanged)."""
    if isinstance(value, Expr):
        return value
    value = float(value)
    if math.isnan(value):
        raise ValueError("a generated controller cannot hold NaN")
    return Expr("num", (value,))


def call(name: str, x) -> Expr:
    """``name(x)`` for a math function of :data:`_FUNCTIONS`."""
    assert name in _FUNCTIONS, name
    return Expr("call", (name, lift(x)))


def where(cond: Expr, a, b) -> Expr:
    """``a`` where ``cond`` holds, else ``b`` (jnp.where of scalars)."""
    return Expr("where", (cond, lift(a), lift(b)))


def both(a: Expr, b: Expr) -> Expr:
    """Logical and of two conditions."""
    return Expr("and", (a, b))


def either(a: Expr, b: Expr) -> Expr:
    """Logical or of two conditions."""
    return Expr("or", (a, b))


def clip(x, lo, hi) -> Expr:
    """jnp.clip(x, lo, hi) = min(max(x, lo), hi)."""
    return Expr("helper", ("clip", lift(x), lift(lo), lift(hi)))


def sign(x) -> Expr:
    """jnp.sign: -1, 0 or 1."""
    return Expr("helper", ("sign", lift(x)))


def fmod_floor(x, y) -> Expr:
    """jnp.mod (the result has the sign of y), from the exact C fmod."""
    return Expr("helper", ("fmod_floor", lift(x), lift(y)))


class Program:
    """Constants, state and the two procedures of a sampled controller (module docstring).

    Attributes:
        title: one line that says what the controller is.
        ts: sample period (s).
        inputs: the step's inputs (``phi1``, ``phi2``); the init's are ``phi1_0``, ``phi2_0``.
    """

    inputs = ("phi1", "phi2")

    def __init__(self, title: str, ts: float):
        self.title, self.ts = title, float(ts)
        self.constants: dict[str, float] = {}
        self.state: list[str] = []
        self.init: list[tuple[str, Expr]] = []
        self.step: list[tuple[str, str, Expr]] = []  # ("let", name, e) | ("set", state, e) | ("return", "", e)
        self._count = 0

    def const(self, name: str, value) -> Expr:
        """A named constant (a double; the same name and value given again is one constant)."""
        value = float(value)
        if name in self.constants and self.constants[name] != value:
            raise ValueError(f"constant {name} given twice with different values")
        lift(value)  # no NaN
        self.constants[name] = value
        return Expr("const", (name,))

    def declare(self, name: str) -> Expr:
        """A state variable (a double the controller keeps between samples)."""
        self.state.append(name)
        return Expr("state", (name,))

    def input(self, name: str) -> Expr:
        return Expr("var", (name,))

    def set_initial(self, name: str, value) -> None:
        self.init.append((name, lift(value)))

    def let(self, value, hint: str = "t") -> Expr:
        """A local of the step holding ``value`` (evaluated once, in statement order)."""
        self._count += 1
        name = f"{hint}_{self._count}"
        self.step.append(("let", name, lift(value)))
        return Expr("var", (name,))

    def update(self, name: str, value) -> None:
        """The state variable's value for the next sample (assigned after every local)."""
        self.step.append(("set", name, lift(value)))

    def output(self, value) -> None:
        self.step.append(("return", "", lift(value)))


# ----------------------------------------------------------------------------- rendering


def _names(e: Expr, kind: str, out: set) -> set:
    """The names of the ``kind`` leaves ("var", "helper") under e, added to out."""
    if e.op == kind:
        out.add(e.args[0])
    for a in e.args:
        if isinstance(a, Expr):
            _names(a, kind, out)
    return out


def _live_step(program: Program) -> list:
    """The step's statements without the locals nothing uses (a law's unused intermediate)."""
    used: set = set()
    kept = []
    for kind, name, e in reversed(program.step):
        if kind == "let" and name not in used:
            continue
        _names(e, "var", used)
        kept.append((kind, name, e))
    return kept[::-1]


def _used(program: Program, kind: str) -> set:
    used: set = set()
    for e in [e for _, _, e in _live_step(program)] + [e for _, e in program.init]:
        _names(e, kind, used)
    return used


def _helpers(program: Program, texts: dict, sep: str) -> str:
    used = _used(program, "helper")
    return sep.join(texts[h] for h in _HELPERS if h in used)


def _constants(program: Program) -> dict:
    used = _used(program, "const")
    return {n: v for n, v in program.constants.items() if n in used}


def _number_c(v: float) -> str:
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    text = repr(v)
    return text if any(c in text for c in ".e") else text + ".0"


def _number_py(v: float) -> str:
    if math.isinf(v):
        return "math.inf" if v > 0 else "(-math.inf)"
    return repr(v)


class _Syntax:
    def __init__(self, number, const, state, logic, where, helper_prefix):
        self.number, self.const, self.state, self.logic, self._where, self.prefix = (number, const, state, logic, where,
                                                                                     helper_prefix)

    def expr(self, e: Expr) -> str:
        op, a = e.op, e.args
        if op == "num":
            return self.number(a[0])
        if op == "const":
            return self.const(a[0])
        if op == "state":
            return self.state(a[0])
        if op == "var":
            return a[0]
        if op == "neg":
            return f"(-{self.expr(a[0])})"
        if op in _BINARY:
            return f"({self.expr(a[0])} {op} {self.expr(a[1])})"
        if op in ("and", "or"):
            return f"({self.expr(a[0])} {self.logic[op]} {self.expr(a[1])})"
        if op == "where":
            return self._where(*(self.expr(x) for x in a))
        if op == "call":
            return f"{self.prefix[0]}{a[0]}({self.expr(a[1])})"
        if op == "helper":
            return f"fc_{a[0]}({', '.join(self.expr(x) for x in a[1:])})"
        raise AssertionError(op)


_C = _Syntax(_number_c, lambda n: f"FC_{n}", lambda n: f"c->{n}", {"and": "&&", "or": "||"},
             lambda c, a, b: f"({c} ? {a} : {b})", ("",))
_PY = _Syntax(_number_py, lambda n: n, lambda n: f"self.{n}", {"and": "and", "or": "or"},
              lambda c, a, b: f"({a} if {c} else {b})", ("math.",))

_C_HELPERS = {
    "clip": "static double fc_clip(double x, double lo, double hi) { return fmin(fmax(x, lo), hi); }",
    "sign": "static double fc_sign(double x) { return (double)((x > 0.0) - (x < 0.0)); }",
    "fmod_floor": "static double fc_fmod_floor(double x, double y)\n{\n    double r = fmod(x, y);\n"
                  "    return (r != 0.0 && ((r < 0.0) != (y < 0.0))) ? r + y : r;\n}",
}
_PY_HELPERS = {
    "clip": "def fc_clip(x, lo, hi):\n    return min(max(x, lo), hi)",
    "sign": "def fc_sign(x):\n    return float((x > 0.0) - (x < 0.0))",
    "fmod_floor": "def fc_fmod_floor(x, y):\n    r = math.fmod(x, y)\n"
                  "    return r + y if (r != 0.0 and ((r < 0.0) != (y < 0.0))) else r",
}


def render_c(program: Program, header_name: str = "furuta_controller.h") -> tuple[str, str]:
    """(header text, source text) of ``program`` as C99 (double precision, no allocation)."""
    fields = "\n".join(f"    double {n};" for n in program.state)
    header = f"""/* {program.title}
 * Generated by furuta-jax export; the constants below are the controller's.
 * Call furuta_controller_init once with the angles measured at t = 0 (rad), then
 * furuta_controller_step at every sample t_k = k FURUTA_CONTROLLER_TS with the measured
 * angles (rad; phi2 = 0 upright); it returns the torque (N m) to hold until t_k+1. */
#ifndef FURUTA_CONTROLLER_H
#define FURUTA_CONTROLLER_H

#define FURUTA_CONTROLLER_TS {_number_c(program.ts)} /* sample period, s */

typedef struct furuta_controller {{
{fields}
}} furuta_controller;

void furuta_controller_init(furuta_controller *c, double phi1_0, double phi2_0);
double furuta_controller_step(furuta_controller *c, double phi1, double phi2);

#endif /* FURUTA_CONTROLLER_H */
"""
    consts = "\n".join(f"static const double FC_{n} = {_number_c(v)};" for n, v in _constants(program).items())
    init = "\n".join(f"    c->{n} = {_C.expr(e)};" for n, e in program.init)
    body, sets, ret = [], [], "0.0"
    for kind, name, e in _live_step(program):
        if kind == "let":
            body.append(f"    const double {name} = {_C.expr(e)};")
        elif kind == "set":
            body.append(f"    const double next_{name} = {_C.expr(e)};")
            sets.append(f"    c->{name} = next_{name};")
        else:
            ret = _C.expr(e)
            body.append(f"    const double u = {ret};")
    source = f"""/* {program.title} (generated by furuta-jax export) */
#include <math.h>
#include "{header_name}"

{consts}

{_helpers(program, _C_HELPERS, chr(10) * 2)}

void furuta_controller_init(furuta_controller *c, double phi1_0, double phi2_0)
{{
    (void)phi1_0;
    (void)phi2_0;
{init}
}}

double furuta_controller_step(furuta_controller *c, double phi1, double phi2)
{{
{chr(10).join(body)}
{chr(10).join(sets)}
    return u;
}}
"""
    return header, source


def render_python(program: Program) -> str:
    """The text of a standard-library-only Python module with ``Controller(phi1_0, phi2_0).step(phi1, phi2)``."""
    consts = "\n".join(f"{n} = {_number_py(v)}" for n, v in _constants(program).items())
    init = "\n".join(f"        self.{n} = {_PY.expr(e)}" for n, e in program.init)
    body, sets = [], []
    for kind, name, e in _live_step(program):
        if kind == "let":
            body.append(f"        {name} = {_PY.expr(e)}")
        elif kind == "set":
            body.append(f"        next_{name} = {_PY.expr(e)}")
            sets.append(f"        self.{name} = next_{name}")
        else:
            body.append(f"        u = {_PY.expr(e)}")
    return f'''"""{program.title}

Generated by furuta-jax export (standard library only). Controller(phi1_0, phi2_0) with the
angles measured at t = 0 (rad), then step(phi1, phi2) at every sample t_k = k TS with the
measured angles (rad; phi2 = 0 upright) returns the torque (N m) to hold until t_k+1.
"""

import math

TS = {_number_py(program.ts)}  # sample period, s

{consts}


{_helpers(program, _PY_HELPERS, chr(10) * 3)}


class Controller:
    """The sampled controller; its state lives in the instance."""

    def __init__(self, phi1_0, phi2_0):
        phi1_0, phi2_0 = float(phi1_0), float(phi2_0)
{init}

    def step(self, phi1, phi2):
        """The torque (N m) for the angles (rad) measured at this sample."""
        phi1, phi2 = float(phi1), float(phi2)
{chr(10).join(body)}
{chr(10).join(sets)}
        return float(u)
'''

