"""reproduce: the fast plan against the RK4 reference, the budget runs, the static arm offset."""

import dataclasses
import json
from pathlib import Path

import jax
import numpy as np
import pytest
from scipy import integrate, optimize

import furuta_jax as fj
from furuta_jax.model import paper
from furuta_jax.reproduce import report as reproduce_report
from furuta_jax.model.linear import static_offset
from furuta_jax.reproduce import ReproduceOptions, cases
from furuta_jax.reproduce.runs import IC_NAMES, rows as _rows
from furuta_jax.reproduce.figures import budget_figures as _budget_figures
from furuta_jax.reproduce.runs import BUDGET, TOLERANCE, run_cases, stack_results

SHORT = ReproduceOptions(t_final=0.5, sensitivity=False, budget=False)


@pytest.fixture(scope="module")
def fast_and_reference():
    picked = [c for c in cases(SHORT) if c.key[0] == "table" and c.name in ("ndo_smc", "coupled_smc")]
    return run_cases(picked, SHORT), run_cases(picked, dataclasses.replace(SHORT, reference=True))


@pytest.mark.slow
def test_fast_plan_agrees_with_the_reference_within_the_documented_tolerance(fast_and_reference):
    fast, ref = fast_and_reference
    names = ("ndo_smc", "coupled_smc")
    for f, r in zip(_rows(fast, "table", names), _rows(ref, "table", names)):
        assert f["status"] == r["status"]
        worst = max(abs(f[a][n] / r[a][n] - 1) for a in ("phi1", "phi2") for n in r[a])
        assert worst <= TOLERANCE[f["controller"]], (f["controller"], f["ic"], worst)
    # the plans differ: the fast one is not the reference run again
    assert fast[("table", "ndo_smc", "IC1")].metrics.tolist() != ref[("table", "ndo_smc", "IC1")].metrics.tolist()


