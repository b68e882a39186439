"""Stribeck curve of the test stand, simulated and identified back (seed 6.3.1, Fig. 117, Table 23).

Constant-velocity closed-loop runs in both directions (the 'constant' profile);
the steady-state friction is the mean bearing-referred measured motor torque
N tau_motor over the settled part of each run, as on the real stand; eq. 79 is
fitted by least squares (jaxsim.identify.fit_stribeck) and compared with the
parameters the plant was given, Table 23's (Fv = 7.7e4 N m s/rad as identified
there, not Table 24's lowered value). The motor's own viscous loss d_M N^2 =
111 N m s/rad is part of the measured torque, as it was on the stand (0.14 % of Fv).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import Result, Row

NAME = "stribeck"
TITLE = "Stribeck curve identified from simulated constant-velocity runs"
SEED = "seed 6.3.1, Fig. 117, Table 23"

TABLE_23 = {"coulomb": 230.0, "stiction": 660.0, "viscous": 7.7e4, "stribeck_velocity": 0.015, "stribeck_exponent": 1.0}
UNITS = {"coulomb": "N m", "stiction": "N m", "viscous": "N m s/rad", "stribeck_velocity": "rad/s", "stribeck_exponent": "1"}
TOLERANCE = 0.02  # the 2 %


def measure_curve(velocities, duration=8.0, settle=4.0, seed=0):
    """Mean bearing-referred motor torque of constant-velocity runs, N m (one per velocity)."""
    import jax
    import jax.numpy as jnp

    from jaxsim.config import load_config
    from jaxsim.model import make_model
    from jaxsim.profiles import profile_params
    from jaxsim.simulate import simulate

    model, params = make_model(load_config("test_stand"))
    params = {**params, "friction": {**params["friction"], "viscous": jnp.asarray(TABLE_23["viscous"])}}
    n = int(round(duration / model.dt))
    start = int(round(settle / model.dt))

    def one(v, key):
        tr = simulate(model, params, "constant", profile_params("constant", velocity=v, ramp=1.0), key, n)
        return jnp.mean(tr.tau_measured[start:] * tr.ratio[0]), jnp.max(jnp.abs(tr.tau_command))

    keys = jax.random.split(jax.random.PRNGKey(seed), len(velocities))
    torque, peak = jax.jit(jax.vmap(one))(jnp.asarray(velocities), keys)
    return np.asarray(torque), float(np.max(peak)), float(params["motor"]["torque_max"])


def run(out_dir: Path, quick: bool = False) -> Result:
    from jaxsim.identify import fit_stribeck, stribeck_curve

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    n_per_side = 8 if quick else 14
    speeds = np.geomspace(1e-3, 0.05, n_per_side)  # rad/s; 0.05 keeps the motor below torque_max
    velocities = np.concatenate([-speeds[::-1], speeds])
    torque, peak, limit = measure_curve(velocities, duration=12.0 if quick else 24.0, settle=4.0)
    fit = fit_stribeck(velocities, torque)
    rel = fit.relative_errors(TABLE_23)
    rows = [Row(f"{k} (fit +- {fit.std[k]:.2g})", fit.params[k], TABLE_23[k], UNITS[k], "within 2 %",
                abs(rel[k]) <= TOLERANCE) for k in TABLE_23]
    rows.append(Row("rms fit residual", fit.rms_residual, "–", "N m", "–", None))
    rows.append(Row("peak |motor torque| / limit", peak / limit, "–", "1", "< 1 (no saturation)", peak < limit))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    vv = np.linspace(-0.05, 0.05, 2001)
    fv = fit.params["viscous"]
    for ax, minus_viscous in zip(axes, (False, True), strict=True):
        shift = (lambda v: fv * v) if minus_viscous else (lambda v: 0.0 * v)
        ax.plot(velocities, torque - shift(velocities), "o", label="simulated runs (mean N tau_motor)")
        ax.plot(vv, stribeck_curve(vv, **fit.params) - shift(vv), "-", label="least-squares fit of eq. 79")
        ax.plot(vv, stribeck_curve(vv, **TABLE_23) - shift(vv), "--", label="seed Table 23")
        ax.set_xlabel("bearing velocity [rad/s]")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("friction torque at the bearing [N m]")
    axes[1].set_ylabel("friction torque - Fv v [N m]")
    axes[0].set_title("Stribeck curve of the test stand (cf. seed Fig. 117)")
    axes[1].set_title("without the viscous part: the Stribeck dip Fs -> Fc")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    path = out_dir / "stribeck.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Result(NAME, TITLE, SEED, rows, [path],
                  notes=f"{len(velocities)} constant-velocity runs, {speeds[0]:g}..{speeds[-1]:g} rad/s each way.")
