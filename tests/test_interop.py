"""furuta_jax.output.interop: the python-control bridge and results as dicts / CSV, read back."""

import csv
import builtins
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.output import interop
from furuta_jax.model import paper

control = pytest.importorskip("control")

_lqr = jax.jit(fj.lqr)  # compiled once for every test here
CFG = fj.SimConfig.fast(t_final=1.0, save_every=50)  # Lawson RK4, dt = 1e-3 s: 21 samples


@pytest.fixture(scope="module")
def batch(varied):
    # Three pendulum angles; the last one is far beyond any controller's reach (diverges).
    z0 = jnp.array([[0.1, 0.0, 0.2, 0.0], [1.1, 0.0, 0.5, 0.0], [0.0, 0.0, 1.5, 8.0]])
    return fj.simulate_batch(fj.NdoSmc.paper(), varied, z0, CFG)


def test_statespace_is_the_linearization_and_reproduces_the_papers_32(nominal):
    sys = interop.to_statespace(nominal)
    A, B = jax.jit(fj.linearize)(nominal)
    np.testing.assert_allclose(sys.A, np.asarray(A), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(sys.B[:, 0], np.asarray(B), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(sys.C, np.eye(4))
    np.testing.assert_array_equal(sys.D, np.zeros((4, 1)))
    # FurutaParams.paper() inverts (32), so the printed matrices come back (4 printed digits).
    np.testing.assert_allclose(sys.A, paper.A, rtol=2e-3, atol=1e-3)
    np.testing.assert_allclose(sys.B[:, 0], paper.B, rtol=2e-3)
    assert sys.input_labels == ["u"] and sys.state_labels == list(interop.STATE_NAMES)
    # The upright pendulum is open-loop unstable: exactly one pole in the right half plane.
    assert sum(p.real > 1e-9 for p in control.poles(sys)) == 1


def test_lqr_matches_python_control_on_the_printed_linearization():
    K_ctrl, S_ctrl, _ = control.lqr(paper.A, paper.B.reshape(4, 1), paper.Q, paper.R)
    np.testing.assert_allclose(fj.paper_lqr_gain(), np.asarray(K_ctrl)[0], rtol=1e-7, atol=1e-10)
    K, P = _lqr(jnp.asarray(paper.A), jnp.asarray(paper.B), jnp.asarray(paper.Q), paper.R)
    np.testing.assert_allclose(np.asarray(K), np.asarray(K_ctrl)[0], rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose(np.asarray(P), np.asarray(S_ctrl), rtol=1e-7, atol=1e-10)


@pytest.mark.parametrize("name", ["paper", "qube_servo2"])
def test_lqr_matches_python_control_on_a_plants_statespace(name):
    params = fj.FurutaParams.paper() if name == "paper" else fj.preset(name).params
    sys = interop.to_statespace(params)
    K_ctrl, _, E = control.lqr(sys, paper.Q, paper.R)
    K, _ = _lqr(jnp.asarray(sys.A), jnp.asarray(sys.B[:, 0]), jnp.asarray(paper.Q), paper.R)
    np.testing.assert_allclose(np.asarray(K), np.asarray(K_ctrl)[0], rtol=1e-7, atol=1e-10)
    assert np.all(np.real(E) < 0)  # the closed loop A - B K is stable


def test_statespace_rejects_a_plant_batch_and_a_bad_operating_point(nominal):
    with pytest.raises(ValueError, match="params: one plant"):
        interop.to_statespace(nominal.scaled({"m2": np.array([1.0, 1.5])}))
    with pytest.raises(ValueError, match=r"z0 must be 4 finite numbers"):
        interop.to_statespace(nominal, z0=[0.0, 0.0, 0.1])
    with pytest.raises(ValueError, match="u0 must be a finite torque"):
        interop.to_statespace(nominal, u0=float("nan"))


def test_missing_python_control_is_a_clear_import_error(monkeypatch, nominal):
    real_import = builtins.__import__

    def no_control(name, *args, **kwargs):
        if name == "control":
            raise ImportError("No module named 'control'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_control)
    with pytest.raises(ImportError, match=r"pip install 'furuta-jax\[control\]'"):
        interop.to_statespace(nominal)


def test_result_to_dict_has_one_row_per_trajectory_with_the_results_values(batch):
    cols = interop.result_to_dict(batch)
    assert {len(v) for v in cols.values()} == {3}
    assert cols["index"] == [(0,), (1,), (2,)]
    assert cols["status"] == list(batch.status_names())
    # 1 s: the small angle has settled, the large one is still converging, the last one fell.
    assert cols["status"] == ["stabilized", "unsettled", "diverged"]
    assert cols["t_event"][:2] == [None, None] and 0 < cols["t_event"][2] < 1.0
    np.testing.assert_allclose(cols["phi2_ITSE"], np.asarray(batch.metric("phi2", "ITSE")), rtol=0, atol=0)
    np.testing.assert_allclose(cols["phi1_IAE"], np.asarray(batch.metric("phi1", "IAE")), rtol=0, atol=0)
    np.testing.assert_allclose(cols["final_phi2dot"], np.asarray(batch.final_z)[:, 3], rtol=0, atol=0)
    assert all(type(v) is float for v in cols["effort"])


def test_result_csv_reads_back_to_the_same_table(tmp_path, batch):
    path = interop.result_to_csv(batch, tmp_path / "runs.csv")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    cols = interop.result_to_dict(batch)
    assert len(rows) == 3 and list(rows[0]) == list(cols)
    for i, row in enumerate(rows):
        assert row["status"] == cols["status"][i]
        assert tuple(int(v) for v in row["index"].split()) == cols["index"][i]
        assert (row["t_event"] == "") == (cols["t_event"][i] is None)
        for key in ("phi1_ITSE", "phi2_ISE", "max_abs_u", "chattering", "final_phi1"):
            assert float(row[key]) == cols[key][i]  # full precision: exact round trip


def test_unbatched_result_is_one_row(batch):
    res = jax.tree_util.tree_map(lambda a: a[0], batch)  # what fj.simulate returns for the first state
    cols = interop.result_to_dict(res)
    assert cols["index"] == [()] and len(cols["status"]) == 1
    assert cols["phi2_ITSE"][0] == float(res.metric("phi2", "ITSE"))


def test_trajectory_csv_has_one_row_per_time_and_reads_back(tmp_path, batch):
    path = interop.trajectory_to_csv(batch, tmp_path / "run1.csv", index=1)
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    traj = batch.trajectory
    n = np.asarray(traj.t).shape[-1]
    assert n == 21 and len(rows) == n
    assert list(rows[0])[:7] == ["t", "phi1", "phi1dot", "phi2", "phi2dot", "u", "sigma"]
    assert sum(k.startswith("xc_") for k in rows[0]) == np.asarray(traj.xc).shape[-1]
    t = np.array([float(r["t"]) for r in rows])
    np.testing.assert_allclose(t, np.arange(n) * 0.05, atol=1e-12)
    np.testing.assert_array_equal([float(r["phi2"]) for r in rows], np.asarray(traj.z)[1, :, 2])
    np.testing.assert_array_equal([float(r["u"]) for r in rows], np.asarray(traj.u)[1])
    assert math.isclose(float(rows[0]["phi2"]), 0.5)


def test_trajectory_export_rejects_missing_or_ambiguous_trajectories(batch):
    with pytest.raises(ValueError, match="save_every"):
        interop.trajectory_to_dict(batch._replace(trajectory=None))
    with pytest.raises(ValueError, match="index"):
        interop.trajectory_to_dict(batch)
    with pytest.raises(ValueError, match="index"):
        interop.trajectory_to_dict(batch, index=3)
    one = interop.trajectory_to_dict(batch.trajectory, index=(0,))
    assert one["phi2"][0] == pytest.approx(0.2)
