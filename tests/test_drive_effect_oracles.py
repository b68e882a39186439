"""The drive-train effects against closed forms written here, never against numbers the code produced:

- harmonic_drive_friction: the measured motor torque at constant speed shifts by Tc tanh(omega_m / omega_s)
  + b omega_m, reversing with the motor; sized with `coulomb_for_efficiency`, the measured efficiency is
  the one asked for (seed App. A.1: eta_HD = 57 %);
- transmission_error: the geometric twist theta_E1 - N2 theta_GC follows -e(theta_m), e = sum_k A_k
  sin(2 k theta_m + phase_k), on a slow run (the spring twist theta_E1 + e - N2 theta_GC carries the
  nearly constant friction torque);
- random_friction: the field's spectrum, variance and correlation over many seeds against its
  specification; in the closed loop the bearing friction, divided by the Stribeck level, is 1 + f at the
  bearing angle (the table interpolated here with numpy).

One model with the three effects compiled in (noise off), each switched on through its parameters:
one compilation of the closed loop for the file.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsim.config import load_config
from jaxsim.effects import REGISTRY
from jaxsim.effects.harmonic_drive_friction import coulomb_for_efficiency, efficiency
from jaxsim.model import effect_params, make_model
from jaxsim.profiles import profile_params
from jaxsim.simulate import simulate

N_TICKS = 5000  # 5 s at 1 kHz: every run has this length (one compilation)
RAMP = 0.2  # s, the raised-cosine start of the constant-velocity profile
STEADY = slice(1500, None)  # ticks after the ramp and the loop's settling
KEY = jax.random.PRNGKey(0)  # unused: noise off
# The three effects compiled in, all at their neutral values (the transmission error with K = 2 harmonics).
EFFECTS = {"harmonic_drive_friction": {}, "transmission_error": {"amplitude": [0.0, 0.0], "phase": [0.0, 0.0]},
           "random_friction": {}}


@pytest.fixture(scope="module")
def stand():
    return load_config("test_stand")


@pytest.fixture(scope="module")
def drive(stand):
    return make_model(stand, effects=EFFECTS, noise=False)


@pytest.fixture(scope="module")
def ratios(stand):
    """(N1, N2, N) from the configuration: HD ratio, pinion-to-gear ratio, total."""
    n1 = stand.value("transmission", "hd_ratio")
    n2 = stand.value("transmission", "gear_teeth") / stand.value("transmission", "pinion_teeth")
    return n1, n2, n1 * n2


def _with(drive, name, overrides):
    model, params = drive
    return params.replace(effects=dict(params.effects, **{name: effect_params(name, overrides, model.structure)}))


def _run(drive, params, velocity):
    model = drive[0]
    trace = simulate(model, params, "constant", profile_params("constant", velocity=velocity, ramp=RAMP), KEY,
                     n_ticks=N_TICKS)
    return jax.tree_util.tree_map(np.asarray, trace)


def _steady_torque(trace):
    return float(np.mean(trace.tau_measured[STEADY]))


# ------------------------------------------------------------ Harmonic Drive friction

HD_VELOCITY = 0.01  # rad/s at the bearing: omega_m = 19.7 rad/s, tanh(omega_m / 0.5) = 1


@pytest.fixture(scope="module")
def hd_baseline(drive):
    """Mean measured motor torque over the steady window without HD friction, at +- HD_VELOCITY."""
    params = drive[1]
    return {sign: _steady_torque(_run(drive, params, sign * HD_VELOCITY)) for sign in (1.0, -1.0)}


def test_hd_friction_sized_for_57_percent_gives_57_percent(drive, hd_baseline):
    """Tc = (1/eta - 1) tau0 for the baseline torque tau0: the measured tau0 / tau1 is eta (seed App. A.1)."""
    tau0 = hd_baseline[1.0]
    assert tau0 > 0.1  # the bearing's friction through the ratio: 0.27 N m
    coulomb = coulomb_for_efficiency(0.57, tau0)
    tau1 = _steady_torque(_run(drive, _with(drive, "harmonic_drive_friction", {"coulomb": coulomb}), HD_VELOCITY))
    assert tau0 / tau1 == pytest.approx(0.57, rel=2e-3)


@pytest.mark.parametrize("coulomb, viscous, smoothing", [
    (0.2, 2e-3, 0.5),  # tanh saturated: the shift is Tc + b omega_m
    (0.2, 0.0, 40.0),  # inside the regularisation: tanh(19.7 / 40) = 0.46
])
def test_hd_friction_torque_is_coulomb_plus_viscous_and_reverses(drive, ratios, hd_baseline, coulomb, viscous,
                                                                  smoothing):
    """At +-omega_m = +-N v the mean motor torque shifts by +-(Tc tanh(omega_m / omega_s) + b omega_m)."""
    omega_m = ratios[2] * HD_VELOCITY
    loss = coulomb * math.tanh(omega_m / smoothing) + viscous * omega_m  # written here, at the motor shaft
    params = _with(drive, "harmonic_drive_friction",
                   {"coulomb": coulomb, "viscous": viscous, "smoothing_velocity": smoothing})
    for sign in (1.0, -1.0):
        trace = _run(drive, params, sign * HD_VELOCITY)
        assert np.mean(trace.omega_motor[STEADY]) == pytest.approx(sign * omega_m, rel=1e-4)
        tau0, tau1 = hd_baseline[sign], _steady_torque(trace)
        assert tau1 - tau0 == pytest.approx(sign * loss, rel=1e-3)
        # and the module's closed form of the efficiency is the measured one
        measured = tau0 / tau1
        assert measured == pytest.approx(tau0 / (tau0 + sign * loss), rel=1e-3)
        assert measured == pytest.approx(efficiency(coulomb, viscous, abs(tau0), omega_m, smoothing), rel=1e-3)


# ------------------------------------------------------------ transmission error

TE_VELOCITY = 0.001  # rad/s: 2 theta_m turns at 3.9 rad/s (0.63 Hz), far below the 30 Hz HD mode
TE_AMPLITUDE = np.array([1.4e-4, 2e-5])  # rad at the HD output (~1 arcmin ptv)
TE_PHASE = np.array([0.3, 1.0])


def _twist_and_motor_angle(trace, ratios):
    """Geometric twist theta_E1 - N2 theta_GC (rad at the HD output) and the motor angle, per tick."""
    n1, n2, n = ratios
    theta_m = n * trace.theta_ref + trace.motor_offset  # motor_offset = motor reading - N theta_ref
    theta_gc = trace.theta_ref - trace.instrument_error  # instrument_error = theta_ref - GC angle
    return theta_m / n1 - n2 * theta_gc, theta_m


def _kinematic_error(theta_m):
    k = np.arange(1, TE_AMPLITUDE.size + 1)
    return np.sum(TE_AMPLITUDE * np.sin(2 * k * theta_m[:, None] + TE_PHASE), axis=-1)


def test_transmission_error_offsets_the_twist_by_minus_e(drive, ratios):
    """The spring twist theta_E1 + e - N2 theta_GC carries the (nearly constant) friction torque, so the
    geometric twist is constant - e(theta_m): after removing the mean, within 1 % rms of e; a least-squares
    fit of the twist on sin/cos(2 k theta_m) returns the amplitudes and phases."""
    params = _with(drive, "transmission_error", {"amplitude": TE_AMPLITUDE, "phase": TE_PHASE})
    twist, theta_m = _twist_and_motor_angle(_run(drive, params, TE_VELOCITY), ratios)
    twist, theta_m = twist[STEADY], theta_m[STEADY]
    e = _kinematic_error(theta_m)
    assert np.ptp(2 * theta_m) > 4 * math.pi  # two periods of the first harmonic at least
    x, y = twist - twist.mean(), -(e - e.mean())
    rms_e = np.std(e)
    assert np.sqrt(np.mean((x - y) ** 2)) < 0.01 * rms_e
    # Amplitudes and phases: twist = c - sum A_k (cos phi_k sin 2k theta_m + sin phi_k cos 2k theta_m).
    k = np.arange(1, TE_AMPLITUDE.size + 1)
    basis = np.concatenate([np.sin(2 * k * theta_m[:, None]), np.cos(2 * k * theta_m[:, None]),
                            np.ones((theta_m.size, 1))], axis=1)
    coef = np.linalg.lstsq(basis, twist, rcond=None)[0]
    s, c = -coef[:k.size], -coef[k.size:2 * k.size]
    np.testing.assert_allclose(np.hypot(s, c), TE_AMPLITUDE, rtol=0.02)
    np.testing.assert_allclose(np.arctan2(c, s), TE_PHASE, atol=0.02)
    # Without the effect the same run's twist is constant to far below e.
    twist_off, _ = _twist_and_motor_angle(_run(drive, drive[1], TE_VELOCITY), ratios)
    assert np.std(twist_off[STEADY]) < 0.01 * rms_e


# ------------------------------------------------------------ random friction: the field

N_SEEDS = 2048
FIELD_AMPLITUDE = 0.1


def _field_params(correlation_length):
    return effect_params("random_friction", {"amplitude": FIELD_AMPLITUDE, "correlation_length": correlation_length})


def _tables(p, seeds):
    """The effect's tables f(2 pi j / S) for each seed (leading axis)."""
    return jax.vmap(lambda s: REGISTRY["random_friction"].table({**p, "seed": s}))(jnp.asarray(seeds, float))


