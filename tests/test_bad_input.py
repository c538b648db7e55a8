"""Bad input to every command: exit status 2, one stderr line naming the option, nothing written.

Each row is (argv, option). ``{g}``/``{c}`` are good gains/cases files, ``{out}`` a fresh
output path, ``{file}`` an existing regular file, other ``{name}`` the files of ``FILES``.
Every row fails validation before any simulation, so the table runs in seconds.
"""

import json
import re

import pytest

from furuta_jax.cli import main

GAINS = {"p1": 600, "p2": 28000, "p3": 50, "p4": 1500, "c1": 15, "c2": 10, "gamma": 0.5}
CASES = [{"ic": [0.1, 0, 0.1, 0]}]
DEEP = "[" * 200_000 + "]" * 200_000

FILES = {  # name -> file content (str: UTF-8 text, bytes: raw)
    "g": json.dumps(GAINS),
    "c": json.dumps(CASES),
    "file": "not a folder\n",
    "deep.json": DEEP,
    "deep_obj.json": '{"ic": ' + DEEP + "}",
    "latin1.json": b'{"p1": "\xe9"}',
    "latin1.toml": b't_final = 1.0 # \xe9\n',
    "notjson.json": "{not json",
    "list.json": "[1, 2]",
    "nan.json": '{"p1": NaN}',
    "empty.json": "",
    "unknown.toml": "frobnicate = 3\n",
    "badtoml.toml": "t_final = = 3\n",
    "deep.toml": "x = " + "[" * 200_000 + "]" * 200_000 + "\n",
    "tfinal0.toml": "t_final = 0\n",
    "tfinalbig.toml": "t-final = 1e300\n",
    "solver.toml": 'solver = "euler"\n',
    "dtype.toml": 'dtype = "float16"\n',
    "grid.toml": "grid = 100000000\n",
    "range.toml": 'range = ["phi2=1:1"]\n',
    "nested.toml": "[t_final]\nx = 1\n",
    "flag.toml": 'no_progress = "yes"\n',
    "weights.toml": "[weights]\nphi1 = 0\n",
    "stepz.toml": "stepz = 3\n",
    "chunk.toml": "chunk = 7\nt_final = 1\n",
    "steps.toml": "steps = 100000000\n",
    "stepsstr.toml": 'steps = "many"\n',
    "gains_list.json": json.dumps([GAINS]),
    "gains_kappa.json": json.dumps(dict(GAINS, kappa=1)),
    "gains_gamma.json": json.dumps(dict(GAINS, gamma=1.5)),
    "gains_str.json": json.dumps(dict(GAINS, p1="600")),
    "gains_listval.json": json.dumps(dict(GAINS, p1=[600])),
    "gains_bool.json": json.dumps(dict(GAINS, p1=True)),
    "gains_null.json": json.dumps(dict(GAINS, p1=None)),
    "gains_K3.json": json.dumps(dict(GAINS, K=[1, 2, 3])),
    "gains_Kstr.json": json.dumps(dict(GAINS, K=["a", "b", "c", "d"])),
    "gains_Kinf.json": '{"p1": 600, "p2": 28000, "p3": 50, "p4": 1500, "c1": 15, "c2": 10, "gamma": 0.5, "K": [1e400, 1, 1, 1]}',
    "gains_omega.json": json.dumps(dict(GAINS, Omega=0)),
    "gains_pid.json": json.dumps(dict(GAINS, controller="pid")),
    "gains_ctrl5.json": json.dumps(dict(GAINS, controller=5)),
    "gains_coupled_p1.json": json.dumps({"controller": "coupled_smc", "p1": -5}),
    "gains_lqr_c1.json": json.dumps({"controller": "lqr", "c1": 3}),
    "gains_assign.json": json.dumps(dict(GAINS, assignment="diagonal")),
    "gains_comp.json": json.dumps(dict(GAINS, compensation=["x"])),
    "gains_p2neg.json": json.dumps(dict(GAINS, p2=-1)),
    "cases_empty.json": "[]",
    "cases_obj.json": json.dumps({"ic": [0, 0, 0, 0]}),
    "cases_ic3.json": json.dumps([{"ic": [0, 0, 0]}]),
    "cases_icstr.json": json.dumps([{"ic": [0, 0, "x", 0]}]),
    "cases_icnested.json": json.dumps([{"ic": [[0], 0, 0, 0]}]),
    "cases_noic.json": json.dumps([{"scale": {}}]),
    "cases_key.json": json.dumps([{"ic": [0, 0, 0, 0], "speed": 1}]),
    "cases_scale.json": json.dumps([{"ic": [0, 0, 0, 0], "scale": {"m3": 2}}]),
    "cases_scaleneg.json": json.dumps([{"ic": [0, 0, 0, 0], "scale": {"m2": -2}}]),
    "cases_scalestr.json": json.dumps([{"ic": [0, 0, 0, 0], "scale": {"m2": "2"}}]),
    "cases_scalelist.json": json.dumps([{"ic": [0, 0, 0, 0], "scale": [1, 2]}]),
    "cases_dist.json": json.dumps([{"ic": [0, 0, 0, 0], "disturbance": "yes"}]),
    "cases_int.json": json.dumps([5]),
}

