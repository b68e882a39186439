"""Reproduction 'frequency-response' (seed 6.3.2, Fig. 118, eq. 80) and jaxsim.frf."""

import numpy as np
import pytest

from jaxsim.config import load_config
from jaxsim.frf import fit_rigid_body, linear_frf, rigid_body_frf, steady_state, stepped_sine
from jaxsim.model import make_model
from jaxsim.reproduce import frequency_response as fr


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    return fr.run(tmp_path_factory.mktemp("frequency_response"), quick=True)


def test_writes_the_figure(result):
    (path,) = result.figures
    assert path.suffix == ".png" and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_compared_rows_pass_except_the_documented_discrepancy(result):
    compared = [r for r in result.rows if r.passed is not None]
    failed = {r.quantity for r in compared if not r.passed}
    assert failed == set(fr.KNOWN_DISCREPANCIES), "\n" + result.table()
    by_name = {r.quantity: r for r in result.rows}
    assert by_name["Harmonic Drive mode (sliding)"].passed
    assert by_name["d_E, eq. 80 fit"].seed == fr.SEED_DGC and by_name["d_E, eq. 80 fit"].passed


def test_fit_recovers_a_synthetic_rigid_body():
    f = np.geomspace(0.1, 5.0, 30)
    J, d, rms_db, _ = fit_rigid_body(f, rigid_body_frf(f, 1234.0, 5678.0), 5.0)
    assert J == pytest.approx(1234.0, rel=1e-8) and d == pytest.approx(5678.0, rel=1e-8)
    assert rms_db < 1e-8


def test_steady_state_is_steady(open_loop):
    # The plant started in the computed steady sliding state stays there under the bias torque.
    model, params = make_model(load_config("test_stand"), noise=False)
    state, tau = steady_state(model, params, fr.OMEGA_SLIDING)
    n = 160 * 148 / 12
    assert tau * n == pytest.approx(230 + 7.7e3 * fr.OMEGA_SLIDING + 2.86e-5 * n**2 * fr.OMEGA_SLIDING, rel=2e-3)
    states, _ = open_loop(model, params, state, tau, 4000, (0.0, fr.OMEGA_SLIDING, 0.0))  # 1 s
    assert np.max(np.abs(np.asarray(states.dq) - np.asarray(state.dq))) < 1e-10  # rad
    assert np.max(np.abs(np.asarray(states.dp))) < 1e-9  # rad/s
    assert np.max(np.abs(np.asarray(states.z) - float(state.z))) < 1e-12


def test_simulated_frf_matches_python_control_in_sliding_and_pre_sliding():
    # Independent oracle: python-control's linearised plant, at frequencies away from the grid of the run.
    model, params = make_model(load_config("test_stand"), noise=False)
    f = np.array([0.5, 3.0, 12.0, 30.0, 45.0])
    for omega0, amp, kind in ((fr.OMEGA_SLIDING, fr.AMPLITUDE_SLIDING, "sliding"), (0.0, fr.AMPLITUDE_STICK, "stick")):
        H, ok = stepped_sine(model, params, f, amp, omega0, settle=1.5, window=2.0)
        L = linear_frf(model, params, f, kind)
        assert ok
        assert np.max(np.abs(20 * np.log10(np.abs(H / L)))) < 0.3, kind
        assert np.max(np.abs(np.rad2deg(np.angle(H / L)))) < 2.0, kind
