"""Fuzz the ``furuta-jax`` command line: inputs generated from its option table, each outcome classified.

Every command's options are read from the parser (:func:`furuta_jax.cli.parsers.build_parser`);
an input is a short, valid base command line with one or two mutations: a bad number (NaN,
infinities, huge, negative, zero, a 400-digit integer, text), an empty or odd text, a repeated
option, a conflicting pair, or a bad file (missing, a folder, empty, not JSON, NaN tokens, big
integers, deep nesting, unknown keys, values out of range). Each runs in this process through
:func:`furuta_jax.cli.main.main` with a timeout (SIGALRM) and is classified:

- ``refused``: exit status 2 and one line on stderr (``furuta-jax CMD: error: ...``);
- ``ran``: exit status 0;
- ``refused, several lines`` / ``exit status N``: another status or a longer message;
- ``traceback``: an exception escaped ``main``;
- ``timeout``: still running after the timeout (a valid input that is slow, or a hang).

Run: ``python -m benchmarks.fuzz_cli --n 400 --seed 0 --timeout 30 --out results/fuzz_cli.json``
(a JSON with every input and its outcome, and the tally; ``--markdown`` prints the tally as a table).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import random
import signal
import sys
import tempfile
import time
from pathlib import Path

COMMANDS = ("evaluate", "map", "tune", "reproduce", "animate")

BASE = {  # short horizons: a valid input finishes in seconds once compiled
    "evaluate": ["evaluate", "--ic", "IC1", "--out", "{tmp}/e.json", "--t-final", "0.2", "--no-progress"],
    "map": ["map", "--out", "{tmp}/m", "--grid", "3", "--t-final", "0.2", "--no-progress"],
    "tune": ["tune", "--out", "{tmp}/t", "--t-final", "0.2", "--steps", "1", "--train-cases", "1", "--heldout-cases", "1",
             "--chunk-steps", "100", "--no-progress"],
    "reproduce": ["reproduce", "--out", "{tmp}/r", "--t-final", "0.2", "--no-sensitivity", "--no-budget", "--no-progress"],
    "animate": ["animate", "--out", "{tmp}/a.gif", "--t-final", "0.2", "--fps", "10", "--dpi", "20", "--no-progress"],
}

BAD_NUMBERS = ["nan", "inf", "-inf", "1e308", "1e400", "-1", "0", "1e-300", "x", "", " ", "1" * 400, "0x10", "1,2",
               "-0", "2.5", "1e9"]
BAD_INTEGERS = BAD_NUMBERS + ["4294967296", "-4294967297", "1.0", "1e3"]
BAD_TEXT = ["", " ", ",", "x", "all", "ndo_smc,", "..", "-", "--", "IC3", "1,2,3", "nan,0,0,0", "pi,0,0,0",
            "phi2=.pi:pi", "phi2=-1e308:1e308", "phi1=1:0", "phi9=0:1", "phi2=", "=", "phi1dot=1e400"]
INVALID_NUMBERS = ["nan", "inf", "-inf", "1e400", "x", "", "1" * 400]
"""Values no numeric option accepts (the seeded test sample draws from these)."""

FILES = {  # name -> contents (None: a folder; "missing": not created)
    "missing": "missing",
    "folder": None,
    "empty": "",
    "not_json": "{",
    "nan": '{"p1": NaN}',
    "big_int": '{"p1": ' + "1" * 400 + "}",
    "huge_int": '[{"ic": [' + "1" * 5000 + ", 0, 0, 0]}]",
    "deep": "[" * 100000 + "]" * 100000,
    "list": "[1, 2, 3]",
    "unknown_key": '{"nonsense": 1}',
    "case_stiff": '[' + ", ".join(['{"ic": [0.1, 0, 0.1, 0]}'] * 99 + ['{"ic": [0.1, 0, 0.1, 0], "scale": {"J1": 0.01}}']) + "]",
    "case_bad": '[{"ic": [0, 0, "x", 0]}]',
    "config_neg": '{"t_final": -1}',
    "config_ts": '{"ts": 1e7}',
    "config_lr": '{"learning_rate": 1e300}',
    "binary": "\udcff\udcfe",
    "toml_bad": "t_final = = 1",
}


def _options(command: str):
    """(option string, action) of every option of ``command`` but --help."""
    from furuta_jax.cli.options import _subparser
    from furuta_jax.cli.parsers import build_parser

    sub = _subparser(build_parser(), command)
    return [(a.option_strings[0], a) for a in sub._actions if a.option_strings and a.option_strings[0] != "-h"]


def _values(action) -> list[str]:
    kind = getattr(action.type, "__name__", "")
    if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction)):
        return []
    if kind == "integer":
        return BAD_INTEGERS
    if kind in ("number", "friction"):
        return BAD_NUMBERS + (["1,2,3", "nan,0,0,0", "-1,0,0,0", "1,1,1,1"] if kind == "friction" else [])
    if action.choices:
        return ["", "x", "RK4", *list(action.choices)[:1]]
    return BAD_TEXT


def _file(tmp: Path, name: str, suffix: str = ".json") -> str:
    path = tmp / f"in_{name}{'.toml' if name == 'toml_bad' else suffix}"
    content = FILES[name]
    if content == "missing":
        return str(path)
    if content is None:
        path.mkdir(exist_ok=True)
    elif not path.exists():
        path.write_text(content, encoding="utf-8", errors="surrogateescape")
    return str(path)


CONFLICTS = {
    "evaluate": [["--cases", "FILE:case_stiff", "--dt", "0.01"], ["--ts", "1e7", "--t-final", "0.5"],
                 ["--out", "FILE:case_stiff", "--cases", "FILE:case_stiff"], ["--cases", "FILE:case_stiff"],
                 ["--delay"], ["--conf", "FILE:config_neg"], ["--solver", "rk4", "--dt", "1e-3"]],
    "map": [["--ic", "IC1", "--fixed", "phi1dot=1"], ["--range", "phi2=0:1", "--range", "phi2=0:2"],
            ["--dt", "0.05"], ["--ts", "1e7", "--t-final", "0.5"], ["--range", "phi2=-1e308:1e308"],
            ["--controller", ","], ["--resume"], ["--param-samples", "2", "--spread", "99.9"], ["--conf", "FILE:config_neg"]],
    "tune": [["--lr", "1e300"], ["--penalty", "1e300"], ["--ts", "1e7", "--t-final", "0.5"], ["--resume"],
             ["--config", "FILE:config_lr"], ["--heldout-seed", "0", "--seed", "0"], ["--conf", "FILE:config_neg"]],
    "reproduce": [["--reference", "--solver", "lawson_rk4"], ["--ts", "1e7", "--t-final", "0.5"],
                  ["--controller", ","], ["--conf", "FILE:config_neg"]],
    "animate": [["--t-final", "0.1", "--speed", "1e-8"], ["--controller", ","], ["--dpi", "600", "--fps", "100", "--t-final", "20"],
                ["--ts", "1e7", "--t-final", "0.5"], ["--conf", "FILE:config_neg"], ["--out", "{tmp}/a.txt"]],
}


def generate(n: int, seed: int, tmp: Path, *, values: list[str] | None = None, commands=COMMANDS) -> list[list[str]]:
    """``n`` command lines, seeded: a command's base line with one or two mutations (``values``: the
    bad values to draw from instead of each option's table, for numeric options only)."""
    rng = random.Random(seed)
    out = []
    tables = {c: _options(c) for c in commands}
    for i in range(n):
        command = commands[i % len(commands)]
        argv = [a.replace("{tmp}", str(tmp / f"run{i}")) for a in BASE[command]]
        (tmp / f"run{i}").mkdir(exist_ok=True)
        if values is None and rng.random() < 0.25:
            extra = rng.choice(CONFLICTS[command])
        else:
            extra = []
            for _ in range(1 if values is not None else rng.choice((1, 1, 2))):
                options = [(o, a) for o, a in tables[command] if (values is None or
                           getattr(a.type, "__name__", "") in ("number", "integer")) and o not in ("--out",)]
                option, action = rng.choice(options)
                if option in ("--gains", "--cases", "--config"):
                    extra += [option, "FILE:" + rng.choice(list(FILES))]
                elif isinstance(action, argparse._StoreTrueAction):
                    extra += [option]
                else:
                    extra += [option, rng.choice(values or _values(action))]
        for j, tok in enumerate(extra):
            if tok.startswith("FILE:"):
                extra[j] = _file(tmp, tok[5:])
            else:
                extra[j] = tok.replace("{tmp}", str(tmp / f"run{i}"))
        out.append(argv + extra)
    return out


