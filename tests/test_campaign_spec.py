"""Campaign files, the design and the analytic track checks (no closed-loop simulation here)."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from jaxsim.campaign import CampaignError, load_spec, with_overrides
from jaxsim.campaign.layout import auto_chunk_size
from jaxsim.campaign.results import prepare_output
from jaxsim.campaign.runner import segments
from jaxsim.campaign.sampling import sample_design
from jaxsim.campaign.scenarios import FLAG_BITS, compiled_effects, make_plan
from jaxsim.campaign.spec import VARIABLES, parse_spec
from jaxsim.campaign.tracks import track_zenith_distances
from jaxsim.cli import main
from jaxsim.trajectory import ELT_LATITUDE, OMEGA_EARTH, zenith_distance

CAMPAIGNS = Path(__file__).resolve().parents[1] / "campaigns"
LAT = math.degrees(float(ELT_LATITUDE))


def _spec(text: str, tmp_path, name="c.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return load_spec(path)


def test_no_file_is_the_sky_sweep_file():
    default = load_spec()
    shipped = load_spec(CAMPAIGNS / "sky_sweep.toml")
    assert dataclasses.replace(default, source="") == dataclasses.replace(shipped, source="")
    assert default.config == "micado" and default.n >= 5000 and default.sampling == "stratified"
    assert [st.name for st in default.strata][-1] == "rest" and default.margin_worst > 0
    assert {a.name for a in default.space} >= {"dec", "ha", "coulomb_scale", "stiction_scale"}


@pytest.mark.parametrize("name", ["sky_sweep", "friction_study", "zenith_study"])
def test_shipped_campaigns_parse_and_plan(name):
    plan = make_plan(load_spec(CAMPAIGNS / f"{name}.toml"))
    assert plan.n == plan.spec.n and plan.n_exp == 120_000 and plan.n_pre == 10_000


@pytest.mark.parametrize("text,key", [
    ("bogus = 1", "unknown key 'bogus'"),
    ("n = 0", "n must be >= 1"),
    ("n = 2.5", "n must be a whole number"),
    ("n = true", "n must be a whole number"),
    ("seed = -1", "seed must be >= 0"),
    ("exposure = -1.0", "exposure must be > 0"),
    ("pre_roll = -1.0", "pre_roll must be >= 0"),
    ("lanes = -1", "lanes must be >= 1, or 0"),
    ("lanes = 8\nchunk_size = 12", "chunk_size must be 0 (auto) or a positive multiple of lanes"),
    ('sampling = "latin"', "sampling must be one of sobol, grid"),
    ('on_zenith = "maybe"', "on_zenith must be one of skip, simulate"),
    ('compensation = "magic"', "compensation must be one of none, lugre"),
    ('tick = "fast"', "tick must be one of specialised, general"),
    ("zenith_limit = 95.0", "zenith_limit must lie in [0, 90)"),
    ("max_zenith_distance = 1.0", "max_zenith_distance must lie in (zenith_limit, 90]"),
    ("noise = 1", "noise must be true or false"),
    ("[space]\nfoo = 1.0", "space.foo: unknown scenario variable"),
    ("[space]\ndec = { min = 10.0, max = -10.0 }", "space.dec: min (10.0) must be < max (-10.0)"),
    ("[space]\ndec = { min = -100.0, max = 0.0 }", "space.dec.min = -100.0 deg is outside"),
    ("[space]\ndec = { min = -10.0 }", "space.dec: 'max' missing"),
    ("[space]\ndec = { min = -10.0, max = 0.0, step = 1 }", "space.dec: unknown key 'step'"),
    ("[space]\ndec = { min = -10.0, max = 0.0, points = 3 }", "space.dec.points: points need sampling = \"grid\""),
    ("[space]\nha = { values = [] }", "space.ha.values must be a non-empty list"),
    ("[space]\nha = { values = [1.0, \"x\"] }", "space.ha.values must be a number"),
    ("[space]\nbacklash_width = -1.0", "space.backlash_width = -1.0 arcsec is outside"),
    ("[space]\nposition_friction_amplitude_1 = { min = 0.0, max = 0.6 }\nposition_friction_amplitude_2 = 0.5",
     "space.position_friction_amplitude_1: the amplitudes"),
    ('sampling = "grid"\n[space]\ndec = { min = -10.0, max = 0.0 }', "sampling: \"grid\" needs at least one grid axis"),
    ('sampling = "grid"\nn = 7\n[space]\ndec = { values = [-10.0, 0.0] }', "n = 7 is not a multiple of the grid size 2"),
    ('sampling = "grid"\nn = 8\ndraws = 3\n[space]\ndec = { values = [-10.0, 0.0] }', "n = 8 disagrees with draws = 3"),
    ("draws = 2", "draws applies to sampling = \"grid\" only"),
    ('sampling = "grid"\nmargin_worst = -3\n[space]\ndec = { values = [-10.0, 0.0] }', "margin_worst must be >= 0"),
    ("margin_factor_max = 0.5", "margin_factor_max must be > 1"),
    ("n = [", "not valid TOML"),
])
def test_spec_errors_name_the_key(tmp_path, text, key):
    with pytest.raises(CampaignError) as exc:
        _spec(text, tmp_path)
    assert key in str(exc.value) and "c.toml" in str(exc.value)


@pytest.mark.parametrize("text,key", [
    ('config = "no_such_config"', "no_such_config: no such configuration (shipped: emps, micado"),
    ('config = "emps"', "config: emps is a linear axis"),
    ("exposure = 1.0005", "exposure = 1.0005 s is not a whole number of controller periods"),
    ("[space]\ncoulomb_scale = 3.0", "space.coulomb_scale / space.stiction_scale: scenario 0 has Fc"),
    ("[space]\nfriction_drift = -0.9\nfriction_step = -0.9", "drives the friction level to -0.8 x"),
    ("[space]\nanti_backlash = { values = [0, 1] }", "space.anti_backlash: it replaces the free gap"),
])
def test_plan_errors_name_the_key(tmp_path, text, key):
    with pytest.raises(CampaignError) as exc:
        make_plan(_spec(text, tmp_path))
    assert key in str(exc.value)


def test_overrides_are_checked_like_the_file():
    spec = load_spec(CAMPAIGNS / "zenith_study.toml")
    size = spec.grid_size()
    assert with_overrides(spec, n=3 * size).draws == 3
    with pytest.raises(CampaignError, match="not a multiple of the grid size"):
        with_overrides(spec, n=size + 1)
    with pytest.raises(CampaignError, match="chunk_size"):
        with_overrides(spec, chunk_size=33)


def test_a_config_path_is_relative_to_the_campaign_file(tmp_path):
    from importlib import resources

    (tmp_path / "sub").mkdir()
    shipped = resources.files("jaxsim") / "configs" / "micado.toml"
    (tmp_path / "sub" / "mine.toml").write_text(shipped.read_text(encoding="utf-8"), encoding="utf-8")
    spec = _spec('config = "mine.toml"', tmp_path / "sub")
    assert spec.config == str((tmp_path / "sub" / "mine.toml").resolve())
    assert make_plan(spec).config.name == "micado"


def test_sobol_design_is_seeded_in_range_and_a_prefix():
    spec = parse_spec({"sampling": "sobol"})  # the default space, sampled plainly
    small = with_overrides(spec, n=100)
    a, b = sample_design(small), sample_design(small)
    big = sample_design(with_overrides(spec, n=300))
    other = sample_design(with_overrides(spec, n=100, seed=1))
    for name, axis in ((a.name, a) for a in spec.space if a.kind == "range"):
        assert np.array_equal(a[name], b[name])  # same seed, same design
        assert np.array_equal(a[name], big[name][:100])  # more scenarios keep the first ones
        assert not np.array_equal(a[name], other[name])
        assert axis.min <= a[name].min() and a[name].max() <= axis.max
        assert a[name].std() > 0.2 * (axis.max - axis.min)  # spread over the range
    for name in set(VARIABLES) - {a.name for a in spec.space}:
        assert np.all(a[name] == VARIABLES[name].nominal)


def test_grid_design_is_factorial_with_contiguous_draws(tmp_path):
    spec = _spec('sampling = "grid"\ndraws = 3\n[space]\ndec = { min = -40.0, max = -20.0, points = 3 }\n'
                 'friction_factor = { values = [1.0, 4.0] }\ncoulomb_scale = { min = 0.8, max = 1.2 }\n'
                 'backlash_width = 5.0', tmp_path)
    assert spec.n == 3 * 2 * 3
    d = sample_design(spec)
    assert list(d["dec"]) == [-40.0] * 6 + [-30.0] * 6 + [-20.0] * 6  # the first variable slowest
    assert list(d["friction_factor"][:6]) == [1.0] * 3 + [4.0] * 3
    assert len(set(d["coulomb_scale"])) == spec.n  # every draw its own
    assert np.all(d["backlash_width"] == 5.0)
    assert set(compiled_effects(spec)) == {"friction_scale", "backlash"}


def test_value_lists_in_sobol_pick_every_value(tmp_path):
    spec = _spec("n = 64\n[space]\nfriction_factor = { values = [1.0, 2.0, 4.0] }", tmp_path)
    values, counts = np.unique(sample_design(spec)["friction_factor"], return_counts=True)
    assert list(values) == [1.0, 2.0, 4.0] and counts.min() >= 18


def test_zenith_distances_of_a_track_analytic_vs_dense(tmp_path):
    spec = _spec("n = 256\npre_roll = 10.0\nexposure = 600.0\n[space]\ndec = { min = -35.0, max = -15.0 }\n"
                 "ha = { min = -0.3, max = 0.3 }\npointing_error = { min = -5.0, max = 5.0 }\n"
                 "start_delay = { min = 0.0, max = 30.0 }", tmp_path)
    design = sample_design(spec)
    zmin, zmax = track_zenith_distances(spec, design, 610.0)
    dec = np.deg2rad(design["dec"]) + np.deg2rad(design["pointing_error"] / 3600)
    h0 = design["ha"] * math.pi / 12 + OMEGA_EARTH * (design["start_delay"] - 10.0)
    t = np.linspace(0.0, 610.0, 20001)
    zd = np.rad2deg(np.asarray(zenith_distance(dec[:, None], h0[:, None] + OMEGA_EARTH * t)))
    assert np.allclose(zmin, zd.min(axis=1), atol=1e-6) and np.allclose(zmax, zd.max(axis=1), atol=1e-6)
    assert zmin.min() < 0.5  # some tracks pass near the zenith


def test_plan_flags_zenith_and_altitude_before_simulating(tmp_path):
    spec = _spec(f'sampling = "grid"\nmax_zenith_distance = 60.0\n[space]\n'
                 f'dec = {{ values = [{LAT + 0.5}, -50.0, 60.0] }}\nha = -0.001', tmp_path)
    plan = make_plan(spec)
    assert list(plan.flags) == [FLAG_BITS["zenith_limit"], 0, FLAG_BITS["altitude_limit"]]
    assert list(plan.simulate) == [False, True, False]
    assert 0.45 < plan.min_zenith_distance[0] < 0.55
    simulate = make_plan(dataclasses.replace(spec, on_zenith="simulate"))
    assert list(simulate.simulate) == [True, True, False]


def test_auto_chunk_size():
    assert auto_chunk_size(256, 5000, devices=2, available=16 * 1024**3) == 512
    assert auto_chunk_size(256, 100_000, devices=2, available=16 * 1024**3) == 4096
    assert auto_chunk_size(256, 100_000, devices=2, available=64 * 1024**2) == 256  # little memory
    assert auto_chunk_size(8, 24, devices=1, available=16 * 1024**3) == 8
    assert auto_chunk_size(256, 100, devices=4, available=16 * 1024**3) == 256  # never more than n needs
    for lanes, n, dev in ((8, 1000, 3), (256, 777, 2), (32, 104, 2)):
        assert auto_chunk_size(lanes, n, devices=dev) % lanes == 0


@pytest.mark.parametrize("n,devices", [(1, 2), (8, 2), (64, 2), (200, 2), (1000, 2), (2000, 2), (5000, 2),
                                       (10_000, 2), (5000, 1), (100_000, 4)])
def test_auto_lanes_fit_small_campaigns_and_keep_chunks_small(n, devices):
    """Automatic lanes: a power of two; a small campaign pads at most one block per device to the next power
    of two (not a 512-lane block); the automatic chunks are n / 8 or smaller once n gives each device 8
    blocks of 128; never wider than 512 on a CPU."""
    from jaxsim.campaign.runner import resolve_layout

    spec = resolve_layout(dataclasses.replace(load_spec(), n=n, lanes=0, chunk_size=0), [object()] * devices)
    lanes, size = spec.lanes, spec.chunk_size
    assert lanes & (lanes - 1) == 0 and 1 <= lanes <= 512 and size % lanes == 0
    assert lanes * devices < 2 * max(n, 128 * devices)  # padding: less than one doubling of what n needs
    if n >= 8 * 128 * devices:
        assert size <= -(-n // 8) * 1.05 and -(-n // size) >= 8
    if n >= 8 * 512 * devices:
        assert lanes == 512
    given = resolve_layout(dataclasses.replace(load_spec(), n=n, lanes=0, chunk_size=96), [object()] * devices)
    assert given.chunk_size == 96 and 96 % given.lanes == 0


@pytest.mark.parametrize("n_pre,n_exp", [(10_000, 120_000), (1_000, 5_000), (0, 7_000), (1_234, 5_678), (300, 200)])
def test_segments_cover_pre_roll_then_exposure(n_pre, n_exp):
    segs = segments(n_pre, n_exp)
    assert [s[0] for s in segs] == list(np.cumsum([0] + [s[1] for s in segs[:-1]]))
    assert sum(s[1] for s in segs) == n_pre + n_exp and max(s[1] for s in segs) <= 10_000
    restarts = [s[0] for s in segs if s[2]]
    assert restarts == [n_pre]
    if n_pre and math.gcd(n_pre, n_exp) >= 500:
        assert len({s[1] for s in segs}) == 1  # one compiled length


def test_resume_refuses_another_spec_and_fresh_runs_refuse_a_campaign(tmp_path):
    spec = dataclasses.replace(with_overrides(load_spec(), n=64), lanes=8, chunk_size=16)
    plan = make_plan(spec)
    prepare_output(tmp_path, plan, spec, resume=False, log=print)
    with pytest.raises(CampaignError, match="already holds a campaign"):
        prepare_output(tmp_path, plan, spec, resume=False, log=print)
    other = dataclasses.replace(spec, seed=5)
    with pytest.raises(CampaignError, match="another spec.*seed: 0 there, 5 now"):
        prepare_output(tmp_path, make_plan(other), other, resume=True, log=print)
    same, done = prepare_output(tmp_path, plan, dataclasses.replace(spec, chunk_size=0), resume=True, log=print)
    assert same.chunk_size == 16 and done == set()
    with pytest.raises(CampaignError, match="no campaign to resume"):
        prepare_output(tmp_path / "empty", plan, spec, resume=True, log=print)


def test_cli_dask_options(capsys, tmp_path, monkeypatch):
    """--workers and --scheduler exclude each other; an unreachable scheduler is a user error that
    leaves no directory behind. (Runs on Dask: tests/test_campaign_scaleout.py.)"""
    from jaxsim.campaign import distributed

    monkeypatch.setattr(distributed, "SCHEDULER_TIMEOUT", "2s")
    assert main(["campaign", "--n", "16", "--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path / "b")]) == 2
    assert "cannot connect" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["campaign", "--workers", "2", "--scheduler", "tcp://x:1"])
    assert not (tmp_path / "b").exists()


def test_cli_reports_spec_errors_as_user_errors(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[space]\ndec = { min = 1.0, max = 0.0 }\n", encoding="utf-8")
    assert main(["campaign", str(bad), "--out", str(tmp_path / "o"), "--devices", "1"]) == 2
    assert "space.dec: min (1.0) must be < max (0.0)" in capsys.readouterr().err
    assert main(["campaign", "--resume", str(tmp_path / "nothing"), "--devices", "1"]) == 2
    assert "no campaign to resume" in capsys.readouterr().err


def test_a_smaller_n_scales_the_margin_search_down():
    default = load_spec()
    quick = with_overrides(default, n=64)
    assert (quick.margin_worst, quick.margin_regular) == (1, 1)
    assert with_overrides(default, n=default.n).margin_regular == default.margin_regular
    big = with_overrides(default, n=2 * default.n)
    assert (big.margin_worst, big.margin_regular) == (default.margin_worst, 2 * default.margin_regular)


def test_results_written_before_the_tick_key_keep_their_hash():
    """A campaign.json without `tick` (written by earlier versions) ran the general tick: it reads back as
    general, and its hash leaves the key out, so `--resume` accepts the old results; a new spec records
    the specialised tick, in its hash too."""
    from jaxsim.campaign.spec import from_dict, spec_hash

    new = load_spec()
    assert new.tick == "specialised" and new.hash_dict()["tick"] == "specialised"
    old_manifest = new.to_dict()
    del old_manifest["tick"]
    old = from_dict(old_manifest)
    assert old.tick == "general" and "tick" not in old.hash_dict()
    assert old.hash_dict() == {k: v for k, v in new.hash_dict().items() if k != "tick"}
    assert spec_hash(old, "fp") != spec_hash(new, "fp")
