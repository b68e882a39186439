"""Replaying measured motion through the model: the torque and kinematic channels.

A run's columns allow up to three views of the model (the tracking view lives in
`jaxsim.diagnosis.tracking`):

torque (N m at the motor shaft; N on a linear axis) -- needs `tau_motor`.
    The measured motion in, the motor torque it takes out (inverse dynamics), the
    LuGre bristle state integrated along the measured bearing velocity (seed 6.4)
    with the exact bristle update of `jaxsim.friction.BristleStep`, the friction
    levels passed through every effect's `friction_levels` hook and the effects'
    `force` hooks added. With a motor encoder the motor + Harmonic Drive body E1
    moves as the encoder says and the mesh carries the rest:
        tau = [J_E1 th_E1'' + d_E1 th_E1' - f_E1 + (T_f + J_E2 a - f_GC) / N2] / N1
    without one (or without a transmission) the drive is rigid:
        tau = (r'Mr a + r'Dr v + T_f - r.f) / N
    (1 DOF linear EMPS: M q'' + friction, the published IDIM model).

kinematic (rad at the bearing; m) -- needs `theta_motor`, `tau_motor` and a transmission.
    Motor angle against bearing angle: theta_motor / N - theta, predicted from the
    compliance carrying the measured torque,
        k_HD d = n1 tau - J_E1 th_E1'' - d_E1 th_E1' + f_E1      (mesh twist d, HD output)
        T_f    = N2 k_HD d + f_GC - J_E2 a                        (torque through the bearing)
        pred   = T_f / k_S + d / N2 - e(theta)
    with the support twist T_f/k_S (quasi-static: the support mode is far above the
    band), the effects' forces (a force that depends on the twist is solved by fixed-point
    iteration), an effect's mesh law where it has one (`Effect.replay_mesh`: backlash's
    dead zone) and the band-encoder error hooks. The zero of the motor encoder against
    the band encoder is unknown, so a constant per run is removed. Backlash and encoder
    errors show only here.

Every effect enters through `jaxsim.effects.Active`: an effect defined outside the
package is replayed by the same code.

Residuals are measured minus predicted, decimated (`jaxsim.diagnosis.signals`).
"""

from __future__ import annotations

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxsim.effects import Active, EffectContext, MeshReplay, prepared
from jaxsim.friction import BristleStep, phi, stribeck_level
from jaxsim.mechanics import build_mechanics

from .plan import CHANNELS, plan_channels, prepared_columns  # noqa: F401  (CHANNELS re-exported)
from .signals import EDGE_S, Prepared, decimate, derivative, edge_samples, lowpass, noise_floor

KINEMATIC_ITERATIONS = 8  # fixed-point iterations for twist-dependent forces


def channel_unit(channel: str, axis: str) -> str:
    if channel == "torque":
        return "N" if axis == "linear" else "N m"
    return "m" if axis == "linear" else "rad"




def torque_sample_lead(params, period) -> jnp.ndarray:
    """s: how far the tick-start samples of a sensed motor torque lag the torque the motion follows (the
    band-limited torque about a sample is tau_k + lead tau').

    The plant's torque relaxes towards each held command with the current loop's time constant Tc
    (physics.md 3; `jaxsim.plant`), and the sensor reads it at the tick's start (the measurement
    format's "current x torque constant"; the configuration's `torque_signal = "sensed"`). Over a tick
    of period T the mean torque, which moves the drive, is tau_k + w (tau_k+1 - tau_k) with
        w = (1 - phi(x)) / (1 - exp(-x)),   x = T / Tc,   phi(x) = (1 - exp(-x)) / x,
    so the lead is (w - 1/2) T: 0 for a slow loop, T/2 for an instantaneous one, 0.157 ms at the
    stands' T = 1 ms, Tc = 0.5 ms. Left out, the difference (0.157 ms x the viscous torque's rise during
    an acceleration) was fitted as part of the load inertia (with the run-end fault in `predict_channels`,
    0.6 % low on noise-free demo runs: 323.1 against 325 kg m^2; 324.78 with both fixed). A configuration
    whose runs give the torque at the sample instants (`torque_signal = "instantaneous"`, EMPS) gets
    no lead."""
    tc = params["motor"]["torque_time_constant"]
    x = period / jnp.maximum(tc, 1e-12 * period)
    w = (1.0 - phi(x)) / (-jnp.expm1(-x))
    return (w - 0.5) * period