class _Timeout(BaseException):
    pass


def classify(argv: list[str], timeout: float) -> dict:
    """Run ``argv`` through ``main`` in this process; its outcome, exit status and first stderr lines."""
    from furuta_jax.cli.main import main

    err, out = io.StringIO(), io.StringIO()

    def alarm(signum, frame):
        raise _Timeout

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, timeout)
    t0 = time.perf_counter()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            rc = main(argv)
        outcome = None
    except _Timeout:
        rc, outcome = None, "timeout"
    except SystemExit as e:
        rc, outcome = e.code, None
    except BaseException as e:  # noqa: BLE001 - the point is to see it
        rc, outcome = None, "traceback"
        err.write(f"{type(e).__name__}: {e}\n")
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    lines = [line for line in err.getvalue().splitlines() if line.strip() and not line.startswith("warning:")]
    warned = [line for line in err.getvalue().splitlines() if line.startswith("warning:")]
    if outcome is None:
        if rc == 0:
            outcome = "ran"
        elif rc == 2 and len(lines) == 1 and lines[0].startswith("furuta-jax"):
            outcome = "refused"
        elif rc == 2:
            outcome = "refused, several lines"
        else:
            outcome = f"exit status {rc}"
    return {"argv": argv, "outcome": outcome, "rc": rc, "wall_s": round(time.perf_counter() - t0, 2),
            "stderr": lines[:3], "warnings": warned[:3]}


