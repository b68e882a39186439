"""Small campaigns end to end: determinism, chunk-size independence, flags, metrics against an
independent simulation, the summary contract, and resume after damage and after kill -9.

One small campaign (24 scenarios x 1 s pre-roll + 5 s exposure on micado, 4 lanes, 6 chunks)
is run once per module and compared against; every other run reuses its compilation."""

import dataclasses
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest
import xarray as xr
from conftest import run_campaign_from_text

from jaxsim import ARCSEC
from jaxsim.campaign import load_spec, run_campaign, run_chunk
from jaxsim.campaign.layout import METRICS, RESULTS, SUMMARY
from jaxsim.campaign.scenarios import FLAG_BITS
from jaxsim.campaign.spec import VARIABLES
from jaxsim.config import load_config
from jaxsim.metrics import window_stats
from jaxsim.model import make_model
from jaxsim.profiles import profile_params
from jaxsim.simulate import simulate
from jaxsim.trajectory import OMEGA_EARTH, commanded_minus_true_field

# Scenario s: dec = DECS[s // 8], ha = HAS[(s // 4) % 2], friction_factor = FACTORS[(s // 2) % 2], draw s % 2.
DECS, HAS, FACTORS = (-50.0, -24.6, -5.0), (-0.5, -0.002), (1.0, 8.0)
SMALL = f"""
name = "small"
config = "micado"
sampling = "grid"
draws = 2
seed = 7
exposure = 5.0
pre_roll = 1.0
lanes = 4
chunk_size = 4
[space]
dec = {{ values = {list(DECS)} }}
ha = {{ values = {list(HAS)} }}
friction_factor = {{ values = {list(FACTORS)} }}
coulomb_scale = {{ min = 0.8, max = 1.2 }}
position_friction_amplitude_1 = {{ min = 0.0, max = 0.1 }}
position_friction_phase_1 = {{ min = 0.0, max = 360.0 }}
backlash_width = {{ min = 0.0, max = 10.0 }}
pointing_error = {{ min = -1.0, max = 1.0 }}
start_delay = {{ min = 0.0, max = 1.0 }}
"""
ZENITH = [12, 13, 14, 15]  # dec -24.6 deg at hour angle -0.002 h: the track passes ~0.02 deg from the zenith
SATURATING = [s for s in range(24) if (s // 2) % 2 == 1 and s not in ZENITH]  # friction x 8 > the motor's torque


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    directory, path, spec, result = run_campaign_from_text(tmp_path_factory, "campaign", "small.toml", SMALL)
    return path, spec, result, directory / "base"


def _open(directory):
    with xr.open_dataset(directory / RESULTS) as ds:
        return ds.load()


def test_results_are_identical_for_any_chunk_size(small, tmp_path):
    _, spec, result, base = small
    assert result.computed_chunks == 6 and spec.n == 24
    again = run_campaign(dataclasses.replace(spec, chunk_size=12), tmp_path / "c12", quiet=True)
    assert again.computed_chunks == 2
    assert _open(tmp_path / "c12").identical(_open(base))  # bit for bit, attributes included
    first = run_chunk(dataclasses.replace(spec, chunk_size=4), 0)
    assert np.array_equal(first["cryostat_rms"], _open(base)["cryostat_rms"].values[:4])  # the same again in this process


def test_another_seed_gives_other_noise(small):
    _, spec, _, base = small
    other = run_chunk(dataclasses.replace(spec, seed=8), 0)
    assert not np.array_equal(other["encoder_rms"], _open(base)["encoder_rms"].values[:4])


def test_flags_zenith_and_saturation(small):
    _, _, _, base = small
    ds = _open(base)
    flags, sim = ds["flags"].values, ds["simulated"].values
    for s in ZENITH:
        assert flags[s] & FLAG_BITS["zenith_limit"] and not sim[s] and not ds["passed"].values[s]
        assert math.isnan(ds["cryostat_rms"].values[s]) and ds["min_zenith_distance"].values[s] < 0.05
        assert "zenith_limit" in str(ds["flag_reason"].values[s]) and "not simulated" in str(ds["flag_reason"].values[s])
    for s in SATURATING:
        assert sim[s] and flags[s] & FLAG_BITS["motor_saturated"] and not ds["passed"].values[s]
        assert ds["saturated_fraction"].values[s] > 0 and "motor_saturated" in str(ds["flag_reason"].values[s])
        assert ds["peak_torque"].values[s] == pytest.approx(float(load_config("micado").value("motor", "torque_max")))
    normal = [s for s in range(24) if s not in ZENITH and s not in SATURATING]
    assert all(flags[s] == 0 and ds["passed"].values[s] and ds["flag_reason"].values[s] == "" for s in normal)
    assert np.all(ds["cryostat_rms"].values[normal] < 2.0) and np.all(ds["cryostat_ptv"].values[normal] < 6.0)


def test_zenith_tracks_can_be_simulated_and_flagged(small):
    _, spec, _, _ = small
    out = run_chunk(dataclasses.replace(spec, on_zenith="simulate"), ZENITH[0] // spec.chunk_size)
    assert list(out["scenario"]) == ZENITH
    assert np.all(out["simulated"]) and np.all(out["flags"] & FLAG_BITS["zenith_limit"])
    assert not np.any(out["passed"])
    assert all("zenith_limit" in r and "not simulated" not in r for r in out["flag_reason"])
    assert np.all(np.isfinite(out["cryostat_rms"]) | (out["flags"] & FLAG_BITS["non_finite"] > 0))


@pytest.mark.parametrize("s", [1, 2])  # nominal friction; friction x 8 (saturating)
def test_metrics_equal_an_independent_simulation(small, s):
    """Rebuild scenario s by hand from its coordinates, simulate it alone with the trace recorded,
    and compute its metrics with numpy (jaxsim.metrics.window_stats) and trajectory."""
    _, spec, _, base = small
    r = _open(base).isel(scenario=s)
    v = {name: float(r[name]) for name in VARIABLES}
    amp, phase = v["position_friction_amplitude_1"], math.radians(v["position_friction_phase_1"])
    harmonic = {"cos": [amp * math.cos(phase), 0, 0, 0], "sin": [amp * math.sin(phase), 0, 0, 0]}
    model, params = make_model(load_config("micado"), effects={
        "position_friction": {"coulomb_cos": harmonic["cos"], "coulomb_sin": harmonic["sin"],
                              "stiction_cos": harmonic["cos"], "stiction_sin": harmonic["sin"]},
        "backlash": {"width": v["backlash_width"] * ARCSEC},
        "friction_scale": {"factor": v["friction_factor"]}})
    params["friction"]["coulomb"] = params["friction"]["coulomb"] * v["coulomb_scale"]
    dec = math.radians(v["dec"]) + v["pointing_error"] * ARCSEC
    ha = v["ha"] * math.pi / 12 + OMEGA_EARTH * (v["start_delay"] - spec.pre_roll)
    key = jax.random.fold_in(jax.random.PRNGKey(spec.seed), s)
    n_pre, n_exp = round(spec.pre_roll / model.dt), round(spec.exposure / model.dt)
    trace = simulate(model, params, "field", profile_params("field", dec=dec, ha=ha), key, n_pre + n_exp)
    t = np.asarray(trace.t)
    start = spec.pre_roll - 0.5 * model.dt
    enc = window_stats(t, np.asarray(trace.encoder_error), start=start)
    ins = window_stats(t, np.asarray(trace.instrument_error), start=start)
    assert np.sum(t >= start) == n_exp
    tol = {"rel": 1e-3, "abs": 1e-3}  # separately compiled programs round differently; stick-slip amplifies it
    assert float(r["encoder_rms"]) == pytest.approx(enc["rms"], **tol)
    assert float(r["encoder_ptv"]) == pytest.approx(enc["ptv"], **tol)
    assert float(r["encoder_max_abs"]) == pytest.approx(enc["max_abs"], **tol)
    cryostat = np.asarray(trace.instrument_error)[t >= start] / ARCSEC
    assert float(r["cryostat_rms"]) == pytest.approx(float(np.std(cryostat)), **tol)  # about the exposure mean
    assert float(r["cryostat_mean"]) == pytest.approx(ins["mean"], **tol)
    assert float(r["cryostat_ptv"]) == pytest.approx(ins["ptv"], **tol)
    exposure = t >= start
    assert float(r["peak_torque"]) == pytest.approx(np.abs(np.asarray(trace.tau_command)[exposure]).max(), rel=1e-3)
    assert float(r["peak_velocity"]) == pytest.approx(np.rad2deg(np.abs(np.asarray(trace.velocity)[exposure]).max()),
                                                      rel=1e-3)
    tau = np.arange(n_exp) * model.dt
    track = np.asarray(commanded_minus_true_field(math.radians(v["dec"]), v["ha"] * math.pi / 12, tau,
                                                  v["pointing_error"] * ARCSEC, v["start_delay"])) / ARCSEC
    assert float(r["track_rms"]) == pytest.approx(np.sqrt(np.mean(track**2)), rel=1e-6)
    assert float(r["track_ptv"]) == pytest.approx(track.max() - track.min(), rel=1e-6)
    assert bool(r["passed"]) == (s == 1)


def test_summary_and_results_contract(small):
    _, spec, result, base = small
    summary = json.loads((base / SUMMARY).read_text(encoding="utf-8"))
    for key in ("n_scenarios", "n_flagged", "n_pass", "pass_fraction", "cryostat_rms_arcsec", "cryostat_ptv_arcsec",
                "cryostat_mean_arcsec", "judged_on", "budget", "strata", "pass_probability_sky", "worst", "wall_s",
                "scenario_steps_per_s", "config", "seed", "version"):
        assert key in summary, key
    assert summary["n_scenarios"] == 24 and summary["n_flagged"] == len(ZENITH) + len(SATURATING)
    assert summary["n_pass"] == 24 - summary["n_flagged"] and summary["pass_fraction"] == pytest.approx(10 / 24)
    qs = [summary[k] for k in ("cryostat_rms_arcsec", "cryostat_ptv_arcsec", "requirement_ratio")]
    for q in qs + list(summary["budget"].values()):
        assert set(q) == {"p50", "p90", "p99", "max"} and q["p50"] <= q["p90"] <= q["p99"] <= q["max"]
    assert summary["judged_on"].startswith("cryostat")
    assert len(summary["worst"]) == 10 and summary["worst"][0]["requirement_ratio"] == summary["requirement_ratio"]["max"]
    # one stratum without strata: its pass fraction is the campaign's, weight 1
    (only,) = summary["strata"]
    assert only["name"] == "all" and only["weight"] == 1.0 and only["pass_fraction"] == summary["pass_fraction"]
    assert summary["pass_probability_sky"] == pytest.approx(summary["pass_fraction"])
    assert set(summary["worst"][0]["parameters"]) == set(VARIABLES)
    assert summary["worst"][0]["flags"] == ["motor_saturated"]
    assert summary["config"] == "micado" and summary["seed"] == 7
    assert set(summary["version"]) == {"package", "git"} and summary["version"]["package"]
    assert summary["wall_s"] > 0 and summary["scenario_steps_per_s"] > 0
    assert summary["flag_counts"]["zenith_limit"] == 4 and summary["scenario_steps"] == 20 * 6000
    ds = _open(base)
    assert set(VARIABLES) <= set(ds.coords) and all(ds[name].attrs["units"] for name in VARIABLES)
    assert set(METRICS) <= set(ds.data_vars) and all(ds[name].attrs["units"] for name in METRICS)
    assert ds.attrs["spec_hash"] and json.loads(ds.attrs["spec"])["seed"] == 7
    assert list(ds["scenario"].values) == list(range(24))


def test_damaged_chunks_are_recomputed_on_resume(small, tmp_path):
    path, spec, _, base = small
    out = tmp_path / "damaged"
    shutil.copytree(base, out)
    (out / RESULTS).unlink()
    (out / SUMMARY).unlink()
    chunk = out / "chunks" / "chunk_00002.nc"
    chunk.write_bytes(chunk.read_bytes()[:200])  # a torn file
    (out / "chunks" / "chunk_00004.nc").unlink()
    (out / "chunks" / ".chunk_00004.nc.abc.part").write_bytes(b"half")  # a write cut before its rename
    result = run_campaign(load_spec(path), out, resume=True, quiet=True)
    assert (result.computed_chunks, result.resumed_chunks) == (2, 4)
    assert not list((out / "chunks").glob(".*.part"))
    assert _open(out).identical(_open(base))


def test_killed_subprocess_resumes_to_the_same_results(small, tmp_path):
    """`derot campaign` in a fresh interpreter, killed with SIGKILL once its first chunk file is
    written, then `--resume`d: results.nc equals the uninterrupted run's."""
    path, _, _, base = small
    out = tmp_path / "killed"
    env = dict(os.environ, JAX_COMPILATION_CACHE_DIR=str(tmp_path / "jax-cache"),
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0", JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")
    cli = [sys.executable, "-m", "jaxsim.cli", "campaign"]
    proc = subprocess.Popen([*cli, str(path), "--out", str(out), "--devices", "1", "--quiet"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    first = out / "chunks" / "chunk_00000.nc"
    deadline = time.monotonic() + 240
    try:
        while not first.exists():
            assert proc.poll() is None, f"the campaign ended before its first chunk: {proc.communicate()[1]!r}"
            assert time.monotonic() < deadline, "no chunk file within 240 s"
            time.sleep(0.002)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    done = sorted(p.name for p in (out / "chunks").glob("chunk_*.nc"))
    assert 1 <= len(done) < 6 and not (out / RESULTS).exists(), done
    resumed = subprocess.run([*cli, "--resume", str(out), "--devices", "1", "--quiet"], env=env, capture_output=True,
                             text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    summary = json.loads((out / SUMMARY).read_text(encoding="utf-8"))
    assert summary["chunks"]["resumed"] == len(done) and summary["chunks"]["computed"] == 6 - len(done)
    assert _open(out).identical(_open(base))


def test_automatic_lanes_are_recorded_and_kept_on_resume(small, tmp_path):
    """lanes = 0: resolved from n and the devices (and dividing a given chunk size), recorded in
    campaign.json; a resume on another number of devices keeps the recorded value (the results' bits)."""
    from jaxsim.campaign import InProcess
    from jaxsim.campaign.layout import MANIFEST

    _, spec, _, _ = small
    auto = dataclasses.replace(spec, lanes=0, chunk_size=16)
    device = jax.local_devices()[0]
    first = run_campaign(auto, tmp_path / "auto", executor=InProcess(devices=[device]), quiet=True)
    recorded = json.loads((tmp_path / "auto" / MANIFEST).read_text())["spec"]["lanes"]
    assert recorded == first.summary["chunks"]["lanes"] == 16  # one device: 32 for 24 scenarios, 16 divides the chunk
    (tmp_path / "auto" / "chunks" / "chunk_00001.nc").unlink()
    # four devices would choose 8 lanes; the resume keeps 16 and computes the lost chunk again, bit for bit
    again = run_campaign(auto, tmp_path / "auto", executor=InProcess(devices=[device] * 4), resume=True, quiet=True)
    assert again.computed_chunks == 1 and again.summary["chunks"]["lanes"] == 16
    assert again.dataset["cryostat_rms"].equals(first.dataset["cryostat_rms"])
