"""CLI: evaluate and reproduce end to end on short horizons; bad input exits 2 in one line."""

import json

import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax import paper
from furuta_jax.cli import main
from furuta_jax.evaluate import controller_from_gains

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


def test_evaluate_end_to_end(tmp_path):
    cases = [{"ic": list(paper.IC1), "scale": VARIATION}, {"ic": [0, 0, 0, 0], "disturbance": False}, {"ic": [0, 0, 1.5, 0]}]
    gains = dict(GAINS, history=[1, 2], config={"x": 1})  # metadata keys are accepted
    out = tmp_path / "out.json"
    code = main(["evaluate", "--gains", _write(tmp_path, "g.json", gains), "--cases", _write(tmp_path, "c.json", cases),
                 "--out", str(out), "--t-final", "0.5"])
    assert code == 0
    records = json.loads(out.read_text())
    assert len(records) == 3
    assert set(records[0]) >= {"status", "phi1", "phi2", "max_abs_u"}
    assert records[1]["status"] == "stabilized" and records[1]["phi1"]["IAE"] == 0.0
    direct = fj.simulate(fj.NdoSmc.paper(), fj.FurutaParams.paper().scaled(VARIATION), paper.IC1, fj.SimConfig(t_final=0.5))
    assert records[0]["phi1"] == pytest.approx(fj.metrics_dict(direct.metrics)["phi1"], rel=1e-12)
    assert records[2]["status"] == "diverged"  # starts near horizontal, falls past pi/2
    assert not list(tmp_path.glob(".out.json*"))  # no temporary left behind


@pytest.mark.parametrize(
    "gains, expected",
    [
        (dict(GAINS, gamma=1.5), "gamma must be in the open interval (0, 1)"),
        (dict(GAINS, Omega=0), "Omega must be finite and > 0"),
        (dict(GAINS, p2=-1), "p must be"),
        (dict(GAINS, K=[1, 2, 3]), "K must be a list of 4 numbers"),
        (dict(GAINS, kappa=1), "unknown key(s) ['kappa']"),
        ({k: v for k, v in GAINS.items() if k != "c1"}, "missing key(s) ['c1']"),
        (dict(GAINS, controller="pid"), "controller must be one of"),
    ],
)
def test_evaluate_bad_gains(tmp_path, capsys, gains, expected):
    code = main(["evaluate", "--gains", _write(tmp_path, "g.json", gains), "--cases", _write(tmp_path, "c.json", [{"ic": [0, 0, 0, 0]}]),
                 "--out", str(tmp_path / "o.json"), "--t-final", "0.5"])
    _one_line_error(capsys, code, expected)
    assert not (tmp_path / "o.json").exists()


@pytest.mark.parametrize(
    "cases, expected",
    [
        ([], "non-empty"),
        ([{"ic": [0, 0, 0]}], "cases[0].ic must be a list of 4 numbers"),
        ([{"ic": [0, 0, "x", 0]}], "cases[0].ic[2] must be a number"),
        ([{"ic": [0, 0, 0, 0], "scale": {"m3": 2}}], "unknown field(s) ['m3']"),
        ([{"ic": [0, 0, 0, 0], "scale": {"m2": -2}}], "cases[0].scale.m2 must be finite and > 0"),
        ([{"ic": [0, 0, 0, 0], "disturbance": "yes"}], "disturbance must be true or false"),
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
    _one_line_error(capsys, main(["evaluate", "--gains", g, "--cases", c, "--out", "o.json", "--dt", "1e-3"]), "dt must be below about")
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


def test_reproduce_writes_every_artifact(tmp_path, capsys):
    out = tmp_path / "rep"
    code = main(["reproduce", "--out", str(out), "--t-final", "0.5", "--no-sensitivity"])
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
    assert (out / "table1.csv").read_text().count("\n") == 7