def _sample_terms(active: Active, params, mech, has_transmission, ctx, t_lin, k_mesh, e1, mesh_laws):
    """Per sample: friction levels, effect force vector, encoder error, mesh torque carried.

    The forces of the effects in `mesh_laws` are left out here (their twist comes from their own
    mesh replay, `Effect.replay_mesh`); a twist-dependent force of any other effect is solved by
    fixed-point iteration."""
    zero_f = jnp.zeros(mech.M.shape[0], dtype=t_lin.dtype)
    others = active.without(mesh_laws)

    def forces(ctx):
        return others.force(ctx, params, mech, zero_f)

    # The effects' kinematic offsets of the HD spring's twist (Effect.mesh_offset): the spring carries
    # k (geometric twist + offset); Active.force puts -k offset along the mesh into f, so t_mesh below is
    # k x the geometric twist, and the contexts carry the spring-side twist.
    offset = active.mesh_offset(ctx) if has_transmission else 0.0
    if has_transmission:
        twist = t_lin / k_mesh
        f = forces(ctx._replace(mesh_twist=twist))
        for _ in range(KINEMATIC_ITERATIONS if others else 0):
            twist = (t_lin + f[e1]) / k_mesh + offset
            f = forces(ctx._replace(mesh_twist=twist))
        t_mesh = t_lin + f[e1]
        ctx = ctx._replace(mesh_twist=t_mesh / k_mesh + offset)
    else:
        t_mesh = jnp.zeros_like(t_lin)
        f = forces(ctx)
    levels = active.friction_levels(ctx, params["friction"])
    e = active.encoder_error(ctx, jnp.zeros_like(t_lin))
    return levels, f, e, t_mesh, jnp.zeros_like(t_lin) + offset


def _support_replay(params, friction, h, start, dtype):
    """Support twist theta_BF driven by the bearing friction of the model (physics.md 3):
        J_BF th'' + d_S th' + k_S th = T_f
    trapezoidal (2nd order, unconditionally stable), quasi-static at a run's start.
    Returns (theta_BF, theta_BF'') at the samples."""
    sp = params["support"]
    jb, ds, ks = sp["inertia"], sp["damping"], sp["stiffness"]

    def step(x, inp):
        tf0, tf1, hk, st = inp
        th, om = x
        th = jnp.where(st > 0, tf0 / ks, th)
        om = jnp.where(st > 0, 0.0, om)
        acc0 = (tf0 - ks * th - ds * om) / jb
        # (th1, om1): th1 = th + h/2 (om + om1), jb (om1 - om) = h/2 (tf0 + tf1 - ks (th + th1) - ds (om + om1))
        a11 = jb + 0.5 * hk * ds + 0.25 * hk * hk * ks
        rhs = jb * om + 0.5 * hk * (tf0 + tf1 - 2 * ks * th - ds * om) - 0.25 * hk * hk * ks * om
        om1 = rhs / a11
        th1 = th + 0.5 * hk * (om + om1)
        return (th1, om1), (th, acc0)

    tf_next = jnp.concatenate([friction[1:], friction[-1:]])
    start_next = jnp.concatenate([start[1:], jnp.ones((1,), dtype)])
    tf_next = jnp.where(start_next > 0, friction, tf_next)  # no coupling across runs
    x0 = (jnp.zeros((), dtype), jnp.zeros((), dtype))
    _, (th, acc) = jax.lax.scan(step, x0, (friction, tf_next, h, start))
    return th, acc