def tally(records: list[dict]) -> dict:
    """{command: {outcome: count}} and the total."""
    out: dict = {}
    for r in records:
        for key in (r["argv"][0], "all"):
            out.setdefault(key, {})
            out[key][r["outcome"]] = out[key].get(r["outcome"], 0) + 1
    return out


def markdown(counts: dict) -> str:
    outcomes = sorted({o for c in counts.values() for o in c})
    rows = ["| command | inputs | " + " | ".join(outcomes) + " |", "|---|---:|" + "---:|" * len(outcomes)]
    for command, c in counts.items():
        rows.append(f"| {command} | {sum(c.values())} | " + " | ".join(str(c.get(o, 0)) for o in outcomes) + " |")
    return "\n".join(rows)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=400, help="inputs (spread over the commands)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timeout", type=float, default=30.0, help="seconds per input")
    p.add_argument("--out", default="results/fuzz_cli.json")
    p.add_argument("--markdown", action="store_true", help="print the tally as a Markdown table")
    a = p.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    records = []
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            inputs = generate(a.n, a.seed, Path(tmp))
            for command in COMMANDS:  # compile each command's programs once, outside the tally
                warm = [t.replace("{tmp}", str(Path(tmp) / "warm")) for t in BASE[command]]
                (Path(tmp) / "warm").mkdir(exist_ok=True)
                r = classify(warm, 600.0)
                print(f"warm-up {command}: {r['outcome']} in {r['wall_s']} s", file=sys.stderr, flush=True)
            for i, argv_i in enumerate(inputs):
                r = classify(argv_i, a.timeout)
                r["argv"] = [t.replace(tmp, "TMP") for t in r["argv"]]
                r["stderr"] = [t.replace(tmp, "TMP") for t in r["stderr"]]
                records.append(r)
                print(f"{i + 1}/{len(inputs)} {r['outcome']:<10} {r['wall_s']:6.1f} s  {' '.join(r['argv'])[:150]}",
                      file=sys.stderr, flush=True)
        finally:
            os.chdir(cwd)
    counts = tally(records)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps({"n": a.n, "seed": a.seed, "timeout_s": a.timeout, "tally": counts,
                                       "records": records}, indent=1) + "\n")
    print(markdown(counts) if a.markdown else json.dumps(counts, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
