"""Effects users write, passed to the console commands as files (`--effect-file FILE.py`,
jaxsim.effects.user_files), recorded by the configurations that use them (`effect_files`, with
their sha256) and loaded by a campaign's Dask workers.

Through the installed console script, in subprocesses: a cable-wrap torque T = -k theta_gear (no
shipped effect models it) is simulated (`simulate --effect NAME:stiffness=...`), fitted back from
that run (`fit --add NAME`; oracle: the simulated stiffness), the fitted configuration reloads the
file without the option (`compare --config FITTED.toml`; oracle: the fit's own residual) and refuses
it once the file changed; a campaign sweeps the stiffness on a LocalCluster worker. Every bad effect
file is a user error: exit status 2, one line on stderr naming the file (and its line), no
traceback, nothing written. In this process: the loader's bookkeeping (a second load is a no-op, a
failed load leaves nothing registered), a configuration's base carrying its effect files, the
effect as a candidate of `diagnose`, and a worker refusing a file that differs from the client's.
"""

from __future__ import annotations

import concurrent.futures
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from conftest import small_campaign

DEROT = Path(sys.executable).parent / "derot"
NAME = "cable_wrap"
STIFFNESS = 40.0  # N m/rad at the bearing: ~40 N m at the reversal's 1 rad, against the test stand's Fc = 230 N m

EFFECT = f'''"""A cable wrap: the instrument's cables twist with the bearing and push back, T = -k theta."""
import math

from jaxsim.effects import Effect, Param, register


class CableWrap(Effect):
    name = "{NAME}"
    summary = "cable-wrap torque T = -stiffness theta_gear, at the gear wheel"
    parameters = {{"stiffness": Param(0.0, "N m/rad", "torsional stiffness of the cable wrap", (0.0, math.inf))}}

    def force(self, p, ctx, params, mech):
        return -p["stiffness"] * ctx.theta_gear * mech.gear


register(CableWrap())
'''

CAMPAIGN = small_campaign("cable", f'"{NAME}.stiffness" = {{ values = [0.0, 4.0e6] }}')


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _env() -> dict:
    env = dict(os.environ)
    env.pop("XLA_FLAGS", None)  # as a user starts it: derot sets its own
    env.setdefault("JAX_PLATFORMS", "cpu")
    return env


