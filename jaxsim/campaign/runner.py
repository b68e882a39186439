"""A campaign's chunks of scenarios, each a pure function of (spec, chunk index).

    from jaxsim.campaign import load_spec, run_chunk, resolve_layout
    arrays = run_chunk(resolve_layout(load_spec()), 0)   # the first chunk's metrics

The driver (jaxsim.campaign.driver.run_campaign) runs them through an executor; `InProcess`,
here, runs them in this process, one after another.

Units of work:

- a *block* is `spec.lanes` scenarios simulated together: `jax.vmap` over the lanes, `jax.jit`
  once per shape (the same block shape for the whole campaign; a short last block is padded
  with a stand-in scenario whose results are dropped). The lanes of a block are fixed by
  scenario number (block b holds scenarios b*lanes ... b*lanes + lanes - 1), so every scenario
  runs through the same compiled program beside the same neighbours whatever the chunk
  size: results are identical bit for bit for any chunk size, resumed or not.
- a *chunk* is `chunk_size` scenarios (a multiple of lanes): the unit of checkpointing
  (one file `DIR/chunks/chunk_NNNNN.nc`, written atomically) and of distribution.
  `run_chunk(spec, chunk_index)` is importable and pure, so a Dask worker can run it.

Each scenario tracks its preset field-rotation track from rest for `pre_roll` s (the start
transient), then its statistics restart and run over the `exposure` (jaxsim.simulate.Summary;
no trace is kept, so memory does not grow with the exposure). Metrics: docs/campaigns.md.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from functools import partial

import numpy as np

from .. import ARCSEC
from ..metrics import meets, requirement_ratio
from ..params import merge
from .layout import BODIES, BUDGET_TERMS, METRICS, auto_chunk_size, auto_lanes, chunk_ids, n_chunks
from .scenarios import FLAG_BITS, PROFILE, make_plan, profile_constants, scenario_inputs
from .spec import CampaignSpec
from .tracks import slew_durations

TRACK_STRIDE = 100  # ticks between exact evaluations of the preset-track error (between: cubic Hermite)
SEGMENT_LONGEST = 10_000  # ticks per jitted call at most (progress granularity)
SEGMENT_SHORTEST = 500


# ----------------------------------------------------------------------------- chunk size, segments

def resolve_layout(spec: CampaignSpec, devices=None) -> CampaignSpec:
    """The spec with concrete lanes and chunk_size, where they are 0 (automatic: layout.auto_lanes and
    auto_chunk_size, from n and `devices`, by default the local JAX devices)."""
    if spec.lanes > 0 and spec.chunk_size > 0:
        return spec
    if devices is None:
        import jax

        devices = jax.local_devices()
    devices = list(devices)
    if spec.lanes == 0:
        gpu = any(getattr(d, "platform", "cpu") != "cpu" for d in devices)
        lanes = auto_lanes(spec.n, len(devices), gpu)
        if spec.chunk_size:  # a given chunk size: lanes that divide it
            lanes = math.gcd(lanes, spec.chunk_size)
        spec = dataclasses.replace(spec, lanes=lanes)
    if spec.chunk_size == 0:
        spec = dataclasses.replace(spec, chunk_size=auto_chunk_size(spec.lanes, spec.n, len(devices)))
    return spec


def segments(n_pre: int, n_exp: int) -> list[tuple[int, int, bool]]:
    """(first tick, ticks, restart statistics before) of the jitted calls: pre-roll then exposure.

    One segment length divides both phases when it can (one compilation), at most SEGMENT_LONGEST."""
    g = math.gcd(n_pre, n_exp)
    seg = next((d for d in range(min(g, SEGMENT_LONGEST), SEGMENT_SHORTEST - 1, -1) if g % d == 0),
               min(SEGMENT_LONGEST, n_exp))
    out = []
    for first, length, restart in ((0, n_pre, False), (n_pre, n_exp, True)):
        done = 0
        while done < length:
            k = min(seg, length - done)
            out.append((first + done, k, restart and done == 0))
            done += k
    return out


# ---------------------------------------------------------------------------------------- jitted

def _jitted():
    """The compiled pieces (built on first use, so importing this module does not start JAX)."""
    global _JIT
    if _JIT is not None:
        return _JIT
    import jax
    import jax.numpy as jnp

    from ..simulate import initial_carry, initial_summary, run_ticks
    from ..trajectory import commanded_minus_true_field

    @partial(jax.jit, static_argnames=("model",))
    def start(model, const, varying, pp_const, pp_var):
        def one(v, ppv):
            return initial_carry(model, merge(const, v), PROFILE, {**pp_const, **ppv})
        return jax.vmap(one)(varying, pp_var)

    @partial(jax.jit, static_argnames=("model", "n_ticks", "aligned"))
    def advance(model, const, varying, pp_const, pp_var, keys, carry, first_tick, n_ticks, aligned):
        # aligned: the segment starts on a reference anchor (jaxsim.simulate.ClosedLoop.run), known here
        def one(v, ppv, key, c):
            return run_ticks(model, merge(const, v), PROFILE, {**pp_const, **ppv}, key, c, first_tick, n_ticks,
                             False, aligned=aligned)[0]
        return jax.vmap(one)(varying, pp_var, keys, carry)

    @jax.jit
    def restart(carry):
        # -> (carry with fresh statistics, the pre-roll's last unsettled tick)
        fresh = initial_summary(carry.summary.sum_error.dtype)
        summary = jax.tree_util.tree_map(lambda x, like: jnp.broadcast_to(x, like.shape), fresh, carry.summary)
        return carry._replace(summary=summary), carry.summary.last_unsettled

    @partial(jax.jit, static_argnames=("n_samples",))
    def track(dec, ha, pointing, delay, step, n_samples):
        # The preset-track error over the exposure's ticks without evaluating it at each: exactly, with its rate
        # (forward mode), at knots TRACK_STRIDE ticks apart, a cubic Hermite polynomial p(u) = sum a_k u^k in
        # between. The error changes on the scale of minutes (a hundred seconds at the zenith limit), so over
        # 0.1 s the interpolation error is ~(0.1 s / 100 s)^4 relative. Per interval, the sum of p^2 over its
        # ticks u_j = j / S is a^T G a (G = V^T V, V_jk = u_j^k: constants), and its extremes lie at its first
        # or last tick or where p' = 0 (within half a tick's curvature of the ticks' own).
        S = TRACK_STRIDE
        n_int = -(-n_samples // S)
        m_last = n_samples - (n_int - 1) * S  # ticks of the last interval

        def f(u):
            return jax.vmap(lambda d, h, p, s: commanded_minus_true_field(d, h, u, p, s))(dec, ha, pointing, delay)

        tau = jnp.arange(n_int + 1, dtype=dec.dtype) * (S * step)
        e, de = jax.jvp(f, (tau,), (jnp.ones_like(tau),))  # (lanes, knots): rad, rad/s
        H = S * step
        e0, e1, d0, d1 = e[:, :-1], e[:, 1:], H * de[:, :-1], H * de[:, 1:]
        a = jnp.stack([e0, d0, 3 * (e1 - e0) - 2 * d0 - d1, 2 * (e0 - e1) + d0 + d1], axis=-1)  # (lanes, n_int, 4)
        counts = np.full(n_int, S)
        counts[-1] = m_last

        def gram(m):
            v = (np.arange(m) / S)[:, None] ** np.arange(4)
            return v.T @ v

        G = jnp.asarray(np.stack([gram(S), gram(m_last)]))[(counts != S).astype(int)]  # (n_int, 4, 4)
        s2 = jnp.einsum("lik,ikm,lim->l", a, G, a)
        u_end = jnp.asarray((counts - 1) / S, dec.dtype)  # each interval's last tick
        # p'(u) = a1 + 2 a2 u + 3 a3 u^2 = 0
        qa, qb, qc = 3 * a[..., 3], 2 * a[..., 2], a[..., 1]
        disc = jnp.maximum(qb * qb - 4 * qa * qc, 0.0)
        safe = jnp.where(jnp.abs(qa) > 0, qa, 1.0)
        roots = [(-qb + sgn * jnp.sqrt(disc)) / (2 * safe) for sgn in (1.0, -1.0)]
        roots.append(-qc / jnp.where(jnp.abs(qb) > 0, qb, 1.0))  # p' linear where a3 = 0

        def p(u):
            return a[..., 0] + u * (a[..., 1] + u * (a[..., 2] + u * a[..., 3]))

        cand = [p(jnp.zeros_like(u_end)), p(jnp.broadcast_to(u_end, qa.shape))]
        for r in roots:
            inside = (r > 0) & (r < u_end)
            cand.append(jnp.where(inside, p(jnp.clip(r, 0.0, u_end)), e0))
        hi = jnp.max(jnp.stack([jnp.max(c, axis=1) for c in cand]), axis=0)
        lo = jnp.min(jnp.stack([jnp.min(c, axis=1) for c in cand]), axis=0)
        return jnp.sqrt(s2 / n_samples), hi - lo, jnp.maximum(jnp.abs(hi), jnp.abs(lo))

    _JIT = {"start": start, "advance": advance, "restart": restart, "track": track}
    return _JIT


_JIT = None


# ----------------------------------------------------------------------------------------- chunks

def run_chunk(spec: CampaignSpec, chunk_index: int, progress=None, devices=None) -> dict[str, np.ndarray]:
    """Simulate chunk `chunk_index` of the campaign: {name: (m,) array} for its m scenarios.

    Pure: the same spec and index give the same arrays, bit for bit, in any process and on any
    number of devices. The chunk's blocks run round-robin on `devices` (default: all local JAX
    devices), one block per device at a time. `progress`, if given, is called with the number
    of scenarios (fractional) done since its last call."""
    import jax

    plan = make_plan(spec)
    ids = chunk_ids(spec, chunk_index)
    m = len(ids)
    out = {name: np.full(m, np.nan) for name in METRICS}
    out["simulated"] = plan.simulate[ids].copy()
    out["finite"] = np.ones(m, bool)
    saturated = np.zeros(m, bool)
    devices = list(devices or jax.local_devices())
    blocks = [_Block(plan, b0, int(ids[0]), int(ids[-1])) for b0 in range(int(ids[0]), int(ids[-1]) + 1, spec.lanes)]
    if progress:
        skipped = sum(float((b.real & ~b.sim).sum()) for b in blocks)
        if skipped:
            progress(skipped)
    busy = [b for b in blocks if b.sim.any()]
    for r in range(0, len(busy), len(devices)):
        group = busy[r:r + len(devices)]
        _run_round(plan, list(zip(group, devices[:len(group)], strict=True)), progress)
    torque_max = float(plan.params["motor"]["torque_max"])
    out["settle_time"] = np.full(m, np.nan)
    for b in busy:
        keep = b.sim[b.real]
        slew = slew_durations({k: plan.design[k][b.lane_ids[b.real]] for k in ("slew_angle", "slew_rate")})
        out["settle_time"][b.rows] = np.where(keep, np.maximum(b.settle_ticks * plan.model.dt - slew, 0.0), np.nan)
        for name, value in summary_metrics(b.summary, torque_max).items():
            if name in ("finite", "saturated"):
                target = out["finite"] if name == "finite" else saturated
                target[b.rows] = np.where(keep, value, target[b.rows])
            else:
                out[name][b.rows] = np.where(keep, value, np.nan)
    fns = _jitted()
    for b in blocks:
        design = {k: v[b.lane_ids.clip(max=plan.n - 1)] for k, v in plan.design.items()}
        rms, ptv, mx = _track_error(fns, design, plan.model.dt, plan.n_exp)
        out["track_rms"][b.rows], out["track_ptv"][b.rows], out["track_max_abs"][b.rows] = \
            rms[b.real], ptv[b.real], mx[b.real]
    out["sky_rms_bound"] = out["cryostat_rms"] + out["track_rms"]
    out["sky_ptv_bound"] = out["cryostat_ptv"] + out["track_ptv"]
    out["requirement_ratio"] = requirement_ratio(out["cryostat_rms"], out["cryostat_ptv"])
    out["min_zenith_distance"] = plan.min_zenith_distance[ids].copy()
    out["max_zenith_distance"] = plan.max_zenith_distance[ids].copy()
    flags = plan.flags[ids].copy()
    flags[saturated] |= FLAG_BITS["motor_saturated"]
    flags[out["simulated"] & ~out["finite"]] |= FLAG_BITS["non_finite"]
    out["flags"] = flags
    out["passed"] = (out["simulated"] & out["finite"] & (flags == 0)
                     & meets(out["cryostat_rms"], out["cryostat_ptv"]))
    out["flag_reason"] = np.array([flag_reason(spec, plan.params, out, i) for i in range(m)], dtype=object)
    out["scenario"] = ids
    out["stratum"] = plan.stratum[ids].copy()
    out["weight"] = plan.weight[ids].copy()
    return out


class _Block:
    """`lanes` consecutive scenarios from b0 (those past the chunk's end, and the unsimulated ones,
    replaced by the stand-in)."""

    def __init__(self, plan, b0: int, first: int, last: int):
        self.lane_ids = np.arange(b0, b0 + plan.spec.lanes)
        self.real = self.lane_ids <= last
        self.rows = slice(b0 - first, b0 - first + int(self.real.sum()))
        self.sim = self.real.copy()
        self.sim[self.real] = plan.simulate[self.lane_ids[self.real]]
        self.summary = None
        self.settle_ticks = None


def _run_round(plan, pairs, progress) -> None:
    """Blocks on their devices, concurrently (JAX dispatches asynchronously): segment by segment."""
    import jax

    inputs = [(scenario_inputs(plan, block.lane_ids, substitute=~block.sim), device) for block, device in pairs]
    weights = [float(block.sim.sum()) for block, _ in pairs]
    results = simulate_inputs(plan, inputs, progress=progress, lanes_done=weights)
    for (block, _), (summary, last_unsettled) in zip(pairs, results, strict=True):
        block.summary = jax.tree_util.tree_map(lambda x, r=block.real: np.asarray(x)[r], summary)
        block.settle_ticks = np.asarray(last_unsettled)[block.real]


def simulate_inputs(plan, inputs, progress=None, lanes_done=None):
    """Simulate batches of lanes given as (scenario_inputs' (varying, profile, keys), device) pairs, concurrently,
    pre-roll then exposure: [(the exposure's Summary, the pre-roll's last unsettled tick)] per batch.
    The margin search (jaxsim.campaign.margins) calls it with inputs of its own."""
    import jax

    from ..simulate import NOISE_CHUNK
    from ..specialise import leaf_paths

    fns = _jitted()
    paths = [leaf_paths(varying) for (varying, _, _), _ in inputs]
    if any(p != paths[0] for p in paths):  # the model is specialised on one structure of varying leaves
        raise ValueError("simulate_inputs: the batches vary different parameters: "
                         f"{sorted(set().union(*paths) - set.intersection(*paths))}")
    model = campaign_model(plan, paths[0]) if paths else plan.model
    total_ticks = plan.n_pre + plan.n_exp
    state = []
    for (varying, pp_var, keys), device in inputs:
        args = jax.device_put((plan.params, varying, profile_constants(plan.spec), pp_var, keys), device)
        state.append([None, args, fns["start"](model, *args[:4])])
    parts = segments(plan.n_pre, plan.n_exp)
    # Every segment on a reference anchor (the default campaign): the aligned form alone; else one program
    # that decides per chunk (one compilation for every segment either way).
    aligned = True if all(first % NOISE_CHUNK == 0 for first, _, _ in parts) else None
    for first, n_ticks, restart in parts:
        for st in state:
            carry = st[2]
            if restart:
                carry, st[0] = fns["restart"](carry)
            st[2] = fns["advance"](model, *st[1], carry, np.int32(first), n_ticks, aligned)
        if progress:
            jax.block_until_ready([st[2] for st in state])
            progress(sum(lanes_done or [0.0]) * n_ticks / total_ticks)
    return [(st[2].summary, st[0]) for st in state]


def campaign_model(plan, varying):
    """The model the campaign's lanes run: with spec.tick "specialised", the shared leaves that pay
    (jaxsim.specialise's PAYING) compiled in, less the per-lane `varying` leaves (a nested dict or paths);
    "general", the plan's model as it is."""
    if plan.spec.tick != "specialised":
        return plan.model
    from ..specialise import specialise

    return specialise(plan.model, plan.params, varying=varying)


def summary_metrics(s, torque_max: float) -> dict[str, np.ndarray]:
    """The metrics of a batch's exposure Summary (numpy; METRICS' units), with `finite` and `saturated`."""
    from ..simulate import moments_stats

    n = np.maximum(np.asarray(s.n, np.float64), 1.0)
    out = {}
    for body in BODIES:
        st = moments_stats(s.signals[body], s.n)
        for stat in ("rms", "ptv", "mean", "max_abs"):
            out[f"{body}_{stat}"] = (st["std"] if stat == "rms" else st[stat]) / ARCSEC
    for term in BUDGET_TERMS:
        st = moments_stats(s.signals[term], s.n)
        out[f"budget_{term}_rms"], out[f"budget_{term}_ptv"] = st["std"] / ARCSEC, st["ptv"] / ARCSEC
    with np.errstate(invalid="ignore", over="ignore"):
        out.update({
            "encoder_rms": np.sqrt(s.sum_error2 / n) / ARCSEC,
            "encoder_ptv": (s.max_error - s.min_error) / ARCSEC,
            "encoder_max_abs": np.maximum(np.abs(s.max_error), np.abs(s.min_error)) / ARCSEC,
            "encoder_mean": s.sum_error / n / ARCSEC,
            "peak_velocity": np.rad2deg(s.max_abs_velocity),
            "peak_torque": np.asarray(s.max_abs_torque, np.float64),
            "saturated_fraction": s.n_saturated / n,
            "finite": np.asarray(s.finite, bool),
            "saturated": np.asarray(s.n_saturated) > 0,
        })
    return out


def _track_error(fns, design, dt, n_exp):
    """rms, ptv, max |.| (arcsec) of the preset-track error at the exposure's ticks (as the encoder error)."""
    dec = np.deg2rad(design["dec"])
    ha = design["ha"] * (math.pi / 12)
    rms, ptv, mx = fns["track"](dec, ha, design["pointing_error"] * ARCSEC, design["start_delay"], dt, n_exp)
    return (np.asarray(rms) / ARCSEC, np.asarray(ptv) / ARCSEC, np.asarray(mx) / ARCSEC)


def flag_reason(spec: CampaignSpec, params: dict, out: dict, i: int) -> str:
    flags = int(out["flags"][i])
    reasons = []
    skipped = "" if out["simulated"][i] else "; not simulated"
    if flags & FLAG_BITS["zenith_limit"]:
        reasons.append(f"zenith_limit: the track comes within {out['min_zenith_distance'][i]:.3f} deg of the zenith "
                       f"(limit {spec.zenith_limit:g} deg){skipped}")
    if flags & FLAG_BITS["altitude_limit"]:
        reasons.append(f"altitude_limit: the track reaches zenith distance {out['max_zenith_distance'][i]:.2f} deg "
                       f"(limit {spec.max_zenith_distance:g} deg){skipped}")
    if flags & FLAG_BITS["motor_saturated"]:
        reasons.append(f"motor_saturated: torque command at the limit {float(params['motor']['torque_max']):g} N m "
                       f"in {100 * out['saturated_fraction'][i]:.3g} % of the exposure")
    if flags & FLAG_BITS["non_finite"]:
        reasons.append("non_finite: the simulation went non-finite")
    return "; ".join(reasons)


# -------------------------------------------------------------------------------------- executor

class InProcess:
    """The campaign driver's executor (jaxsim.campaign.driver) for this process: chunk after chunk,
    each chunk's blocks round-robin on `devices` (default: all local JAX devices)."""

    def __init__(self, devices=None):
        self.devices = devices

    @contextlib.contextmanager
    def session(self, log):
        yield self

    def resolve_layout(self, spec: CampaignSpec) -> CampaignSpec:
        return resolve_layout(spec, self.devices)

    def where(self) -> str:
        return ""

    def run(self, plan, todo, progress=None, status=None):
        """Yield (chunk index, run_chunk's arrays, wall seconds) for each chunk of `todo`, in order;
        `progress` gets the scenarios done as they advance, `status` the chunk being run."""
        for index in todo:
            if status:
                status(f"chunk {index + 1}/{n_chunks(plan.spec)}")
            t0 = time.perf_counter()
            arrays = run_chunk(plan.spec, index, progress=progress, devices=self.devices)
            yield index, arrays, time.perf_counter() - t0

    def summary_extra(self, summary: dict) -> dict:
        return {}
