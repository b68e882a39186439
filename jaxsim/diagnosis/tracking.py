"""The tracking channel: closed-loop replay of a run's reference through `jaxsim.simulate`.

The measured `theta_ref` becomes a reference profile (a cubic Hermite table, so the
controller's feed-forward gets a continuous velocity and acceleration by autodiff as
for the analytic profiles), the closed loop runs from rest on the reference without
sensor noise, and its tracking error theta_ref - band-encoder reading is compared
with the measured theta_ref - theta. Unit: rad (m on a linear axis).

`TrackingReplay` holds the tracking channel of a set of runs (those with `theta_ref`): its
residuals, and for fitting the Jacobian of the prediction in a layout's parameters. The loop
is replayed for several parameter sets at once (`replay_tracking_batch`: vmapped, 8 sets in
about the time of one on AVX-512, 32 in twice that), so a Jacobian costs one or two replays.
The Jacobian is by forward differences, not autodiff: forward mode through the closed loop
compiles for half a minute to a minute (the torque replay's for seconds), and the encoder
quantisation makes the loop's reading piecewise constant in the parameters (its derivative
zero). The differences are taken on the loop without quantisation (the quantiser passed
straight through), each parameter stepped so that the prediction moves by about 1e-3 of the
measured tracking error (a first probe sets the step, kept for later Jacobians); the
residuals themselves are the quantised loop's, as `compare` reports them. A batch of
replays costs about 0.4 s per 25 s of data on this project's CPUs, so a tracking-only
diagnosis (runs without `tau_motor`) takes a few minutes where a torque-channel one takes
under one.

Where the pinion rests in a backlash gap at a run's start is not measured: the closed loop would start
it where the parameters say (`backlash.initial_contact`, 0 = centred: the value a fit leaves, since the
effect fits its width only), and a run that in fact starts on a flank (after a move) crosses a different
part of the gap in the replay than on the stand: a start transient the replay gets wrong, which the
closed loop carries on (on the backlash demo, at the true parameters with initial_contact 0 the
tracking residual is 1.8e-7 rad rms, 9x its floor of 2e-8 rad; at the true -1 it is 2.0e-8). So, like
the kinematic channel's mesh law (`MeshReplay.contact_sign`), each run's replay starts the pinion where
the data put it (`TrackingReplay.initial_contacts`): at the run's first contact (`Replay.first_contact`,
from the measured motor torque) the pinion is on the flank that torque pushes to, and before it the
mesh carries nothing, so the start twist is that flank's, minus the twist the measured angles show from
the start to the contact (theta_motor / N1 - N2 theta), plus the mesh's compliance at the contact;
runs without `tau_motor` or `theta_motor` keep the parameters' value.

The table profile is registered in `jaxsim.profiles.PROFILES` under the name
`measured-reference` when this module is imported (`derot simulate` does not offer
it: it needs a run's samples).
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxsim.mechanics import build_mechanics
from jaxsim.params import as_params
from jaxsim.profiles import PROFILES
from jaxsim.simulate import ClosedLoop, initial_carry, run_ticks

from .channels import Replay
from .signals import decimate

PROFILE = "measured-reference"
CHUNK_TICKS = 5000  # controller ticks per jitted call (one compilation for any run length)
FD_TARGET = 1e-3  # a difference step moves the prediction by this fraction of the measured tracking error (rms)
FD_PROBE = 1e-4  # first step, relative to max(1, |x|) in the layout's scaled coordinates
BATCH_WIDTHS = (8, 32)  # parameter sets per batched replay (padded up: one compilation per width)


def _table(p, t):
    """Cubic Hermite interpolation of theta at slopes, uniform knots p['dt'] apart from t = 0."""
    theta, slope, dt = p["theta"], p["slope"], p["dt"]
    n = theta.shape[-1]
    x = t / dt
    i = jnp.clip(jnp.floor(x), 0, n - 2)
    s = x - i
    i = i.astype(jnp.int32)
    y0, y1 = theta[i], theta[i + 1]
    m0, m1 = slope[i] * dt, slope[i + 1] * dt
    s2, s3 = s * s, s * s * s
    return (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * m1


PROFILES.setdefault(PROFILE, (_table, {}))


def _padded(x: np.ndarray, n: int) -> np.ndarray:
    return np.concatenate([x, np.full(n - len(x), x[-1])])


def table_length(n_samples: int) -> int:
    """Knots of a reference table for n samples: padded to a power of two (few compilations)."""
    return 1 << int(np.ceil(np.log2(n_samples + 2)))


def reference_profile(t: np.ndarray, theta_ref: np.ndarray, length: int | None = None) -> dict:
    """Profile parameters of the table, padded to `length` knots (default `table_length`; a longer
    table holds the last value: the same profile over the run, and one compilation for runs of
    different lengths)."""
    dt = float(np.median(np.diff(t)))
    slope = np.gradient(theta_ref, dt)
    n = max(table_length(len(theta_ref)), length or 0)
    slope_p = np.concatenate([slope, np.zeros(n - len(slope))])
    return {"theta": jnp.asarray(_padded(theta_ref, n)), "slope": jnp.asarray(slope_p), "dt": jnp.asarray(dt)}


def replay_tracking(model, params: dict, t: np.ndarray, theta_ref: np.ndarray) -> np.ndarray:
    """Predicted tracking error theta_ref - reading at the samples t (uniform), rad."""
    t0 = t - t[0]
    profile_p = reference_profile(t0, theta_ref)
    n_ticks = int(np.ceil(t0[-1] / model.dt)) + 1
    carry = initial_carry(model, params, PROFILE, profile_p)
    key = jax.random.PRNGKey(0)
    errors = []
    done = 0
    while done < n_ticks:
        carry, trace = run_ticks(model, params, PROFILE, profile_p, key, carry, done, CHUNK_TICKS, True)
        errors.append(np.asarray(trace.encoder_error))
        done += CHUNK_TICKS
    e = np.concatenate(errors)[:n_ticks]
    return np.interp(t0, np.arange(n_ticks) * model.dt, e)


def unquantised(params):
    """`params` with the encoders' quantisation off (encoder_resolution, motor_encoder_counts 0)."""
    params = as_params(params)
    sensors = dict(params["sensors"])
    for key in ("encoder_resolution", "motor_encoder_counts"):
        if key in sensors:
            sensors[key] = np.zeros_like(np.asarray(sensors[key]))
    return params.replace(sensors=sensors)