@partial(jax.jit, static_argnames=("model", "has_motor", "lengths"))
def predict_channels(model, params: dict, data: dict, has_motor: bool, lengths: tuple[int, ...]):
    """Full-rate predictions (torque at the motor, kinematic theta_motor/N - theta) of the runs, concatenated.

    `data` (`Replay.data`): "runs", each run's samples padded to the longest (`_predict_runs`'s inputs
    with a leading run axis), and "sensed_torque"; `lengths` (`Replay.lengths`): each run's samples.
    The runs are replayed side by side (vmap), not one after another: the replay's scans are sequential,
    and their forward-mode Jacobians cost per step more than per run (figures: docs/diagnosis.md,
    "Speed")."""
    sensed = data["sensed_torque"]
    out = jax.vmap(lambda run: _predict_runs(model, params, {**run, "sensed_torque": sensed}, has_motor))(data["runs"])
    return tuple(jnp.concatenate([o[i, :n] for i, n in enumerate(lengths)]) for o in out)


def _predict_runs(model, params: dict, data: dict, has_motor: bool):
    """`predict_channels` for concatenated runs (one run, in `predict_channels`).

    `data`: t, theta (raw), v, a, tau, dtau (the low-passed torque's derivative),
    sensed_torque (1.0: the configuration's torque_signal is "sensed", `torque_sample_lead`),
    theta_motor (raw), vm, am (motor shaft), h (step to the next sample, s), start (1.0 at the first
    sample of a run; the padding after a run is marked as starts too, so that nothing couples across it),
    start_index and start_window (each run's first sample and first EDGE_S), contact_index and
    contact_sign (the mesh's first contact)."""
    st = model.structure
    mech = build_mechanics(st, params)
    dtype = mech.M.dtype
    gc = st.index("GC")
    theta, v, a = data["theta"], data["v"], data["a"]
    # The torque the motion follows, from the tick-start samples (torque_sample_lead).
    lead = torque_sample_lead(params, model.dt) * data["sensed_torque"] * data["dtau"]
    tau = data["tau"] + lead
    params = prepared(model, params)
    active = Active(model, params)
    # Effects with a mesh law of their own replay the twist along the measured angles (motor encoder needed).
    mesh_laws = active.with_hook("replay_mesh") if st.has_transmission and has_motor else ()
    if st.has_transmission:
        e1 = st.index("E1")
        n1 = params["transmission"]["hd_ratio"]
        n2 = mech.n2
        k_mesh = mech.stiffness_mesh
        j_e1, d_e1 = mech.M[e1, e1], mech.D[e1, e1]
        if has_motor:
            acc_e1, vel_e1 = data["am"] / n1, data["vm"] / n1
        else:
            acc_e1, vel_e1 = n2 * a, n2 * v
        t_lin = n1 * tau - j_e1 * acc_e1 - d_e1 * vel_e1
    else:
        e1 = 0
        n1 = jnp.asarray(1.0, dtype)
        n2 = jnp.asarray(1.0, dtype)
        k_mesh = jnp.asarray(1.0, dtype)
        t_lin = jnp.zeros_like(tau)
    theta_motor = data["theta_motor"] if has_motor else mech.ratio * theta
    v_motor = data["vm"] if has_motor else mech.ratio * v
    ctx = EffectContext(t=data["t"], theta=theta, v=v, theta_gear=theta, theta_motor=theta_motor, v_motor=v_motor,
                        mesh_twist=jnp.zeros_like(theta), tau_motor=tau)
    levels, f, e, t_mesh, offset = jax.vmap(
        lambda c, tl: _sample_terms(active, params, mech, st.has_transmission, c, tl, k_mesh, e1, mesh_laws))(ctx, t_lin)

    # LuGre bristles along the measured velocity (exact update, rate frozen at the mean velocity of a step).
    # Torque through the bearing from the measured torque: at a run's start the bristles are set to
    # carry it (clipped to the sliding level), whatever the motion (a run may start at rest, stuck).
    f_e1 = f[:, e1] if st.has_transmission else jnp.zeros_like(tau)
    f_gc = f[:, gc]
    j_e2 = mech.M[gc, gc]
    j_eff = mech.r @ mech.M @ mech.r
    d_eff = mech.r @ mech.D @ mech.r
    rf = f @ mech.r
    if st.has_transmission:
        t_bearing = n2 * (t_lin + f_e1) + f_gc - j_e2 * a
    else:
        t_bearing = mech.ratio * tau - j_eff * a - d_eff * v + rf

    def start_z(lv, vel, tb):
        g = stribeck_level(lv, vel)
        return jnp.clip(tb - lv["viscous"] * vel, -g, g) / lv["bristle_stiffness"]

    # The step after a run's last sample stays in the run: the next run's first velocity there gave the
    # last sample a wrong friction (1962 for 2540 N m on a fast demo run), which the decimation's
    # zero-phase filter rang back over the analysed samples (0.2 N m at the motor, load-inertia shaped).
    start_next = jnp.concatenate([data["start"][1:], jnp.ones((1,), dtype)])
    v_next = jnp.where(start_next > 0, v, jnp.concatenate([v[1:], v[-1:]]))

    def step(z, x):
        lv, v0, v1, h, start, tb = x
        z = jnp.where(start > 0, start_z(lv, v0, tb), z)
        vstar = 0.5 * (v0 + v1)
        bs = BristleStep(lv, z, vstar, h)
        return bs.next_z(vstar), bs.mean_torque(vstar)

    # The bristles' start state from the median torque through the bearing over each run's first
    # EDGE_S (samples the residuals drop anyway): the filtered derivatives are not data at the ends.
    tb_start = jnp.median(t_bearing[data["start_window"]], axis=1)
    t_bearing = t_bearing.at[data["start_index"]].set(tb_start)
    z0 = jnp.zeros((), dtype)
    _, t_step = jax.lax.scan(step, z0, (levels, v, v_next, data["h"], data["start"], t_bearing))
    prev = jnp.concatenate([t_step[:1], t_step[:-1]])
    prev = jnp.where(data["start"] > 0, t_step, prev)
    friction = 0.5 * (prev + t_step)  # at the samples: mean of the steps before and after

    # The support turns under the friction (band encoder: inner vs outer ring): the gear wheel's
    # absolute acceleration is the measured relative one plus the support's.
    if st.has_support:
        theta_bf, acc_bf = _support_replay(params, friction, data["h"], data["start"], dtype)
    else:
        theta_bf = acc_bf = jnp.zeros_like(a)
    a_gc = a + acc_bf
    if st.has_transmission and has_motor:
        tau_pred = (j_e1 * acc_e1 + d_e1 * vel_e1 - f_e1 + (friction + j_e2 * a_gc - f_gc) / n2) / n1
    else:
        tau_pred = (j_eff * a_gc + d_eff * v + friction - rf) / mech.ratio
    tau_pred = tau_pred - lead  # what the sensor reads at the samples
    if st.has_transmission:
        twist = None
        if mesh_laws:
            # Twist from the measured angles (up to the encoders' relative zero, which cancels).
            d_meas = theta_motor / n1 - n2 * (theta - e + theta_bf)
            # The mesh law acts on the spring side: the spring's torque and twist (mesh offsets added back),
            # its twist turned geometric again after.
            mesh = MeshReplay(t_mesh + k_mesh * offset, d_meas + offset, data["start"], data["start_index"],
                              data["contact_index"], data["contact_sign"], k_mesh)
            twist = active.replay_mesh(mech, mesh) - offset
        if twist is None:
            twist = t_mesh / k_mesh
        kin_pred = theta_bf + twist / n2 - e
    else:
        kin_pred = jnp.zeros_like(a)
    return tau_pred, kin_pred


