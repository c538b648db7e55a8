"""Checks before any work: the step-size rule on every plant of a batch, Lawson RK4's accuracy bound,
sample periods, values that only overflow later, memory, options that were ignored, messages that
named nothing. Every case runs no simulation (the checks refuse first), so the file runs in seconds."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.cli import main
from furuta_jax.model.params import FIELDS
from furuta_jax.sim.closed_loop import closed_loop_jacobian

LAWSON = fj.SimConfig(t_final=0.1, solver="lawson_rk4", dt=0.01)
"""The map's step (the rule's 1e-2 s) on a short horizon."""


def _one_line(capsys, rc, *needles):
    err = capsys.readouterr().err.strip().splitlines()
    lines = [line for line in err if not line.startswith("warning:")]
    assert rc == 2 and len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def _batch(nominal, n, index, **scale):
    """n copies of the nominal plant, member ``index`` scaled by ``scale``."""
    fields = {f: np.full(n, float(getattr(nominal, f))) for f in FIELDS}
    for f, s in scale.items():
        fields[f][index] *= s
    return fj.FurutaParams(**fields)


# ----------------------------------------------------------------------------- every member


def test_a_stiff_member_of_a_batch_is_refused_like_it_is_alone(nominal):
    ctrl = fj.NdoSmc.paper()
    with pytest.raises(ValueError, match="dt must be at most"):
        fj.check_step(ctrl, nominal.scaled(J1=0.01), LAWSON)
    with pytest.raises(ValueError, match=r"case 99 of 100.*J1 = 0\.000174"):
        fj.check_step(ctrl, _batch(nominal, 100, 99, J1=0.01), LAWSON)
    fj.check_step(ctrl, _batch(nominal, 100, 99, J1=1.01), LAWSON)  # a mild variation passes


def test_the_batch_limit_is_the_smallest_member_limit(nominal):
    """Independent of the union argument: the rule on each plant alone, then the minimum."""
    from furuta_jax.sim.member_steps import rule_limit
    from furuta_jax.sim.step_checks import step_limit

    ctrl = fj.NdoSmc.paper()
    batch = _batch(nominal, 3, 1, J1=0.2)
    batch = fj.FurutaParams(**{f: np.asarray(getattr(batch, f)) * (np.array([1.0, 1.0, 1.3]) if f == "m2" else 1.0)
                               for f in FIELDS})
    alone = [step_limit(ctrl, fj.FurutaParams(**{f: float(np.asarray(getattr(batch, f))[i]) for f in FIELDS}), LAWSON)
             for i in range(3)]
    assert rule_limit(ctrl, batch, LAWSON) == pytest.approx(min(alone), rel=1e-9)
    assert np.argmin(alone) == 1


def test_cli_refuses_the_stiff_case_100_of_100(tmp_path, capsys):
    cases = [{"ic": [0.1, 0, 0.1, 0]}] * 99 + [{"ic": [0.1, 0, 0.1, 0], "scale": {"J1": 0.01}}]
    (tmp_path / "c.json").write_text(json.dumps(cases))
    rc = main(["evaluate", "--cases", str(tmp_path / "c.json"), "--out", str(tmp_path / "o.json"), "--dt", "0.01",
               "--t-final", "1"])
    _one_line(capsys, rc, "--dt must be at most", "case 99 of 100")
    assert not (tmp_path / "o.json").exists()


def test_lawson_accuracy_bound_is_one_over_the_fastest_sampled_rate(nominal):
    """The bound |rate| dt <= 1 from the eigenvalues computed here with NumPy: dt = 0.05 s (a map
    that agrees with dt = 1e-3 s on a third of its labels) is refused, a step under the bound is not."""
    ctrl = fj.NdoSmc.paper()
    jac = closed_loop_jacobian(ctrl, nominal)
    exact = np.zeros_like(jac)
    exact[4:, 4:] = np.asarray(ctrl.linear_part())
    fastest = np.max(np.abs(np.linalg.eigvals(jac - exact)))
    bound = fj.LawsonRK4.accuracy_reach / fastest
    assert 0.02 < bound < 0.05  # the plant's fastest rate, 22 1/s: the observer is integrated exactly
    with pytest.raises(ValueError, match="accuracy"):
        fj.check_step(ctrl, nominal, fj.SimConfig(t_final=1.0, solver="lawson_rk4", dt=0.05))
    fj.check_step(ctrl, nominal, fj.SimConfig(t_final=1.0, solver="lawson_rk4", dt=0.025))
    assert fj.LawsonRK4(dt=1e-3).max_dt(ctrl, jac) == pytest.approx(min(bound, fj.LawsonRK4(dt=1e-3).stability_limit(
        np.linalg.eigvals(jac - exact))), rel=1e-9)


def test_sample_periods_give_at_least_ten_samples():
    with pytest.raises(ValueError, match=r"Ts must be at most t_final / 10"):
        fj.SimConfig(t_final=0.5, solver="lawson_rk4", dt=1e-3, sampling=fj.Sampling(Ts=0.1)).validate()
    fj.SimConfig(t_final=0.5, solver="lawson_rk4", dt=1e-3, sampling=fj.Sampling(Ts=0.05)).validate()


@pytest.mark.parametrize("command", ["evaluate", "map", "tune", "reproduce", "animate"])
def test_cli_refuses_a_sample_period_beyond_the_horizon(command, tmp_path, capsys):
    out = {"evaluate": "o.json", "animate": "a.gif"}.get(command, "d")
    extra = ["--ic", "IC1"] if command == "evaluate" else []
    rc = main([command, *extra, "--out", str(tmp_path / out), "--ts", "1e7", "--t-final", "0.5"])
    _one_line(capsys, rc, "--ts", "--t-final")
    assert not (tmp_path / out).exists()


# ----------------------------------------------------------------------------- values checked up front


@pytest.mark.parametrize("option, text, field", [
    ("--gains", '{"p1": ' + "1" * 400 + "}", "p1"),
    ("--gains", '{"p1": ' + "1" * 5000 + "}", "p1"),
    ("--cases", '[{"ic": [' + "1" * 400 + ", 0, 0, 0]}]", "[0].ic[0]"),
    ("--cases", '[{"ic": [0, 0, 0, 0], "scale": {"m2": -' + "9" * 5000 + "}}]", "[0].scale.m2"),
])
def test_json_integers_beyond_float_range_are_named(option, text, field, tmp_path, capsys):
    path = tmp_path / "in.json"
    path.write_text(text)
    other = ["--ic", "IC1"] if option == "--gains" else []
    rc = main(["evaluate", option, str(path), *other, "--out", str(tmp_path / "o.json")])
    _one_line(capsys, rc, option, str(path), field, "too large")


@pytest.mark.parametrize("name, text", [("c.json", '{"steps": ' + "1" * 400 + "}"), ("c.toml", "steps = " + "1" * 400)])
def test_tune_config_integers_beyond_float_range_are_named(name, text, tmp_path, capsys):
    (tmp_path / name).write_text(text)
    rc = main(["tune", "--config", str(tmp_path / name), "--out", str(tmp_path / "d")])
    _one_line(capsys, rc, "--config", "steps", "too large")


@pytest.mark.parametrize("flag, option", [(["--lr", "1e300"], "--learning-rate"), (["--penalty", "1e300"], "--penalty"),
                                          (["--weight", "effort=1e300"], "--weight effort")])
def test_tune_values_whose_results_overflow_are_refused(flag, option, tmp_path, capsys):
    _one_line(capsys, main(["tune", *flag, "--out", str(tmp_path / "d")]), option, "at most")
    assert not (tmp_path / "d").exists()
    from furuta_jax.tuning import TuneConfig

    with pytest.raises(ValueError, match="learning_rate must be at most"):
        TuneConfig(learning_rate=1e300).validate()


def test_animation_frames_are_counted_and_sized_before_anything_is_allocated(tmp_path, capsys):
    from furuta_jax.output import animation

    assert animation.frame_count(0.1, 25, 1e-9) == animation.MAX_FRAMES + 1  # no 93 GiB arange
    assert animation.frame_count(2.0, 25, 1.0) == len(animation.frame_times(2.0, 25, 1.0)) == 51
    with pytest.raises(ValueError, match="GiB"):
        animation.check_memory(2001, 3, 600, ".gif")
    animation.check_memory(2001, 3, 600, ".mp4")  # streamed to ffmpeg
    _one_line(capsys, main(["animate", "--out", str(tmp_path / "a.gif"), "--t-final", "0.1", "--speed", "1e-8"]), "--t-final")
    _one_line(capsys, main(["animate", "--out", str(tmp_path / "a.gif"), "--t-final", "20", "--fps", "100", "--dpi", "600",
                            "--controller", "ndo_smc,lqr,coupled_smc"]), "--dpi", "GiB")


def test_evaluate_output_is_streamed_with_the_same_text(tmp_path):
    from furuta_jax.output.io import stamped, write_json
    from furuta_jax.output.json_stream import write_json_items

    doc = {"inputs": {"cases": [{"ic": [0.1, 0, 0, 0]}]}, "config": {"dt": 1e-3}, "results": [{"a": 1, "b": [1, None]}, {"a": 2}]}
    for items in (doc["results"], []):
        with stamped():
            write_json(tmp_path / "whole.json", {**doc, "results": items})
            write_json_items(tmp_path / "streamed.json", doc, "results", iter(items))
        assert (tmp_path / "streamed.json").read_text() == (tmp_path / "whole.json").read_text()


def test_lazy_records_equal_the_list(nominal):
    from furuta_jax.sim.evaluate import evaluate_cases

    cases = [{"ic": [0.1, 0, 0.1, 0]}, {"ic": [3.0, 0, 1.5, 0]}]
    config = fj.SimConfig(t_final=0.2, solver="lawson_rk4", dt=1e-3)
    lazy = evaluate_cases(fj.NdoSmc.paper(), cases, config, lazy=True)
    assert list(lazy) == evaluate_cases(fj.NdoSmc.paper(), cases, config) and len(lazy) == 2
    assert sum(lazy.status_counts().values()) == 2


@pytest.mark.parametrize("argv, option", [
    (["map", "--range", "phi2=.pi:pi"], "--range"),
    (["map", "--range", "phi2=-1e308:1e308"], "--range"),
    (["animate", "--controller", ","], "--controller"),
    (["map", "--range", "phi2=0:1", "--range", "phi2=0:2"], "--range"),
    (["map", "--ic", "IC1", "--fixed", "phi1dot=1"], "--fixed"),
    (["map", "--ic", "IC1", "--range", "phi1=0:1"], "--range"),
    (["reproduce", "--reference", "--solver", "lawson_rk4"], "--reference"),
])
def test_messages_name_the_option(argv, option, tmp_path, capsys):
    out = "a.gif" if argv[0] == "animate" else "d"
    with np.errstate(all="raise"):  # no numpy overflow warning before the message
        rc = main([argv[0], "--out", str(tmp_path / out), *argv[1:]])
    _one_line(capsys, rc, option)


@pytest.mark.parametrize("command", ["evaluate", "map", "tune", "reproduce", "animate"])
def test_an_abbreviated_config_option_is_refused(command, tmp_path, capsys):
    (tmp_path / "c.toml").write_text("t_final = -1\n")
    out = {"evaluate": "o.json", "animate": "a.gif"}.get(command, "d")
    for conf in (["--conf", str(tmp_path / "c.toml")], [f"--conf={tmp_path / 'c.toml'}"]):
        _one_line(capsys, main([command, "--out", str(tmp_path / out), *conf]), "--conf")


def test_out_over_an_input_is_refused(tmp_path, capsys):
    cases = tmp_path / "c.json"
    cases.write_text(json.dumps([{"ic": [0.1, 0, 0.1, 0]}]))
    before = cases.read_text()
    _one_line(capsys, main(["evaluate", "--cases", str(cases), "--out", str(cases)]), "--out", "--cases")
    (tmp_path / "d").mkdir()
    gains = tmp_path / "d" / "summary.json"
    gains.write_text("{}")
    _one_line(capsys, main(["map", "--gains", str(gains), "--out", str(tmp_path / "d")]), "--out", "--gains")
    assert cases.read_text() == before


# ----------------------------------------------------------------------------- the Python API


@pytest.mark.parametrize("change, name", [
    (dict(R=-1.0), "R"), (dict(R=0.0), "R"), (dict(Q=np.full((4, 4), np.nan)), "Q"), (dict(Q=-np.eye(4)), "Q"),
    (dict(Q=np.triu(np.ones((4, 4)))), "Q"), (dict(B=np.zeros(4)), "stabilizable"), (dict(B=[1.0, 2.0, 3.0]), "B"),
    (dict(A="x"), "A"), (dict(R=np.eye(2)), "R"),
])
def test_lqr_refuses_a_problem_without_a_stabilizing_solution(change, name):
    args = {"A": fj.paper.A, "B": fj.paper.B, "Q": fj.paper.Q, "R": fj.paper.R, **change}
    with pytest.raises(ValueError, match=name):
        fj.lqr(**args)


def test_lqr_still_traces_under_jit_and_grad():
    """The checks skip tracers: jit and grad of lqr trace (make_jaxpr: traced, not compiled)."""
    f = lambda q: fj.lqr(fj.paper.A, fj.paper.B, jnp.diag(q), fj.paper.R)[0].sum()  # noqa: E731
    assert jax.make_jaxpr(jax.grad(f))(jnp.asarray(np.diag(fj.paper.Q))).jaxpr.eqns
    assert jax.make_jaxpr(fj.lqr)(fj.paper.A, fj.paper.B, fj.paper.Q, fj.paper.R).jaxpr.eqns


@pytest.mark.parametrize("build, name", [
    (lambda: fj.observer_matrix([1.0, 2.0, 3.0]), "p"),
    (lambda: fj.observer_poles([1.0, 2.0, 3.0]), "p"),
    (lambda: fj.Sensors(seed=1.5), "seed"), (lambda: fj.Sensors(seed="x"), "seed"),
    (lambda: fj.Sensors(seed=-1), "seed"), (lambda: fj.Sensors(seed=2**70), "seed"),
    (lambda: fj.SimConfig(criteria="x"), "criteria"),
    (lambda: fj.SimConfig(t_final=[1, 2]), "t_final"), (lambda: fj.SimConfig(dt=[1e-3]), "dt"),
    (lambda: fj.FurutaParams(m2=jnp.array(True), l1=1.0, l2=1.0, J1=1.0, J2=1.0), "m2"),
    (lambda: fj.FurutaParams(m2=jnp.array(1.0 + 1j), l1=1.0, l2=1.0, J1=1.0, J2=1.0), "m2"),
    (lambda: fj.FurutaParams(m2=np.array(1.0 + 0j), l1=1.0, l2=1.0, J1=1.0, J2=1.0), "m2"),
    (lambda: fj.FurutaParams.paper().scaled([1.5]), "factors"),
    (lambda: fj.simulate("x", fj.FurutaParams.paper(), np.zeros(4)), "controller"),
    (lambda: fj.simulate(fj.NdoSmc.paper(), "x", np.zeros(4)), "params"),
    (lambda: fj.simulate(fj.NdoSmc.paper(), fj.FurutaParams.paper(), np.zeros(4), "x"), "config"),
    (lambda: fj.simulate_batch(fj.NdoSmc.paper(), fj.FurutaParams.paper(), np.zeros((2, 4)), LAWSON,
                               disturbance_scale=[np.nan, 1.0]), "disturbance_scale"),
    (lambda: fj.simulate_batch(fj.NdoSmc.paper(), fj.FurutaParams.paper(), np.zeros((2, 4)), LAWSON, controller_axes=0),
     "controller_axes"),
    (lambda: fj.check_step(None, fj.FurutaParams.paper(), LAWSON), "controller"),
    (lambda: fj.accuracy_warning(fj.NdoSmc.paper(), None), "config"),
    (lambda: fj.batch_summary([1, 2]), "result"), (lambda: fj.result_records("x"), "result"),
    (lambda: fj.metrics_dict([1.0, 2.0]), "metrics"), (lambda: fj.batch_axes("x"), "tree"),
    (lambda: fj.solver_named(["rk4"]), "solver"), (lambda: fj.unregister_controller(["x"]), "name"),
    (lambda: fj.swing_up_criteria("x"), "base"), (lambda: fj.lyap("x", np.eye(4)), "A"),
    (lambda: fj.linearize(None), "params"), (lambda: fj.linearize(fj.FurutaParams.paper(), [0.0, 1.0]), "z0"),
    (lambda: fj.sliding_poles(fj.paper.A, fj.paper.B, [1.0, 2.0]), "K"),
    (lambda: fj.dynamics(fj.FurutaParams.paper(), [0.0, 1.0, 2.0], 0.0), "z"),
    (lambda: fj.energy(None, np.zeros(4)), "params"),
    (lambda: fj.care_residual(fj.paper.A, fj.paper.B, fj.paper.Q, fj.paper.R, "x"), "P"),
])
def test_the_api_raises_value_errors_naming_the_argument(build, name):
    with pytest.raises(ValueError, match=name):
        build()


def test_concrete_checks_leave_tracers_alone(nominal):
    seeds = jax.vmap(lambda s: fj.Sensors(seed=s).seed)(jnp.arange(3))
    np.testing.assert_array_equal(seeds, [0, 1, 2])
    m2 = jax.vmap(lambda m: fj.linearize(fj.FurutaParams(m2=m, l1=nominal.l1, l2=nominal.l2, J1=nominal.J1,
                                                         J2=nominal.J2))[1])(jnp.array([0.05, 0.06]))
    assert m2.shape == (2, 4)
    assert jax.grad(lambda z: fj.energy(nominal, z))(jnp.ones(4)).shape == (4,)


def test_simulate_runs_inside_a_users_jit(nominal):
    ctrl, config = fj.NdoSmc.paper(), fj.SimConfig(t_final=0.05, solver="lawson_rk4", dt=1e-3)
    z0 = jnp.array([0.1, 0.0, 0.1, 0.0])
    traced = jax.jit(lambda z: fj.simulate(ctrl, nominal, z, config).metrics)(z0)
    np.testing.assert_array_equal(traced, fj.simulate(ctrl, nominal, z0, config).metrics)


def test_the_old_disturbance_argument_is_checked_too(nominal):
    with pytest.warns(DeprecationWarning), pytest.raises(ValueError, match="disturbance_scale"):
        fj.simulate_batch(fj.NdoSmc.paper(), nominal, np.zeros((2, 4)), LAWSON, disturbance=[np.nan, 1.0])


def test_every_distinct_controller_of_a_batch_is_checked(nominal):
    """A batch of controllers (controller_axes): the stiff member (c2 = 1000) is refused, not only the first."""
    controllers = [fj.NdoSmc.paper(), fj.NdoSmc.paper(), fj.NdoSmc.paper(c2=1000.0)]
    stacked = jax.tree_util.tree_map(lambda *a: np.stack([np.asarray(x) for x in a]), *controllers)
    axes = jax.tree_util.tree_map(lambda _: 0, stacked)
    with pytest.raises(ValueError, match="dt must be at most"):
        fj.check_step(controllers[2], nominal, LAWSON)
    with pytest.raises(ValueError, match="dt must be at most"):
        fj.simulate_batch(stacked, nominal, np.zeros((3, 4)), LAWSON, controller_axes=axes)