@partial(jax.jit, static_argnames=("model",))
def _initial_batch(model, params_b, profile_p):
    return jax.vmap(lambda p: ClosedLoop(model, p, PROFILE, profile_p).initial())(params_b)


@partial(jax.jit, static_argnames=("model", "n_ticks"))
def _chunk_batch(model, params_b, profile_p, carry_b, first_tick, n_ticks: int):
    key = jax.random.PRNGKey(0)

    def one(p, c):
        c, trace = ClosedLoop(model, p, PROFILE, profile_p).run(key, c, first_tick, n_ticks, True)
        return c, trace.encoder_error

    return jax.vmap(one)(params_b, carry_b)


def replay_tracking_batch(model, params_list: list, t: np.ndarray, theta_ref: np.ndarray,
                          length: int | None = None) -> np.ndarray:
    """`replay_tracking` for several parameter trees at once: (len(params_list), len(t)), rad;
    `length`: knots of the reference table (`reference_profile`)."""
    t0 = t - t[0]
    profile_p = reference_profile(t0, theta_ref, length)
    n_ticks = int(np.ceil(t0[-1] / model.dt)) + 1
    grid = np.arange(n_ticks) * model.dt
    out = []
    width = BATCH_WIDTHS[0] if len(params_list) <= BATCH_WIDTHS[0] else BATCH_WIDTHS[-1]
    for i in range(0, len(params_list), width):
        group = [as_params(p) for p in params_list[i:i + width]]
        padded = group + [group[-1]] * (width - len(group))
        batch = jax.tree_util.tree_map(lambda *leaves: jnp.stack([jnp.asarray(x) for x in leaves]), *padded)
        carry = _initial_batch(model, batch, profile_p)
        errors, done = [], 0
        while done < n_ticks:
            carry, e = _chunk_batch(model, batch, profile_p, carry, done, CHUNK_TICKS)
            errors.append(np.asarray(e))
            done += CHUNK_TICKS
        e = np.concatenate(errors, axis=1)[:len(group), :n_ticks]
        out += [np.interp(t0, grid, row) for row in e]
    return np.array(out)