@jax.jit
def _field_statistics(p, seeds):
    """Over the seeds' tables: the mean periodogram |X_k|^2 (k = 0 .. S/2), the mean square, the largest
    |mean over the turn|."""
    tables = _tables(p, seeds)
    power = jnp.mean(jnp.abs(jnp.fft.rfft(tables, axis=1)) ** 2, axis=0)
    return power, jnp.mean(tables**2), jnp.max(jnp.abs(jnp.mean(tables, axis=1)))


def _circle_correlation(d, l):
    """Correlation at angular distance d of sum_{k>=1} w_k cos(k theta + .) with w_k ~ exp(-(k l)^2 / 2), by
    Poisson summation: sum_{k in Z} exp(-(k l)^2 / 2) cos(k d) = sqrt(2 pi)/l sum_m exp(-(d + 2 pi m)^2 / (2 l^2)),
    less the k = 0 term (the field has zero mean over the turn). -> exp(-d^2 / (2 l^2)) for l << 1."""
    m = np.arange(-3, 4)

    def full(x):
        return math.sqrt(2 * math.pi) / l * np.sum(np.exp(-np.square(x + 2 * math.pi * m) / (2 * l * l)))

    return (full(d) - 1.0) / (full(0.0) - 1.0)


@pytest.fixture(scope="module", params=[0.05, 0.2])
def field(request):
    """(l, `_field_statistics` over N_SEEDS seeds: periodogram, mean square, largest |mean|)."""
    l = request.param
    power, mean_square, max_mean = _field_statistics(_field_params(l), jnp.arange(N_SEEDS, dtype=float))
    return l, np.asarray(power), float(mean_square), float(max_mean)