@pytest.mark.slow
def test_budget_runs_clip_the_applied_torque_and_figures_get_a_suffix(fast_and_reference, tmp_path):
    opts = dataclasses.replace(SHORT, t_final=0.3, budget=True)
    picked = [c for c in cases(opts) if c.key[0] == "budget" and c.name == "lqr"]
    results = run_cases(picked, opts)
    rows = _rows(results, "budget", ["lqr"], with_paper=False)
    assert [r["ic"] for r in rows] == list(IC_NAMES)
    # IC-(2) asks 16 N m of the LQR at t = 0: the applied torque stays at the budget's limit
    assert rows[1]["max_abs_u"] == pytest.approx(BUDGET.u_max)
    u = np.asarray(results[("budget", "lqr", "IC2")].trajectory.u)
    assert np.max(np.abs(u)) <= BUDGET.u_max + 1e-12
    fast, _ = fast_and_reference
    names = ("ndo_smc", "coupled_smc")
    by_name = {n: stack_results(fast, [("table", n, ic) for ic in IC_NAMES]) for n in names}
    written = _budget_figures(tmp_path, SHORT, by_name, _rows(fast, "table", names))
    assert sorted(written) == ["fig3_ic1_budget.png", "fig4_ic2_budget.png", "fig5_estimates_budget.png",
                               "fig6_phase_budget.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(written)


def test_static_offset_is_the_equilibrium_of_the_nonlinear_plant_on_the_surface(varied):
    # Independent: solve z2' = z4' = 0 of the full nonlinear dynamics plus sigma = 0 at rest
    # for a small steady disturbance in each channel; the ratios must be the linear ones.
    K = np.asarray(paper.K)
    s = static_offset(varied, K)
    f = jax.jit(fj.dynamics)
    for channel in (0, 1):
        d = np.zeros(2)
        d[channel] = 1e-4

        def residual(x):
            phi1, phi2, u = x
            zdot = np.asarray(f(varied, np.array([phi1, 0.0, phi2, 0.0]), u))
            return [zdot[1] + d[0], zdot[3] + d[1], K[0] * phi1 + K[2] * phi2]

        phi1, phi2, _ = optimize.fsolve(residual, [0.0, 0.0, 0.0], xtol=1e-12)
        assert phi2 / 1e-4 == pytest.approx(s.tilt[channel], rel=1e-3)
        assert phi1 / 1e-4 == pytest.approx(s.arm[channel], rel=1e-3)
    # the numbers quoted in docs/guide/reproduce.md: about -0.022 rad per rad/s^2 on the nominal plant, 0.96 rad with the printed K varied
    assert static_offset(fj.FurutaParams.paper(), K).tilt[0] == pytest.approx(-0.0219, abs=5e-4)
    assert s.arm[0] == pytest.approx(0.96, abs=0.01)


def test_offset_section_states_why_the_ic1_row_cannot_be_matched(varied):
    # The quasi-static arm response r1 d_c1 + r2 d_c2 alone has a phi1 IAE above the paper's 5.999.
    s = static_offset(varied, paper.K)
    dist = fj.Sinusoids()
    iae, _ = integrate.quad(lambda t: abs(float(np.asarray(dist(t)) @ s.arm)), 0.0, 20.0, limit=200)
    row = {"phi1": {"IAE": 17.7}}
    text = reproduce_report.offset_section(varied, dist, 20.0, {"printed K": paper.K}, row, {})
    assert f"phi1 IAE {iae:.3g} over 20 s" in text and iae > paper.TABLE1[("ndo_smc", "IC1")]["phi1"]["IAE"]


def test_a_step_the_rule_rejects_fails_before_anything_is_written(tmp_path):
    # the checks run on the worker threads; the error still comes before any file or log line
    from furuta_jax.reproduce import reproduce

    lines = []
    out = tmp_path / "out"
    opts = ReproduceOptions(t_final=0.2, solver="rk4", dt=1e-2, sensitivity=False, budget=False)
    with pytest.raises(ValueError, match="dt must be at most .* s for the rk4 solver"):
        reproduce(out, opts, log=lines.append)
    assert not out.exists() and lines == []


def test_table1_md_has_units_t_event_max_u_and_marks_indices_cut_at_the_event(tmp_path):
    import csv
    import json

    from furuta_jax.reproduce.pipeline import _write_table

    def indices(k):
        return {a: {n: k * (i + 1) for i, n in enumerate(("IAE", "ITAE", "ISE", "ITSE"))} for a in ("phi1", "phi2")}

    rows = [{"controller": "ndo_smc", "ic": "IC1", "status": "stabilized", "t_event": None, "max_abs_u": 7.25,
             **indices(1.0), "paper": paper.TABLE1[("ndo_smc", "IC1")]},
            {"controller": "coupled_smc", "ic": "IC2", "status": "diverged", "t_event": 0.3125, "max_abs_u": 41.5,
             **indices(0.01), "paper": None}]
    _write_table(tmp_path, "table1", {"t_final": 20.0}, rows)
    lines = (tmp_path / "table1.md").read_text().splitlines()
    head = [c.strip() for c in lines[0].strip("|").split(" | ")]
    assert head[:5] == ["controller", "IC", "status", "t_event (s)", r"max \|u\| (N m)"]
    assert head[5:] == [f"{a} {n} ({u})" for a in ("phi1", "phi2")
                        for n, u in (("IAE", "rad s"), ("ITAE", "rad s^2"), ("ISE", "rad^2 s"), ("ITSE", "rad^2 s^2"))]
    body = {line.split(" | ")[0].strip("| "): [c.strip() for c in line.strip("|").split(" | ")] for line in lines[2:]
            if line.startswith("|")}
    ours, failed = body["NDO-SMC (ours)"], body["coupled SMC (ours)"]
    assert ours[3:6] == ["-", "7.25", "1"] and "to event" not in " ".join(ours)
    assert failed[2:5] == ["diverged", "0.3125", "41.5"]
    assert all(c.endswith("(to event)") for c in failed[5:]) and failed[5] == "0.01 (to event)"
    assert "to event" not in " ".join(body["NDO-SMC (paper)"])
    assert any("[0, t_event]" in line for line in lines)  # the note says what the mark means
    # table1.json and table1.csv: the numbers as they were, no marks
    data = json.loads((tmp_path / "table1.json").read_text())["rows"]
    assert [r["t_event"] for r in data] == [None, 0.3125] and data[1]["phi1"] == rows[1]["phi1"]
    with open(tmp_path / "table1.csv", newline="") as f:
        table = list(csv.reader(f))
    assert table[0][:5] == ["controller", "ic", "status", "t_event_s", "max_abs_u_Nm"]
    assert table[2][3:6] == ["0.3125", "41.5", "0.01"]


REFERENCE = Path(__file__).resolve().parent / "data" / "table1_short_reference.json"
"""Table 1 of ``SHORT`` (0.5 s), written by the release before the package was laid out by layers."""
REFERENCE_RTOL = 1e-6
"""XLA's code for another CPU may round differently (FMA contraction, vector width); the NDO-SMC's
power-rate term |sigma|^gamma (gamma = 1/2) turns a rounding difference e into about sqrt(e) ~ 1e-8,
and the 500 steps of 0.5 s add it up: 1e-6 leaves a decade above that. The coupled SMC is left out: its
sgn() turns one rounding difference at sigma = 0 into a torque step of 2 k. On the machine that wrote
the file every number agrees bit for bit."""


def test_table1_numbers_are_those_of_the_reference_file():
    from furuta_jax.reproduce import table1

    reference = json.loads(REFERENCE.read_text())
    assert reference["t_final"] == SHORT.t_final
    rows, _ = table1(SHORT)
    got = {(r["controller"], r["ic"]): r for r in rows}
    assert set(got) == {(r["controller"], r["ic"]) for r in reference["rows"]}
    for ref in (r for r in reference["rows"] if r["controller"] != "coupled_smc"):
        row = got[(ref["controller"], ref["ic"])]
        assert row["status"] == ref["status"]
        assert (row["t_event"] is None) == (ref["t_event"] is None)
        if ref["t_event"] is not None:
            assert row["t_event"] == pytest.approx(ref["t_event"], abs=1.5 * 1e-3)  # within a step
        for angle in ("phi1", "phi2"):
            for index, value in ref[angle].items():
                assert row[angle][index] == pytest.approx(value, rel=REFERENCE_RTOL), (ref["controller"], ref["ic"], angle, index)
        assert row["max_abs_u"] == pytest.approx(ref["max_abs_u"], rel=REFERENCE_RTOL)