class TrackingReplay:
    """The tracking channel of the runs `indices` of `preps` (decimated and trimmed like the replay's
    channels: `keep` per run, indexed as `preps`)."""

    def __init__(self, model, preps, indices, keep):
        self.model = model
        self.indices = list(indices)
        self.preps = [preps[i] for i in self.indices]
        self.keep = [keep[i] for i in self.indices]
        self.steps: dict = {}  # forward-difference step per (layout entry, component), set by the first probe
        self.replays = 0  # batched closed-loop replays run
        self.length = max(table_length(p.n) for p in self.preps)  # one table size: one compilation
        self._mesh = None  # per run: (flank sign, mesh torque at first contact, twist change to it) or None

    # -- the pinion's start in a backlash gap ---------------------------------------------------
    def _mesh_data(self, params) -> list:
        """Per run: (s, m, dd) -- the flank s the pinion first meets, the mesh torque m there (N m at the
        HD output) and the measured twist change dd from the run's start to that contact (rad at the HD
        output) -- or None where the run has no motor torque or angle (or the model no backlash).
        Set once: it depends on the configuration's motor side and ratios only, which are not fitted."""
        if self._mesh is not None:
            return self._mesh
        st = self.model.structure
        usable = [p.tau is not None and p.theta_motor is not None for p in self.preps]
        if "backlash" not in self.model.effects or not st.has_transmission or not any(usable):
            self._mesh = [None] * len(self.preps)
            return self._mesh
        params = as_params(params)
        mech = build_mechanics(st, params)
        e1 = st.index("E1")
        n1, n2 = float(params["transmission"]["hd_ratio"]), float(mech.n2)
        j_e1, d_e1 = float(mech.M[e1, e1]), float(mech.D[e1, e1])
        out = []
        for p, ok in zip(self.preps, usable, strict=True):
            if not ok:
                out.append(None)
                continue
            idx, sign = Replay.first_contact(self.model, params, [p], np.array([0, p.n]))
            ic = int(idx[0])
            m = n1 * p.tau[ic] - j_e1 * p.am[ic] / n1 - d_e1 * p.vm[ic] / n1
            d_meas = p.theta_motor / n1 - n2 * p.theta
            out.append((float(sign[0]), float(m), float(d_meas[ic] - d_meas[0])))
        self._mesh = out
        return out

    def initial_contacts(self, params) -> list[float | None]:
        """Per run, where in the backlash gap its replay starts the pinion (-1 .. 1, `initial_contact`),
        placed from the data: the twist at the first contact, s half-gap + m / k_mesh, less the measured
        change dd before it; None: the parameters' value (no backlash width, or no data to place it)."""
        mesh = self._mesh_data(params)
        if all(x is None for x in mesh):
            return list(mesh)
        params = as_params(params)
        width = float(params["effects"]["backlash"]["width"])
        if width <= 0:
            return [None] * len(mesh)
        mech = build_mechanics(self.model.structure, params)
        half, k = 0.5 * float(mech.n2) * width, float(mech.stiffness_mesh)
        return [None if x is None else float(np.clip(x[0] + (x[1] / k - x[2]) / half, -1.0, 1.0)) for x in mesh]

    def _placed(self, params_list: list) -> list[list]:
        """[per run][per parameter set]: the parameter sets with the run's initial contact placed."""
        per_set = [self.initial_contacts(p) for p in params_list]
        out = []
        for i in range(len(self.preps)):
            row = []
            for p, contacts in zip(params_list, per_set, strict=True):
                c = contacts[i]
                if c is not None:
                    p = as_params(p)
                    p = p.replace(effects={**p["effects"], "backlash": {**p["effects"]["backlash"],
                                                                        "initial_contact": np.asarray(c)}})
                row.append(p)
            out.append(row)
        return out

    def predicted_many(self, params_list: list, each_run=None) -> list[list[np.ndarray]]:
        """Predicted tracking error theta_ref - reading, full rate: [per parameter set][per run];
        `each_run(i, n)` is called before run i of n (progress). Each run's replay starts the pinion
        where its data put it in a backlash gap (`initial_contacts`)."""
        per_run = []
        placed = self._placed(params_list)
        for i, p in enumerate(self.preps):
            if each_run is not None:
                each_run(i + 1, len(self.preps))
            per_run.append(replay_tracking_batch(self.model, placed[i], p.t, p.theta_ref, self.length))
            self.replays += 1
        return [[e[k] for e in per_run] for k in range(len(params_list))]

    def predicted(self, params, each_run=None) -> list[np.ndarray]:
        return self.predicted_many([params], each_run)[0]

    def measured(self) -> list[np.ndarray]:
        return [p.theta_ref - p.theta for p in self.preps]

    def reduce(self, xs: list[np.ndarray]) -> list[np.ndarray]:
        """Per-run full-rate samples (axis 0; columns allowed) -> decimated, trimmed."""
        return [decimate(x, p.q)[k] for x, p, k in zip(xs, self.preps, self.keep, strict=True)]

    def residuals(self, params, each_run=None) -> dict:
        meas = self.measured()
        pred = self.predicted(params, each_run)
        return {"measured": self.reduce(meas), "residual": self.reduce([m - q for m, q in zip(meas, pred, strict=True)])}

    def evaluate(self, apply, x: np.ndarray, keys: list, jacobian: bool = True):
        """(prediction per run, d prediction / d x per run or None), full rate: the quantised loop's
        prediction at `apply(x)` (the parameter tree) and the Jacobian by forward differences on the
        unquantised loop, in one batch of replays (`keys[j]` names x[j], for the step kept)."""
        if not jacobian:
            return self.predicted(apply(x)), None
        target = FD_TARGET * np.sqrt(np.mean(np.concatenate(self.measured()) ** 2))
        probing = [j for j in range(x.size) if keys[j] not in self.steps]
        steps = np.array([self.steps.get(keys[j], FD_PROBE * max(1.0, abs(float(x[j])))) for j in range(x.size)])

        def shifted(j, h):
            xh = np.array(x, dtype=float)
            xh[j] += h
            return unquantised(apply(xh))

        sets = [apply(x), unquantised(apply(x))] + [shifted(j, steps[j]) for j in range(x.size)]
        pred = self.predicted_many(sets)
        base = pred[1]

        def moved(k):
            return float(np.sqrt(np.mean(np.concatenate([m - b for m, b in zip(pred[k], base, strict=True)]) ** 2)))

        redo = []
        for j in probing:  # scale a probe's step to the target (the response is linear at that size)
            size = moved(2 + j)
            if size > 0 and target > 0 and not 0.1 <= target / size <= 10:
                steps[j] *= target / size
                redo.append(j)
            self.steps[keys[j]] = float(steps[j])
        if redo:
            again = self.predicted_many([shifted(j, steps[j]) for j in redo])
            for j, runs in zip(redo, again, strict=True):
                pred[2 + j] = runs
        jac = [np.column_stack([(pred[2 + j][r] - base[r]) / steps[j] for j in range(x.size)])
               if x.size else np.zeros((p.n, 0)) for r, p in enumerate(self.preps)]
        return pred[0], jac