def test_random_field_spectrum_has_the_correlation_length(field):
    """The correlation exp(-d^2 / (2 l^2)) has the spectrum exp(-(k l)^2 / 2): from the seed-averaged
    periodogram, log P_k = const - (k l)^2 / 2; l from the slope against k^2 within 3 %."""
    l, power, _, _ = field
    k = np.arange(1, int(4.0 / l) + 1)  # (k l)^2 / 2 <= 8: well above rounding
    slope = np.polyfit(k.astype(float) ** 2, np.log(power[k]), 1)[0]
    assert math.sqrt(-2.0 * slope) == pytest.approx(l, rel=0.03)
    assert power[0] < 1e-20 * power[1]  # no mean
    assert power[-1] < 1e-20 * power[1]  # no Nyquist term


def test_random_field_variance_correlation_and_mean(field):
    l, power, mean_square, max_mean = field
    assert max_mean < 1e-12 * FIELD_AMPLITUDE  # zero mean over each turn
    # rms A (the relative spread of the estimate over 2048 seeds: sqrt(l / sqrt(pi)) / sqrt(2048) <= 0.8 %)
    assert mean_square == pytest.approx(FIELD_AMPLITUDE**2, rel=0.03)
    # The circular autocorrelation at lag l from the seed-averaged periodogram (any lag, not only table steps).
    k = np.arange(power.size)
    rho = np.sum(power * np.cos(k * l)) / np.sum(power)
    assert rho == pytest.approx(_circle_correlation(l, l), abs=0.015)
    assert rho == pytest.approx(math.exp(-0.5), abs=0.05)  # the l << 2 pi limit (0.57 at l = 0.2)
    assert np.sum(power * np.cos(k * 3 * l)) / np.sum(power) == pytest.approx(_circle_correlation(3 * l, l), abs=0.015)


def test_random_field_is_deterministic_in_the_seed():
    p = _field_params(0.05)
    a, b, c, d = (np.asarray(REGISTRY["random_friction"].table({**p, "seed": jnp.asarray(s)}))
                  for s in (5.0, 5.0, 6.0, 5.9))
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a - c)) > FIELD_AMPLITUDE
    np.testing.assert_array_equal(a, d)  # the whole part picks the realisation: a campaign sweeps it as a range


# ------------------------------------------------------------ random friction: the plant applies it

RF_VELOCITY = 0.05  # rad/s: g(v) = Fc + (Fs - Fc) exp(-3.3), sliding; 0.2 rad of raceway in 4 s
RF = {"amplitude": 0.2, "correlation_length": 0.05, "seed": 7}


def test_random_friction_scales_the_stribeck_level_at_the_bearing_angle(drive):
    """In steady sliding the LuGre friction less its viscous term is g(v) (1 + f(theta)): the trace's friction
    over g (written here with the configuration's values) against 1 + the table interpolated with numpy."""
    params = _with(drive, "random_friction", RF)
    trace = _run(drive, params, RF_VELOCITY)
    fr = params["friction"]
    fc, fs, fv, vs, delta = (float(fr[k]) for k in ("coulomb", "stiction", "viscous", "stribeck_velocity",
                                                     "stribeck_exponent"))
    v = trace.velocity[STEADY]
    g = fc + (fs - fc) * np.exp(-np.abs(v / vs) ** delta)
    table = np.asarray(REGISTRY["random_friction"].table(params.effects["random_friction"]))
    grid = 2 * math.pi * np.arange(table.size + 1) / table.size
    theta = (trace.theta_ref - trace.bearing_error)[STEADY]  # bearing_error = theta_ref - true bearing angle
    f = np.interp(np.mod(theta, 2 * math.pi), grid, np.append(table, table[0]))
    assert np.ptp(f) > 0.1  # the window crosses a real variation of the level
    np.testing.assert_allclose((trace.friction[STEADY] - fv * v) / g, 1.0 + f, rtol=0, atol=1e-3)
