"""CLI: evaluate and reproduce end to end on short horizons; bad input exits 2 in one line."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.model import paper
from furuta_jax.cli import main
from furuta_jax.sim.evaluate import controller_from_gains

GAINS = {"p1": 600, "p2": 28000, "p3": 50, "p4": 1500, "c1": 15, "c2": 10, "gamma": 0.5}
VARIATION = {"m2": 1.5, "l1": 1.1, "l2": 1.1, "J1": 1.05, "J2": 1.05}


def _write(tmp_path, name, obj):
    path = tmp_path / name
    path.write_text(json.dumps(obj))
    return str(path)


def _one_line_error(capsys, code, expected, rc=2):
    assert code == rc
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    assert expected in err
    return err


@pytest.mark.slow
def test_evaluate_end_to_end(tmp_path):
    cases = [{"ic": list(paper.IC1), "scale": VARIATION}, {"ic": [0, 0, 0, 0], "disturbance": False}, {"ic": [0, 0, 1.5, 0]}]
    gains = dict(GAINS, history=[1, 2], config={"x": 1})  # metadata keys are accepted
    out = tmp_path / "out.json"
    code = main(["evaluate", "--gains", _write(tmp_path, "g.json", gains), "--cases", _write(tmp_path, "c.json", cases),
                 "--out", str(out), "--t-final", "0.5", "--solver", "rk4"])
    assert code == 0
    doc = json.loads(out.read_text())
    assert list(doc)[:2] == ["schema_version", "furuta_jax_version"] and doc["schema_version"] == 1
    assert set(doc) == {"schema_version", "furuta_jax_version", "inputs", "config", "resolved", "results"}
    assert doc["inputs"]["gains"] == gains and doc["inputs"]["cases"] == cases
    assert doc["inputs"]["gains_file"].endswith("g.json") and doc["inputs"]["cases_file"].endswith("c.json")
    assert doc["config"] == {"t_final": 0.5, "dt": 5e-5, "solver": "rk4", "dtype": "float64", "n_steps": 10000}
    records = doc["results"]
    assert len(records) == 3
    assert set(records[0]) == {"status", "t_event", "phi1", "phi2", "max_abs_u", "effort", "chattering"}
    assert set(records[0]["phi2"]) == {"IAE", "ITAE", "ISE", "ITSE"}
    assert records[1]["status"] == "stabilized" and records[1]["phi1"]["IAE"] == 0.0
    direct = fj.simulate(fj.NdoSmc.paper(), fj.FurutaParams.paper().scaled(VARIATION), paper.IC1, fj.SimConfig(t_final=0.5))
    assert records[0]["phi1"] == pytest.approx(fj.metrics_dict(direct.metrics)["phi1"], rel=1e-12)
    assert records[0]["effort"] == pytest.approx(float(direct.effort), rel=1e-12)
    assert records[2]["status"] == "diverged"  # starts near horizontal, falls past pi/2
    assert not list(tmp_path.glob(".out.json*"))  # no temporary left behind
    assert out.stat().st_mode & 0o777 == 0o666 & ~_umask()


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


@pytest.mark.slow
def test_evaluate_defaults_to_the_fast_solver_and_config_file(tmp_path):
    """--config (TOML, dashes or underscores) sets options; flags override it; the default is Lawson RK4 at 1e-3 s."""
    cfg = tmp_path / "settings.toml"
    cfg.write_text('t-final = 0.2\ndtype = "float64"\nno_progress = true\n')
    out = tmp_path / "o.json"
    code = main(["evaluate", "--config", str(cfg), "--gains", _write(tmp_path, "g.json", {"controller": "lqr"}),
                 "--cases", _write(tmp_path, "c.json", [{"ic": [0, 0, 0.1, 0], "scale": {"m2": 1.2}}]),
                 "--out", str(out), "--t-final", "0.1"])
    assert code == 0
    doc = json.loads(out.read_text())
    assert doc["config"] == {"t_final": 0.1, "dt": 1e-3, "solver": "lawson_rk4", "dtype": "float64", "n_steps": 100}
    direct = fj.simulate(fj.StateFeedback.lqr(), fj.FurutaParams.paper().scaled({"m2": 1.2}), np.array([0, 0, 0.1, 0]),
                         fj.SimConfig.fast(t_final=0.1))  # scale multiplies the nominal plant
    assert doc["results"][0]["status"] == fj.STATUS_NAMES[int(direct.status)]
    assert doc["results"][0]["phi2"] == pytest.approx(fj.metrics_dict(direct.metrics)["phi2"], rel=1e-9)


@pytest.mark.parametrize(
    "gains, expected",
    [
        (dict(GAINS, gamma=1.5), "gamma must be in the open interval (0, 1)"),
        (dict(GAINS, Omega=0), "Omega must be finite and > 0"),
        (dict(GAINS, p2=-1), "p must be"),
        (dict(GAINS, K=[1, 2, 3]), "K must be a list of 4 numbers"),
        (dict(GAINS, kappa=1), "unknown key(s) ['kappa']"),
        ({"controller": "coupled_smc", "p1": -5}, "key(s) ['p1'] do not apply to the coupled_smc controller"),
        ({"controller": "lqr", "gamma": 0.5, "K": [1, 2, 3, 4]}, "key(s) ['gamma'] do not apply to the lqr controller"),
        (dict(GAINS, p1=[600]), "p1 must be a number; got [600]"),
        (dict(GAINS, c2="10"), "c2 must be a number; got '10'"),
        (dict(GAINS, controller="pid"), "controller must be one of"),
    ],
)
def test_evaluate_bad_gains(tmp_path, capsys, gains, expected):
    code = main(["evaluate", "--gains", _write(tmp_path, "g.json", gains), "--cases", _write(tmp_path, "c.json", [{"ic": [0, 0, 0, 0]}]),
                 "--out", str(tmp_path / "o.json"), "--t-final", "0.5"])
    err = _one_line_error(capsys, code, expected)
    assert err.startswith("furuta-jax evaluate: error: --gains: ")
    assert not (tmp_path / "o.json").exists()


@pytest.mark.parametrize(
    "cases, expected",
    [
        ([], "non-empty"),
        ([{"ic": [0, 0, 0]}], "cases[0].ic must be a list of 4 numbers"),
        ([{"ic": [0, 0, "x", 0]}], "cases[0].ic[2] must be a number"),
        ([{"ic": [0, 0, 0, 0], "scale": {"m3": 2}}], "unknown field(s) ['m3']"),
        ([{"ic": [0, 0, 0, 0], "scale": {"m2": -2}}], "cases[0].scale.m2 must be finite and > 0"),
        ([{"ic": [0, 0, 0, 0], "disturbance": "yes"}], "cases[0].disturbance must be true, false or a finite number >= 0"),
        ([{"ic": [0, 0, 0, 0], "disturbance_scale": -1}], "cases[0].disturbance_scale must be true, false or a finite number"),
    ],
)
def test_evaluate_bad_cases(tmp_path, capsys, cases, expected):
    code = main(["evaluate", "--gains", _write(tmp_path, "g.json", GAINS), "--cases", _write(tmp_path, "c.json", cases),
                 "--out", str(tmp_path / "o.json"), "--t-final", "0.5"])
    _one_line_error(capsys, code, expected)


def test_cli_bad_flags_and_files(tmp_path, capsys):
    g = _write(tmp_path, "g.json", GAINS)
    c = _write(tmp_path, "c.json", [{"ic": [0, 0, 0, 0]}])
    _one_line_error(capsys, main(["evaluate", "--gains", g, "--cases", c, "--out", "o.json", "--dt", "0"]), "--dt must be finite and > 0")
    _one_line_error(capsys, main(["evaluate", "--gains", g, "--cases", c, "--out", "o.json", "--solver", "rk4", "--dt", "1e-3"]),
                    "--dt must be at most")
    _one_line_error(capsys, main(["evaluate", "--gains", str(tmp_path / "none.json"), "--cases", c, "--out", "o.json"]), "file not found")
    (tmp_path / "bad.json").write_text("{not json")
    _one_line_error(capsys, main(["evaluate", "--gains", str(tmp_path / "bad.json"), "--cases", c, "--out", "o.json"]), "not valid JSON")
    _one_line_error(capsys, main(["reproduce"]), "--out")
    _one_line_error(capsys, main(["reproduce", "--out", str(tmp_path), "--assignment", "diagonal"]), "invalid choice")


def test_help_exits_zero(capsys):
    assert main(["--help"]) == 0
    assert "reproduce" in capsys.readouterr().out
    assert main(["evaluate", "--help"]) == 0
    assert "CASES.json" in capsys.readouterr().out


def test_tuned_file_format_is_accepted():
    ctrl = controller_from_gains(dict(GAINS, K=list(paper.K), Omega=0.1, history=[], train={}, heldout={}))
    np.testing.assert_allclose(np.asarray(ctrl.K), paper.K)
    assert float(ctrl.Omega) == 0.1


@pytest.mark.slow
def test_reproduce_writes_every_artifact(tmp_path, capsys):
    out = tmp_path / "rep"
    code = main(["reproduce", "--out", str(out), "--t-final", "0.5", "--no-sensitivity", "--no-budget"])
    assert code == 0
    for name in ("table1.json", "table1.csv", "table1.md", "fig3_ic1.png", "fig4_ic2.png", "fig5_estimates.png", "fig6_phase.png", "report.md"):
        assert (out / name).stat().st_size > 0, name
    table = json.loads((out / "table1.json").read_text())
    rows = {(r["controller"], r["ic"]): r for r in table["rows"]}
    assert set(rows) == {(c, ic) for c in ("ndo_smc", "coupled_smc", "lqr") for ic in ("IC1", "IC2")}
    assert rows[("coupled_smc", "IC2")]["status"] == "singular"
    assert rows[("ndo_smc", "IC1")]["paper"]["phi1"]["IAE"] == 5.999
    assert rows[("lqr", "IC1")]["paper"] is None
    assert set(rows[("ndo_smc", "IC1")]["phi2"]) == {"IAE", "ITAE", "ISE", "ITSE"}
    report = (out / "report.md").read_text()
    assert "Coupled SMC fails on IC-(2) | yes" in report
    assert "## Table 1 without the external disturbances" in report and "| no disturbance |" in report
    assert not (out / "table1_budget.json").exists()  # --no-budget
    assert (out / "table1.csv").read_text().count("\n") == 7
    assert table["schema_version"] == 1 and "furuta_jax_version" in table


def test_version(capsys):
    from furuta_jax.output.io import package_version

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"furuta-jax {package_version()}"


def test_every_command_has_the_shared_options():
    from furuta_jax.cli import build_parser
    from furuta_jax.cli.options import _subparser

    parser = build_parser()
    shared = {"--out", "--config", "--t-final", "--dt", "--no-progress"}
    expect = {"reproduce": shared, "evaluate": shared | {"--solver", "--dtype"},
              "map": shared | {"--solver", "--seed", "--batch-size", "--chunk-size"},
              "tune": shared | {"--solver", "--seed", "--chunk-steps", "--chunk", "--learning-rate", "--lr"}}
    for command, options in expect.items():
        sub = _subparser(parser, command)
        have = {s for a in sub._actions for s in a.option_strings}
        assert options <= have, (command, options - have)
        for a in sub._actions:
            if a.option_strings and a.option_strings[0] not in ("-h", "--out", "--gains", "--cases", "--config") and a.help:
                assert "default" in a.help, (command, a.option_strings)
    # one meaning per option name: the same help text wherever a shared option appears
    helps = {}
    for command in ("evaluate", "map", "tune"):
        for a in _subparser(parser, command)._actions:
            if a.option_strings and a.option_strings[0] in ("--dt", "--solver", "--config", "--no-progress"):
                helps.setdefault(a.option_strings[0], set()).add(a.help)
    assert all(len(v) == 1 for v in helps.values()), helps


def _parse(argv):
    from furuta_jax.cli import build_parser
    from furuta_jax.cli.options import _with_config

    parser = build_parser()
    full, settings, _ = _with_config(parser, argv)
    args = parser.parse_args(full)
    args.settings = settings
    return args


def test_config_keys_are_option_names_and_flags_override(tmp_path):
    cfg = tmp_path / "map.json"
    cfg.write_text(json.dumps({"grid": [8, 4], "t_final": 2, "chunk-size": 16, "range": ["phi2=-1:1"], "no_progress": True}))
    args = _parse(["map", "--out", str(tmp_path / "m"), "--config", str(cfg), "--t-final", "3"])
    assert (args.grid, args.t_final, args.batch_size, args.range, args.no_progress) == ("8,4", 3.0, 16, ["phi2=-1:1"], True)
    args = _parse(["map", "--out", str(tmp_path / "m"), "--config", str(cfg), "--range", "phi2=0:1"])
    assert args.range == ["phi2=0:1"]  # a repeated option given on the command line replaces the file's list
    assert _parse(["map", "--out", "x", "--chunk-size", "7"]).batch_size == 7  # the old spelling still works


def test_tune_config_mixes_option_names_and_tune_config_keys(tmp_path):
    from furuta_jax.cli.commands import _tune_config

    cfg = tmp_path / "tune.toml"
    cfg.write_text('seed = 5\nsteps = 3\nchunk-steps = 500\nt_final = 1.0\nfinal_lr_ratio = 0.5\n[weights]\neffort = 0.1\n')
    args = _parse(["tune", "--out", str(tmp_path / "t"), "--config", str(cfg), "--steps", "4", "--solver", "rk4"])
    tc = _tune_config(args)
    assert (tc.train_seed, tc.steps, tc.chunk, tc.t_final, tc.final_lr_ratio) == (5, 4, 500, 1.0, 0.5)
    assert tc.weights["effort"] == 0.1 and tc.solver == "rk4" and tc.dt == 5e-5  # --solver rk4 brings its default step


def test_option_names_in_messages():
    from furuta_jax.cli import option_names

    assert option_names("dt must be a divisor of t_final = 20 s; got 0.3", "map") == "--dt must be a divisor of --t-final = 20 s; got 0.3"
    assert option_names("chunk (7) must divide the number of steps t_final / dt = 1000", "tune") == \
        "--chunk-steps (7) must divide the number of steps --t-final / --dt = 1000"
    assert option_names("heldout_seed must differ from train_seed", "tune") == "--heldout-seed must differ from --seed"
    assert option_names("--gains: dt must be", "evaluate") == "--gains: dt must be"  # keys of a file stay as they are


def test_out_is_checked_before_the_run(tmp_path, capsys, monkeypatch):
    import furuta_jax.sim.evaluate as ev

    def boom(*a, **k):
        raise AssertionError("simulated although --out is bad")

    monkeypatch.setattr(ev, "evaluate_cases", boom)
    g = _write(tmp_path, "g.json", GAINS)
    c = _write(tmp_path, "c.json", [{"ic": [0, 0, 0, 0]}])
    (tmp_path / "d").mkdir()
    _one_line_error(capsys, main(["evaluate", "--gains", g, "--cases", c, "--out", str(tmp_path / "d")]), "--out: ")
    _one_line_error(capsys, main(["evaluate", "--gains", g, "--cases", c, "--out", g + "/o.json"]), "--out: ")


def test_interrupt_in_process_returns_130(tmp_path, capsys, monkeypatch):
    import furuta_jax.cli as cli

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setitem(cli.COMMANDS, "map", interrupted)
    assert main(["map", "--out", str(tmp_path / "m")]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["furuta-jax map: interrupted (files already written are complete)"]


def test_ctrl_c_during_compilation_exits_130(tmp_path):
    """SIGINT while the map compiles: status 130, one line, no traceback, no crash at exit."""
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    cmd = [sys.executable, "-m", "furuta_jax.cli", "map", "--out", str(tmp_path / "m"), "--grid", "32", "--t-final", "5",
           "--batch-size", "1024"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, env=env, text=True)
    first = proc.stderr.readline()  # "ndo_smc: 1024 points x 1 plant(s), ...": the run has started, XLA compiles next
    assert "points" in first, first
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    try:
        rest = proc.communicate(timeout=60)[1]
    finally:
        proc.kill()
    assert proc.returncode == 130, (first, rest)
    assert "interrupted" in rest and "Traceback" not in rest and "Segmentation" not in rest, rest
    assert not (tmp_path / "m" / "summary.json").exists()


def test_outputs_follow_the_umask(tmp_path):
    from furuta_jax.output import io

    old = os.umask(0o027)
    try:
        path = io.write_json(tmp_path / "a.json", {"x": 1})
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o640
    with io.stamped():
        io.write_json(tmp_path / "b.json", {"x": 1})
    data = json.loads((tmp_path / "b.json").read_text())
    assert data == {"schema_version": io.SCHEMA_VERSION, "furuta_jax_version": io.package_version(), "x": 1}
    assert io.read_json(tmp_path / "b.json", "--x") == {"x": 1}  # the stamp is dropped on reading back


def test_map_writes_stamped_summary(tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["map", "--out", str(out), "--controller", "lqr", "--grid", "2", "--t-final", "0.05", "--no-progress"]) == 0
    assert capsys.readouterr().err == ""  # --no-progress: nothing on stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["schema_version"] == 1 and "furuta_jax_version" in summary
    assert (out / "summary.json").stat().st_mode & 0o777 == 0o666 & ~_umask()
    # --resume onto batches of another configuration: one line, before any progress line
    code = main(["map", "--out", str(out), "--controller", "lqr", "--grid", "2", "--t-final", "0.1", "--resume"])
    err = _one_line_error(capsys, code, "--resume: the batches in")
    assert err.startswith("furuta-jax map: error: ")


def test_nonfinite_metrics_become_null():
    from furuta_jax.sim.evaluate import json_safe

    rec = {"status": "nonfinite", "t_event": 0.1, "phi1": {"IAE": float("nan")}, "max_abs_u": float("inf"), "x": [1.0, float("-inf")]}
    assert json_safe(rec) == {"status": "nonfinite", "t_event": 0.1, "phi1": {"IAE": None}, "max_abs_u": None, "x": [1.0, None]}
    json.dumps(json_safe(rec), allow_nan=False)


@pytest.mark.slow
def test_cli_process_uses_every_core_and_a_compilation_cache(tmp_path):
    import os
    import subprocess
    import sys

    cache = tmp_path / "cache"
    env = {k: v for k, v in os.environ.items() if k not in ("JAX_NUM_CPU_DEVICES", "XLA_FLAGS")}
    env["FURUTA_JAX_CACHE_DIR"] = str(cache)
    cmd = [sys.executable, "-m", "furuta_jax.cli", "map", "--grid", "2", "--t-final", "0.05", "--controller", "lqr"]
    first = subprocess.run(cmd + ["--out", str(tmp_path / "a")], env=env, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert f"{cores} device(s)" in first.stderr
    assert any(cache.iterdir()), "no compiled program was cached"
    env["JAX_NUM_CPU_DEVICES"] = "1"
    second = subprocess.run(cmd + ["--out", str(tmp_path / "b")], env=env, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0 and "1 device(s)" in second.stderr, second.stderr


def test_abbreviated_options_are_refused_not_silently_ignored(tmp_path, capsys):
    # --conf would otherwise parse as --config without the settings file being read
    (tmp_path / "bad.toml").write_text("t_final = -1\n")
    code = main(["evaluate", "--conf", str(tmp_path / "bad.toml"), "--ic", "IC1", "--out", str(tmp_path / "o.json")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "unrecognized arguments: --conf" in err[0]
    assert not (tmp_path / "o.json").exists()