R = ["reproduce", "--out", "{out}"]
E = ["evaluate", "--gains", "{g}", "--cases", "{c}", "--out", "{out}.json"]
EG = ["evaluate", "--cases", "{c}", "--out", "{out}.json", "--gains"]
EC = ["evaluate", "--gains", "{g}", "--out", "{out}.json", "--cases"]
M = ["map", "--out", "{out}"]
T = ["tune", "--out", "{out}"]

TABLE = [
    # ---------------------------------------------------------------- actuator and friction (every command)
    *[(cmd + [opt, bad], opt) for cmd in (R, E, M, T)
      for opt, bad in (("--u-max", "0"), ("--u-max", "-2"), ("--u-max", "abc"), ("--u-max", "inf"),
                       ("--slew-rate", "0"), ("--slew-rate", "nan"))],
    *[(cmd + ["--friction", bad], "--friction") for cmd in (R, E, M, T)
      for bad in ("1,2,3", "0,0,0,-1", "a,b,c,d", "0,0,0,inf", "0,0,0,0,0")],
    # ---------------------------------------------------------------- sampled-data control and presets (every command)
    *[(cmd + bad, opt) for cmd in (R, E, M, T)
      for bad, opt in ((["--ts", "0"], "--ts"), (["--ts", "abc"], "--ts"), (["--ts", "7e-5"], "--ts"),
                       (["--ts", "inf"], "--ts"), (["--delay"], "--delay"), (["--encoder-counts", "2048"], "--encoder-counts"),
                       (["--ts", "1e-3", "--encoder-counts", "3"], "--encoder-counts"),
                       (["--ts", "1e-3", "--encoder-counts", "1.5"], "--encoder-counts"),
                       (["--noise-std", "0.01"], "--noise-std"), (["--ts", "1e-3", "--noise-std", "-1"], "--noise-std"),
                       (["--ts", "1e-3", "--noise-std", "nan"], "--noise-std"), (["--noise-seed", "-1"], "--noise-seed"),
                       (["--ts", "1e-3", "--velocity", "magic"], "--velocity"), (["--velocity", "exact"], "--velocity"),
                       (["--preset", "qube_servo9"], "--preset"), (["--preset", "qube_servo2", "--ts", "7e-5"], "--ts"))],
    # ---------------------------------------------------------------- reproduce
    (["reproduce"], "--out"),
    (R + ["--t-final", "0"], "--t-final"),
    (R + ["--t-final", "-1"], "--t-final"),
    (R + ["--t-final", "abc"], "--t-final"),
    (R + ["--t-final", "nan"], "--t-final"),
    (R + ["--t-final", "inf"], "--t-final"),
    (R + ["--t-final", "1e300"], "--t-final"),
    (R + ["--dt", "0"], "--dt"),
    (R + ["--dt", "x"], "--dt"),
    (R + ["--dt", "0.3", "--t-final", "1"], "--dt"),
    (R + ["--dt", "1e-3"], "--dt"),  # unstable RK4 step: reported before the first progress line
    (R + ["--omega", "0"], "--omega"),
    (R + ["--omega", "-1"], "--omega"),
    (R + ["--assignment", "diagonal"], "--assignment"),
    (R + ["--compensation", "none"], "--compensation"),
    (R + ["--K", "foo"], "--K"),
    (["reproduce", "--out", ""], "--out"),
    (["reproduce", "--out", "{file}"], "--out"),
    (["reproduce", "--out", "{file}/sub"], "--out"),
    (["reproduce", "--out", "/proc/furuta-jax-test"], "--out"),
    (R + ["--config", "{out}.missing.toml"], "--config"),
    (R + ["--config", "{latin1.toml}"], "--config"),
    (R + ["--config", "{unknown.toml}"], "--config"),
    (R + ["--config", "{badtoml.toml}"], "--config"),
    (R + ["--config", "{list.json}"], "--config"),
    (R + ["--config", "{deep.json}"], "--config"),
    (R + ["--config", "{deep.toml}"], "--config"),
    (R + ["--config", "{tfinal0.toml}"], "--t-final"),
    (R + ["--config", "{nested.toml}"], "--config"),
    (R + ["--config", "{flag.toml}"], "--config"),
    (R + ["--frobnicate"], "--frobnicate"),
    (R + ["--no-sensitivity=3"], "--no-sensitivity"),
    # ---------------------------------------------------------------- evaluate: flags
    (["evaluate", "--gains", "{g}", "--out", "{out}.json"], "--cases"),
    (["evaluate", "--gains", "{g}", "--cases", "{c}", "--ic", "IC1", "--out", "{out}.json"], "--cases"),
    (["evaluate", "--gains", "{g}", "--ic", "IC3", "--out", "{out}.json"], "--ic"),
    (["evaluate", "--gains", "{g}", "--cases", "{c}"], "--out"),
    (E + ["--t-final", "0"], "--t-final"),
    (E + ["--t-final", "-1"], "--t-final"),
    (E + ["--t-final", "x"], "--t-final"),
    (E + ["--t-final", "nan"], "--t-final"),
    (E + ["--t-final", "1e300"], "--t-final"),
    (E + ["--t-final", "1e6", "--dt", "1e-5"], "--t-final"),
    (E + ["--dt", "0"], "--dt"),
    (E + ["--dt", "-1e-3"], "--dt"),
    (E + ["--dt", "inf"], "--dt"),
    (E + ["--dt", "0.3", "--t-final", "1"], "--dt"),
    (E + ["--dt", "2", "--t-final", "1"], "--dt"),
    (E + ["--solver", "euler"], "--solver"),
    (E + ["--solver", "rk4", "--dt", "1e-3"], "--dt"),
    (E + ["--dtype", "float16"], "--dtype"),
    (E + ["--config", "{unknown.toml}"], "--config"),
    (E + ["--config", "{latin1.toml}"], "--config"),
    (E + ["--config", "{solver.toml}"], "--solver"),
    (E + ["--config", "{dtype.toml}"], "--dtype"),
    (E + ["--config", "{tfinalbig.toml}"], "--t-final"),
    # ---------------------------------------------------------------- evaluate: --out
    (["evaluate", "--gains", "{g}", "--cases", "{c}", "--out", "{dir}"], "--out"),
    (["evaluate", "--gains", "{g}", "--cases", "{c}", "--out", "{file}/x.json"], "--out"),
    (["evaluate", "--gains", "{g}", "--cases", "{c}", "--out", "{file}/a/b/x.json"], "--out"),
    (["evaluate", "--gains", "{g}", "--cases", "{c}", "--out", "/proc/furuta-jax-test.json"], "--out"),
    (["evaluate", "--gains", "{g}", "--cases", "{c}", "--out", ""], "--out"),
    (["evaluate", "--gains", "{g}", "--cases", "{c}", "--out", "{out}/"], "--out"),
    # ---------------------------------------------------------------- evaluate: --gains files
    (EG + ["{out}.missing.json"], "--gains"),
    (EG + ["{dir}"], "--gains"),
    (EG + ["{latin1.json}"], "--gains"),
    (EG + ["{notjson.json}"], "--gains"),
    (EG + ["{empty.json}"], "--gains"),
    (EG + ["{deep.json}"], "--gains"),
    (EG + ["{deep_obj.json}"], "--gains"),
    (EG + ["{nan.json}"], "--gains"),
    (EG + ["{gains_list.json}"], "--gains"),
    (EG + ["{gains_kappa.json}"], "--gains"),
    (EG + ["{gains_gamma.json}"], "--gains"),
    (EG + ["{gains_str.json}"], "--gains"),
    (EG + ["{gains_listval.json}"], "--gains"),
    (EG + ["{gains_bool.json}"], "--gains"),
    (EG + ["{gains_null.json}"], "--gains"),
    (EG + ["{gains_K3.json}"], "--gains"),
    (EG + ["{gains_Kstr.json}"], "--gains"),
    (EG + ["{gains_Kinf.json}"], "--gains"),
    (EG + ["{gains_omega.json}"], "--gains"),
    (EG + ["{gains_pid.json}"], "--gains"),
    (EG + ["{gains_ctrl5.json}"], "--gains"),
    (EG + ["{gains_coupled_p1.json}"], "--gains"),
    (EG + ["{gains_lqr_c1.json}"], "--gains"),
    (EG + ["{gains_assign.json}"], "--gains"),
    (EG + ["{gains_comp.json}"], "--gains"),
    (EG + ["{gains_p2neg.json}"], "--gains"),
    (EG + [""], "--gains"),
    # ---------------------------------------------------------------- evaluate: --cases files
    (EC + ["{out}.missing.json"], "--cases"),
    (EC + ["{latin1.json}"], "--cases"),
    (EC + ["{notjson.json}"], "--cases"),
    (EC + ["{deep.json}"], "--cases"),
    (EC + ["{cases_empty.json}"], "--cases"),
    (EC + ["{cases_obj.json}"], "--cases"),
    (EC + ["{cases_ic3.json}"], "--cases"),
    (EC + ["{cases_icstr.json}"], "--cases"),
    (EC + ["{cases_icnested.json}"], "--cases"),
    (EC + ["{cases_noic.json}"], "--cases"),
    (EC + ["{cases_key.json}"], "--cases"),
    (EC + ["{cases_scale.json}"], "--cases"),
    (EC + ["{cases_scaleneg.json}"], "--cases"),
    (EC + ["{cases_scalestr.json}"], "--cases"),
    (EC + ["{cases_scalelist.json}"], "--cases"),
    (EC + ["{cases_dist.json}"], "--cases"),
    (EC + ["{cases_int.json}"], "--cases"),
    # ---------------------------------------------------------------- map
    (["map"], "--out"),
    (M + ["--grid", "100000000"], "--grid"),
    (M + ["--grid", "5000,2"], "--grid"),
    (M + ["--grid", "1"], "--grid"),
    (M + ["--grid", "0"], "--grid"),
    (M + ["--grid", "abc"], "--grid"),
    (M + ["--grid", "4,5,6"], "--grid"),
    (M + ["--t-final", "1e300"], "--t-final"),
    (M + ["--t-final", "0"], "--t-final"),
    (M + ["--t-final", "1e5", "--solver", "rk4"], "--t-final"),
    (M + ["--dt", "0.003"], "--dt"),
    (M + ["--dt", "0"], "--dt"),
    (M + ["--solver", "rk4", "--dt", "1e-3"], "--dt"),
    (M + ["--solver", "foo"], "--solver"),
    (M + ["--axes", "phi1,theta"], "--axes"),
    (M + ["--axes", "phi2,phi2"], "--axes"),
    (M + ["--axes", "phi1"], "--axes"),
    (M + ["--range", "phi2=1:1"], "--range"),
    (M + ["--range", "psi=0:1"], "--range"),
    (M + ["--range", "phi2=a:b"], "--range"),
    (M + ["--range", "phi2=0:inf"], "--range"),
    (M + ["--range", "phi1dot=-1:1"], "--range"),
    (M + ["--fixed", "phi1=1"], "--fixed"),
    (M + ["--fixed", "phi2dot=x"], "--fixed"),
    (M + ["--fixed", "foo=1"], "--fixed"),
    (M + ["--ic", "1,2,3"], "--ic"),
    (M + ["--ic", "a,b,c,d"], "--ic"),
    (M + ["--controller", "pid"], "--controller"),
    (M + ["--param-samples", "0"], "--param-samples"),
    (M + ["--param-samples", "x"], "--param-samples"),
    (M + ["--param-samples", "10000000"], "--param-samples"),
    (M + ["--param-samples", "1000000"], "--param-samples"),
    (M + ["--param-samples", "2", "--spread", "-5"], "--spread"),
    (M + ["--spread", "100"], "--spread"),
    (M + ["--spread", "nan"], "--spread"),
    (M + ["--batch-size", "0"], "--batch-size"),
    (M + ["--chunk-size", "-1"], "--batch-size"),
    (M + ["--seed", "-1"], "--seed"),
    (M + ["--seed", "x"], "--seed"),
    (M + ["--omega", "0"], "--omega"),
    (M + ["--K", "lqr2"], "--K"),
    (M + ["--assignment", "x"], "--assignment"),
    (["map", "--out", "{file}"], "--out"),
    (["map", "--out", "{file}/sub"], "--out"),
    (["map", "--out", "/proc/furuta-jax-test"], "--out"),
    (M + ["--config", "{unknown.toml}"], "--config"),
    (M + ["--config", "{grid.toml}"], "--grid"),
    (M + ["--config", "{range.toml}"], "--range"),
    (M + ["--config", "{deep.json}"], "--config"),
    # ---------------------------------------------------------------- tune
    (["tune"], "--out"),
    (T + ["--t-final", "1e300"], "--t-final"),
    (T + ["--t-final", "0"], "--t-final"),
    (T + ["--dt", "0"], "--dt"),
    (T + ["--dt", "1e-3", "--solver", "rk4"], "--dt"),
    (T + ["--solver", "euler"], "--solver"),
    (T + ["--chunk-steps", "7", "--t-final", "1"], "--chunk-steps"),
    (T + ["--chunk", "0"], "--chunk-steps"),
    (T + ["--steps", "0"], "--steps"),
    (T + ["--steps", "x"], "--steps"),
    (T + ["--steps", "100000000"], "--steps"),
    (T + ["--lr", "0"], "--learning-rate"),
    (T + ["--learning-rate", "-1"], "--learning-rate"),
    (T + ["--optimizer", "newton"], "--optimizer"),
    (T + ["--schedule", "x"], "--schedule"),
    (T + ["--grad-mode", "x"], "--grad-mode"),
    (T + ["--clip", "0"], "--clip"),
    (T + ["--weight", "phi1=0"], "--weight"),
    (T + ["--weight", "speed=1"], "--weight"),
    (T + ["--weight", "phi1=x"], "--weight"),
    (T + ["--weight", "effort=-1"], "--weight"),
    (T + ["--penalty", "0"], "--penalty"),
    (T + ["--train-cases", "0"], "--train-cases"),
    (T + ["--train-cases", "10000000"], "--train-cases"),
    (T + ["--heldout-cases", "0"], "--heldout-cases"),
    (T + ["--seed", "1", "--heldout-seed", "1"], "--heldout-seed"),
    (T + ["--seed", "-3"], "--seed"),
    (T + ["--tune", "p1,c3"], "--tune"),
    (T + ["--K", "foo"], "--K"),
    (T + ["--map-grid", "1"], "--map-grid"),
    (T + ["--checkpoint-every", "0"], "--checkpoint-every"),
    (T + ["--resume"], "--resume"),
    (["tune", "--out", "{file}"], "--out"),
    (["tune", "--out", "/proc/furuta-jax-test"], "--out"),
    (T + ["--config", "{stepz.toml}"], "--config"),
    (T + ["--config", "{badtoml.toml}"], "--config"),
    (T + ["--config", "{latin1.toml}"], "--config"),
    (T + ["--config", "{weights.toml}"], "--weight"),
    (T + ["--config", "{chunk.toml}"], "--chunk-steps"),
    (T + ["--config", "{tfinalbig.toml}"], "--t-final"),
    (T + ["--config", "{deep.json}"], "--config"),
    (T + ["--config", "{steps.toml}"], "--steps"),
    (T + ["--config", "{stepsstr.toml}"], "--steps"),
]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("inputs")
    paths = {"dir": str(root)}
    for name, content in FILES.items():
        path = root / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
        paths[name] = str(path)
    return paths


def _ids():
    return [f"{i:03d}-{argv[0]}-{option}" for i, (argv, option) in enumerate(TABLE)]


def test_table_is_large_and_covers_every_command():
    assert len(TABLE) >= 100
    assert {argv[0] for argv, _ in TABLE} == {"reproduce", "evaluate", "map", "tune"}


@pytest.mark.parametrize("argv, option", TABLE, ids=_ids())
def test_bad_input_exits_2_with_one_line_naming_the_option(argv, option, files, tmp_path, capsys):
    out = tmp_path / "out"
    names = {**files, "out": str(out)}
    args = [re.sub(r"\{([^{}]+)\}", lambda m: names[m.group(1)], a) for a in argv]
    code = main(args)
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert code == 2, captured.err
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"furuta-jax {argv[0]}: error: "), lines[0]
    assert option in lines[0], lines[0]
    assert "Traceback" not in captured.err and captured.out == ""
    assert not out.exists() and not (tmp_path / "out.json").exists()