class Replay:
    """Runs prepared for replay through one model structure (full rate: replayed side by side, the predictions
    and residuals concatenated run after run).

    `runs`: channel -> indices of the runs it is formed from (`jaxsim.diagnosis.plan`; default: what
    the runs' columns allow). A run without `tau_motor` is replayed with zero torque (its predictions
    are not compared with anything); the motor side is the motor encoder's only when every run has one."""

    def __init__(self, model, preps: list[Prepared], params: dict, runs: dict[str, list[int]] | None = None,
                 torque_signal: str = "sensed"):
        self.model = model
        self.preps = preps
        if runs is None:
            runs = plan_channels([prepared_columns(p) for p in preps], [p.name for p in preps], "",
                                 model.structure.has_transmission).runs
        self.runs = {ch: list(runs[ch]) for ch in ("torque", "kinematic") if runs.get(ch)}
        self.has_motor = all(p.theta_motor is not None for p in preps)
        self.has_torque = "torque" in self.runs
        self.has_kinematic = "kinematic" in self.runs and self.has_motor and model.structure.has_transmission
        if not self.has_kinematic:
            self.runs.pop("kinematic", None)
        self.bounds = np.cumsum([0] + [p.n for p in preps])

        longest = max(p.n for p in preps)

        def pad(get):  # (runs, longest): each run's samples, its last repeated after its end
            return jnp.asarray(np.stack([np.pad(np.asarray(get(p), dtype=float), (0, longest - p.n), mode="edge")
                                         for p in preps]))

        window = self._window(preps)
        start = np.ones((len(preps), longest))
        for i, p in enumerate(preps):
            start[i, 1:p.n] = 0.0
        runs_data = {
            "t": pad(lambda p: p.t), "theta": pad(lambda p: p.theta), "v": pad(lambda p: p.v),
            "a": pad(lambda p: p.a),
            "tau": pad(lambda p: p.tau if p.tau is not None else np.zeros(p.n)),
            "dtau": pad(lambda p: derivative(lowpass(p.tau, p.dt, p.cutoff_hz), p.dt) if p.tau is not None
                        else np.zeros(p.n)),
            "theta_motor": pad(lambda p: p.theta_motor if self.has_motor else np.zeros(p.n)),
            "vm": pad(lambda p: p.vm if self.has_motor else np.zeros(p.n)),
            "am": pad(lambda p: p.am if self.has_motor else np.zeros(p.n)),
            "h": pad(lambda p: np.full(p.n, p.dt)),
            "start": jnp.asarray(start),
            "start_index": jnp.zeros((len(preps), 1), dtype=int),
            "start_window": jnp.asarray(np.broadcast_to(np.arange(window), (len(preps), 1, window))),
        }
        idx, sign = self.first_contact(model, params, preps, self.bounds) if self.has_kinematic else (self.bounds[:-1], None)
        runs_data["contact_index"] = jnp.asarray((np.asarray(idx) - self.bounds[:-1])[:, None])
        runs_data["contact_sign"] = jnp.asarray((np.ones(len(preps)) if sign is None else np.asarray(sign))[:, None])
        self.data = {"runs": runs_data, "sensed_torque": jnp.asarray(1.0 if torque_signal == "sensed" else 0.0)}
        self.lengths = tuple(int(p.n) for p in preps)
        self.keep = []
        for p in preps:
            m = len(decimate(np.zeros(p.n), p.q))
            edge = edge_samples(p.dt, p.q)
            self.keep.append(slice(edge, max(edge + 1, m - edge)))

    @staticmethod
    def first_contact(model, params, preps, bounds, hold: int = 10, level: float = 5.0):
        """Per run, the first sample where the mesh carries torque (|m| above `level` x its noise for
        `hold` samples, m = N1 tau - J_E1 th_E1'' - d_E1 th_E1' with the configuration's motor side)
        and its sign: the flank a pinion resting somewhere in a backlash gap first meets. Noise from
        the median sample-to-sample change (white: median |dm| = 0.954 sigma)."""
        mech = build_mechanics(model.structure, params)
        e1 = model.structure.index("E1")
        n1 = float(params["transmission"]["hd_ratio"])
        j_e1, d_e1 = float(mech.M[e1, e1]), float(mech.D[e1, e1])
        idx, sign = [], []
        for b, pr in zip(bounds[:-1], preps, strict=True):
            if pr.tau is None:  # no torque: no kinematic channel for this run, any start will do
                idx.append(int(b))
                sign.append(1.0)
                continue
            m = n1 * pr.tau - j_e1 * pr.am / n1 - d_e1 * pr.vm / n1
            sigma = np.median(np.abs(np.diff(m))) / 0.954 if m.size > 1 else 0.0
            above = np.abs(m) > level * max(sigma, 1e-300)
            run = np.convolve(above.astype(float), np.ones(hold), "valid") >= hold if m.size >= hold else above
            k = int(np.argmax(run)) if run.any() else 0
            idx.append(int(b) + k)
            sign.append(1.0 if m[k] >= 0 else -1.0)
        return np.array(idx), np.array(sign)

    @staticmethod
    def _window(preps) -> int:
        """Samples at a run's start that set the replay's initial state (EDGE_S, at most the shortest run)."""
        return int(max(1, min(min(p.n for p in preps), round(EDGE_S / min(p.dt for p in preps)))))

    # -- channel bookkeeping -------------------------------------------------------------------
    def channels(self) -> list[str]:
        return [ch for ch in ("torque", "kinematic") if ch in self.runs]

    def preps_of(self, channel: str) -> list[Prepared]:
        """The runs a channel is formed from."""
        return [self.preps[i] for i in self.runs[channel]]

    def ratio(self, params) -> float:
        return float(build_mechanics(self.model.structure, params).ratio)

    def measured_full(self, channel: str, params) -> list[np.ndarray]:
        if channel == "torque":
            return [p.tau if p.tau is not None else np.zeros(p.n) for p in self.preps]
        n = self.ratio(params)
        return [p.theta_motor / n - p.theta for p in self.preps]

    def reduce(self, x: np.ndarray, channel: str, axis: int = 0) -> list[np.ndarray]:
        """Full-rate concatenated samples (along `axis`; other axes allowed) -> per run of the channel
        decimated, trimmed; for the kinematic channel the per-run mean (encoder zero) removed."""
        out = []
        x = np.asarray(x)

        def along(sl):  # an index taking `sl` along `axis`
            return (slice(None),) * (axis % x.ndim) + (sl,)

        for i in self.runs[channel]:
            p = self.preps[i]
            seg = x[along(slice(self.bounds[i], self.bounds[i + 1]))]
            d = decimate(seg, p.q, axis=axis)[along(self.keep[i])]
            if channel == "kinematic":
                d = d - d.mean(axis=axis, keepdims=True)
            out.append(d)
        return out

    def decimated_time(self) -> list[np.ndarray]:
        return [p.t[:: p.q][: len(decimate(np.zeros(p.n), p.q))][self.keep[i]] for i, p in enumerate(self.preps)]

    def decimated(self, name: str) -> list[np.ndarray]:
        """A prepared signal (theta_f, v, a) on the residuals' samples (decimated, trimmed)."""
        return [decimate(getattr(p, name), p.q)[self.keep[i]] for i, p in enumerate(self.preps)]

    def predict_full(self, params) -> dict[str, np.ndarray]:
        tau_pred, kin_pred = predict_channels(self.model, params, self.data, self.has_motor, self.lengths)
        return {"torque": np.asarray(tau_pred), "kinematic": np.asarray(kin_pred)}

    def residuals(self, params) -> dict[str, dict]:
        """Per channel: {'residual': [per run], 'measured': [per run]} (decimated, trimmed; the
        channel's runs)."""
        if not self.runs:
            return {}
        pred = self.predict_full(params)
        out = {}
        for ch in self.channels():
            meas = np.concatenate(self.measured_full(ch, params))
            out[ch] = {"measured": self.reduce(meas, ch), "residual": self.reduce(meas - pred[ch], ch)}
        return out


@dataclasses.dataclass
class ChannelStats:
    unit: str
    rms: float
    relative_error: float
    noise_floor: float

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def channel_stats(channel: str, axis: str, residual: list[np.ndarray], measured: list[np.ndarray],
                  dts: list[float]) -> ChannelStats:
    r = np.concatenate(residual)
    m = np.concatenate(measured)
    floors = [noise_floor(ri, dt) for ri, dt in zip(residual, dts, strict=True)]
    weights = np.array([len(ri) for ri in residual], dtype=float)
    floor = float(np.sqrt(np.sum(weights * np.square(floors)) / weights.sum()))
    rms = float(np.sqrt(np.mean(r**2)))
    rel = float(np.linalg.norm(r) / np.linalg.norm(m)) if np.any(m) else float("nan")
    return ChannelStats(channel_unit(channel, axis), rms, rel, floor)