def derot(args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([str(DEROT), *args], cwd=cwd, env=_env(), capture_output=True, text=True, timeout=timeout)


def ok(proc: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def one_line_error(proc: subprocess.CompletedProcess, sub: str) -> str:
    """The error line of a refused command: exit 2, one line `derot SUB: error: ...`, no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-3000:])
    assert "Traceback" not in proc.stderr + proc.stdout
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"derot {sub}: error: "), lines[0]
    return lines[0]


def snapshot(root: Path) -> dict:
    return {p.relative_to(root).as_posix(): (None if p.is_dir() else p.read_bytes()) for p in sorted(root.rglob("*"))}


# --- the chain: simulate -> fit -> compare, through the console script ---------------------------

@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    directory = tmp_path_factory.mktemp("effect_files")
    (directory / "cable_wrap.py").write_text(EFFECT, encoding="utf-8")
    return directory


@pytest.fixture(scope="module")
def simulated(work) -> Path:
    """A 10 s reversal (+-1 rad) of the test stand with the cable wrap at STIFFNESS."""
    ok(derot(["simulate", "--effect-file", "cable_wrap.py", "--effect", f"{NAME}:stiffness={STIFFNESS}",
              "--profile", "reversal", "--amplitude", "1.0", "--period", "10", "--duration", "10",
              "--out", "runs/reversal.csv", "--quiet"], work))
    return work / "runs" / "reversal.csv"


@pytest.fixture(scope="module")
def fitted(work, simulated) -> tuple[Path, dict]:
    proc = ok(derot(["fit", "runs/reversal.csv", "--effect-file", "cable_wrap.py", "--add", NAME,
                     "--out", "fitted.toml", "--no-tracking", "--quiet", "--json"], work))
    return work / "fitted.toml", json.loads(proc.stdout)


def test_simulate_with_the_users_effect(work, simulated):
    sidecar = json.loads(simulated.with_suffix(".json").read_text())
    assert sidecar["simulation"]["effects"] == {NAME: {"stiffness": STIFFNESS}}
    assert sidecar["simulation"]["effect_files"] == [{"path": str((work / "cable_wrap.py").resolve()),
                                                      "sha256": sha256(work / "cable_wrap.py")}]


def test_fit_recovers_the_stiffness_and_records_the_file(work, fitted):
    path, result = fitted
    assert result["params"][f"{NAME}.stiffness"]["value"] == pytest.approx(STIFFNESS, rel=0.05)
    assert result["params"][f"{NAME}.stiffness"]["unit"] == "N m/rad"
    data = tomllib.loads(path.read_text())
    # relative to the configuration's directory, the hash computed here independently
    assert data["effect_files"] == [{"path": "cable_wrap.py", "sha256": sha256(work / "cable_wrap.py")}]
    assert data["effects"][NAME]["stiffness"]["value"] == pytest.approx(result["params"][f"{NAME}.stiffness"]["value"])


def test_compare_reloads_the_fitted_configuration(work, fitted):
    """No --effect-file: the configuration's effect_files load the effect; the residual is the fit's."""
    _, result = fitted
    proc = ok(derot(["compare", "runs/reversal.csv", "--config", "fitted.toml", "--json", "--no-tracking",
                     "--quiet"], work))
    compared = json.loads(proc.stdout)
    assert compared["channels"]["torque"]["rms"] == pytest.approx(result["after"]["torque"]["rms"], rel=1e-6)


def test_changed_or_missing_effect_file_is_refused(work, fitted):
    path, _ = fitted
    changed = work / "changed"
    changed.mkdir()
    shutil.copy(path, changed / "fitted.toml")
    text = EFFECT.replace("cable-wrap torque", "cable wrap torque")
    (changed / "cable_wrap.py").write_text(text, encoding="utf-8")
    (work / "missing").mkdir()
    shutil.copy(path, work / "missing" / "fitted.toml")
    before = snapshot(work)
    line = one_line_error(derot(["compare", "runs/reversal.csv", "--config", "changed/fitted.toml",
                                 "--no-tracking"], work), "compare")
    assert str((changed / "cable_wrap.py").resolve()) in line and "changed since the configuration was written" in line
    assert sha256(work / "cable_wrap.py") in line and sha256(changed / "cable_wrap.py") in line  # both hashes
    line = one_line_error(derot(["simulate", "--config", "missing/fitted.toml", "--out", "r.csv", "--duration", "2"],
                                work), "simulate")
    assert "missing/fitted.toml" in line and "cable_wrap.py" in line and "no such file" in line
    assert snapshot(work) == before


# --- a campaign sweeps the user's parameter, on a Dask worker --------------------------------------

def test_campaign_sweeps_the_parameter_on_a_worker(work):
    """The LocalCluster's worker is a fresh process: it loads the spec's effect file before planning."""
    import xarray as xr

    (work / "cable.toml").write_text(CAMPAIGN, encoding="utf-8")
    ok(derot(["campaign", "--effect-file", "cable_wrap.py", "cable.toml", "--out", "campaign", "--workers", "1",
              "--no-pictures", "--quiet"], work))
    manifest = json.loads((work / "campaign" / "campaign.json").read_text())
    assert manifest["spec"]["effect_files"] == [{"path": str((work / "cable_wrap.py").resolve()),
                                                 "sha256": sha256(work / "cable_wrap.py")}]
    with xr.open_dataset(work / "campaign" / "results.nc") as ds:
        assert list(ds[f"{NAME}.stiffness"].values) == [0.0, 4.0e6]
        assert ds[f"{NAME}.stiffness"].attrs["units"] == "N m/rad"
        rms = ds["cryostat_rms"].values
    assert rms[1] > rms[0] + 0.05  # arcsec: the cable wrap's torque is seen


# --- bad effect files: one line each, nothing written ----------------------------------------------

def _effect(name: str, body: str = "", parameters: str = '{"k": Param(0.0, "1", "k")}', register: str = "") -> str:
    return ("from jaxsim.effects import Effect, Param, register\n\n\n"
            f"class E(Effect):\n{body or f'    name = {name!r}'}\n    summary = 'x'\n    parameters = {parameters}\n\n\n"
            f"{register or 'register(E())'}\n")


BAD = {
    "syntax.py": "import math\n\nx = (1 +\n",
    "raises.py": "import math\n\nx = math.pi\nraise RuntimeError('boom at import')\n",
    "none.py": "x = 1\n",
    "builtin.py": _effect("backlash"),
    "first.py": _effect("twice"),
    "second.py": _effect("twice"),
    "notparam.py": _effect("notparam", parameters='{"k": 1.0}'),
    "noname.py": _effect("", body="    pass"),
    "effect.txt": EFFECT,
    "mini.toml": CAMPAIGN,
    "config.toml": 'base = "test_stand"\neffect_files = [{ path = "gone.py" }]\n',
}
SIM = ["--out", "run.csv", "--duration", "2"]
CASES = {  # id: (command line, substrings of the error line)
    "missing": (["simulate", "--effect-file", "nothere.py", *SIM], ["nothere.py", "no such effect file"]),
    "not-python": (["simulate", "--effect-file", "effect.txt", *SIM], ["effect.txt", "not a Python file"]),
    "directory": (["simulate", "--effect-file", "sub", *SIM], ["sub", "is a directory"]),
    "syntax": (["simulate", "--effect-file", "syntax.py", *SIM], ["syntax.py", "line 3, column", "syntax error"]),
    "raises": (["simulate", "--effect-file", "raises.py", *SIM], ["raises.py", "line 4", "RuntimeError",
                                                                    "boom at import"]),
    "no-effect": (["simulate", "--effect-file", "none.py", *SIM], ["none.py", "registers no effect"]),
    "builtin-name": (["simulate", "--effect-file", "builtin.py", *SIM],
                     ["builtin.py", "line 10", "'backlash' is already registered", "built-in"]),
    "name-of-another-file": (["simulate", "--effect-file", "first.py", "--effect-file", "second.py", *SIM],
                             ["second.py", "line 10", "'twice' is already registered", "first.py"]),
    "not-a-param": (["simulate", "--effect-file", "notparam.py", *SIM], ["notparam.py", "'k'", "not a Param"]),
    "no-name": (["simulate", "--effect-file", "noname.py", *SIM], ["noname.py", "line 10", "a name"]),
    "fit-syntax": (["fit", "run.csv", "--effect-file", "syntax.py", "--add", NAME, "--out", "f.toml"],
                   ["syntax.py", "line 3"]),
    "campaign-raises": (["campaign", "--effect-file", "raises.py", "mini.toml", "--out", "c", "--devices", "1"],
                        ["raises.py", "line 4", "boom at import"]),
    "config-file-missing": (["simulate", "--config", "config.toml", *SIM], ["config.toml", "gone.py", "no such file"]),
}


@pytest.fixture(scope="module")
def bad_outcomes(tmp_path_factory) -> dict:
    """Each case in a fresh directory holding the bad files, two subprocesses at a time."""
    def run(case):
        root = tmp_path_factory.mktemp(f"bad_{case}")
        for name, text in BAD.items():
            (root / name).write_text(text, encoding="utf-8")
        (root / "sub").mkdir()
        before = snapshot(root)
        proc = derot(CASES[case][0], root, timeout=120)
        return case, proc, before, snapshot(root)

    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        return {case: rest for case, *rest in pool.map(run, CASES)}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_effect_file_is_one_line(bad_outcomes, case):
    proc, before, after = bad_outcomes[case]
    line = one_line_error(proc, CASES[case][0][0])
    for text in CASES[case][1]:
        assert text in line, line
    assert after == before  # nothing written


# --- in this process: the loader, configurations, diagnose's candidates, the workers' check -------

@pytest.fixture(scope="module")
def loaded(tmp_path_factory):
    """The effect file loaded in this process (unloaded after: other tests iterate the registry)."""
    from jaxsim.effects.user_files import load_effect_file, unload_effect_file

    directory = tmp_path_factory.mktemp("in_process")
    path = directory / "cable_wrap.py"
    path.write_text(EFFECT, encoding="utf-8")
    assert load_effect_file(path) == [NAME]
    yield path
    assert unload_effect_file(path) == [NAME]
    from jaxsim.effects import REGISTRY

    assert NAME not in REGISTRY


def test_loading_twice_is_a_no_op_and_a_failed_file_leaves_nothing(loaded, tmp_path):
    from jaxsim.effects import REGISTRY, effect_source, load_effect_file
    from jaxsim.effects.parameters import EffectError

    effect = REGISTRY[NAME]
    assert load_effect_file(loaded) == [NAME] and REGISTRY[NAME] is effect  # not imported again
    assert effect_source(NAME) == (str(loaded.resolve()), sha256(loaded))
    assert effect_source("backlash") is None
    # a file registering a good effect, then a bad one: neither stays
    two = tmp_path / "two.py"
    two.write_text(_effect("good_one") + "\n\n" + _effect("bad_two", parameters='{"k": "x"}').split("\n\n\n", 1)[1],
                   encoding="utf-8")
    names = set(REGISTRY)
    with pytest.raises(EffectError, match=r"two.py: E \('bad_two'\): parameter 'k' is a str"):
        load_effect_file(two)
    assert set(REGISTRY) == names
    assert effect_source("good_one") is None


def test_configuration_effect_files_through_a_base(loaded, tmp_path):
    """A base's effect_files (relative to the base) are loaded for the configuration that builds on it; a
    changed hash names the file and both hashes."""
    from jaxsim.config import ConfigError, load_config

    base = loaded.parent / "base.toml"
    base.write_text(f'base = "test_stand"\neffect_files = [{{ path = "cable_wrap.py", sha256 = "{sha256(loaded)}" }}]\n'
                    f'[effects.{NAME}]\nstiffness = {{ value = 12.0, unit = "N m/rad", source = "estimate" }}\n',
                    encoding="utf-8")
    child = tmp_path / "child.toml"
    child.write_text(f'base = "{base}"\nname = "child"\n', encoding="utf-8")
    config = load_config(child)
    assert config.effect_files == ((str(loaded.resolve()), sha256(loaded)),)
    assert config.effect_overrides() == {NAME: {"stiffness": 12.0}}
    wrong = "0" * 64
    child.write_text(f'base = "test_stand"\neffect_files = [{{ path = "{loaded}", sha256 = "{wrong}" }}]\n',
                     encoding="utf-8")
    with pytest.raises(ConfigError, match=f"changed since the configuration was written.*{sha256(loaded)}.*{wrong}"):
        load_config(child)


def test_a_candidate_of_diagnose(loaded):
    from jaxsim.config import load_config
    from jaxsim.diagnosis.fitting import candidate_effects
    from jaxsim.mechanics import Structure

    config = load_config("test_stand")
    structure = Structure(config.has("transmission"), config.has("support"), config.has("cold_structure"))
    assert NAME in candidate_effects(config, structure)


def test_a_worker_refuses_a_file_other_than_the_clients(loaded, tmp_path):
    import dataclasses

    from jaxsim.campaign.distributed import load_worker_effect_files
    from jaxsim.campaign.spec import CampaignError, CampaignSpec

    load_worker_effect_files(CampaignSpec(effect_files=((str(loaded), sha256(loaded)),)))  # the same: a no-op
    spec = dataclasses.replace(CampaignSpec(), effect_files=((str(loaded), "0" * 64),))
    with pytest.raises(CampaignError, match="differs from the client's"):
        load_worker_effect_files(spec)
    spec = dataclasses.replace(CampaignSpec(), effect_files=((str(tmp_path / "elsewhere.py"), "0" * 64),))
    with pytest.raises(CampaignError, match="elsewhere.py.*cannot be read"):
        load_worker_effect_files(spec)
