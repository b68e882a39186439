"""The optional `rl` extra (issue 14, install weight): stable-baselines3 and torch are needed only for
SB3 training (`derot rl train --algo sac|td3|ppo`) and for loading SB3 models (`derot compensators
--models x.zip`). Everything else imports and runs without them, and where they are needed and
missing the command exits 2 with one line naming the extra.

"Missing" is simulated by a finder first on sys.meta_path that raises ModuleNotFoundError for torch and
stable_baselines3 (and their submodules), whether or not they are installed: in a fresh interpreter for
the import checks (this process may have imported torch through other tests), in this process for the
command paths (their cached modules taken out of sys.modules for the test). Not sys.modules[name] = None:
scipy's array-API helpers take any "torch" key of sys.modules for the module and fail on None."""

from __future__ import annotations

import inspect
import re
import sys
import tomllib
from pathlib import Path

import pytest
from fresh_python import WALK_MODULES, fresh_python

from jaxsim.cli import main

ROOT = Path(__file__).resolve().parents[1]
BLOCKED = ("torch", "stable_baselines3")
EXTRA_HINT = "needs stable-baselines3 and torch: pip install 'derot[rl]' (CPU build: see README)"


class NotInstalled:
    """A meta-path finder: `import torch` (and stable_baselines3, and their submodules) raises ModuleNotFoundError."""

    def __init__(self, names=BLOCKED):
        self.names = tuple(names)

    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in self.names:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None


_BLOCK = f"""
import sys
BLOCKED = {BLOCKED!r}
{inspect.getsource(NotInstalled)}
sys.meta_path.insert(0, NotInstalled())
"""


def test_everything_but_sb3_imports_and_runs_without_torch():
    state = fresh_python(_BLOCK + "def stop():\n    return False\n" + WALK_MODULES + """
import json
import jaxsim.cli
from jaxsim.campaign import load_spec, run_campaign  # the campaign driver
from jaxsim.rl.compare import shipped_models
from jaxsim.rl.policies import load_policy
jaxsim.cli.build_parser(complete=True)
policies = [load_policy(p) for p in shipped_models()]  # checkpoints (.npz): numpy and JAX only
import gymnasium
env = gymnasium.make("Derotator-v0", exposure=0.05)  # the gymnasium env itself needs no torch (its steps: JAX;
# reset and step are left out here: 20 s of compiling, tests/test_env.py runs them)
print(json.dumps({"n": len(names), "driver": "jaxsim.campaign.driver" in sys.modules,
                  "policies": [p.meta.get("algo") for p in policies], "obs": list(env.observation_space.shape)}))
""")
    assert state["n"] > 50 and state["driver"]
    assert state["policies"] and all(a == "diffsim" for a in state["policies"])
    assert state["obs"] == [9]  # the sensors and the reference (docs/rl.md)


def test_parser_imports_no_torch_and_rl_help_no_jax():
    state = fresh_python("""
import contextlib, io, json, sys
import jaxsim.cli
parser = jaxsim.cli.build_parser()
with contextlib.redirect_stdout(io.StringIO()) as out, contextlib.suppress(SystemExit):
    parser.parse_args(["rl", "train", "--help"])
rl_help_jax = "jax" in sys.modules
jaxsim.cli.build_parser(complete=True)
print(json.dumps({"rl_help_jax": rl_help_jax, "help": out.getvalue(),
                  "loaded": sorted(m for m in ("torch", "stable_baselines3") if m in sys.modules)}))
""")
    assert state["loaded"] == [], "building the parser imported " + ", ".join(state["loaded"])
    assert not state["rl_help_jax"], "`derot rl train --help` imported JAX (it must answer in well under 1 s)"
    assert "Algorithms (--algo):" in state["help"] and "Examples:" in state["help"]


@pytest.fixture
def no_sb3(monkeypatch):
    """torch and stable-baselines3 unimportable in this process for the test (restored after it)."""
    for name in [m for m in sys.modules if m.split(".")[0] in BLOCKED]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setattr(sys, "meta_path", [NotInstalled(), *sys.meta_path])


@pytest.mark.parametrize("algo", ["sac", "td3", "ppo"])
def test_sb3_training_without_the_extra_is_one_line_exit_2(no_sb3, tmp_path, capsys, algo):
    out = tmp_path / "sub" / f"{algo}.zip"
    assert main(["rl", "train", "--algo", algo, "--steps", "10", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("derot rl") and err.endswith(f": error: --algo {algo} {EXTRA_HINT}\n")
    assert not out.parent.exists(), "nothing is written before the check"


def test_diffsim_training_is_not_refused_without_the_extra(no_sb3, capsys):
    # it gets past the dependency check to its own argument checks
    assert main(["rl", "train", "--algo", "diffsim", "--steps", "1", "--out", "x.zip"]) == 2
    assert "--out must end in .npz" in capsys.readouterr().err


def test_sb3_model_without_the_extra_is_one_line_exit_2(no_sb3, tmp_path, capsys):
    model = tmp_path / "sac.zip"
    model.write_bytes(b"")
    assert main(["compensators", "--models", str(model), "--n", "1", "--devices", "1", "--quiet"]) == 2
    # in-process after other tests started JAX, main may warn that XLA_FLAGS cannot change now: not the error
    err = "".join(line for line in capsys.readouterr().err.splitlines(True) if ": warning: " not in line)
    assert err == f"derot compensators: error: loading {model} (a stable-baselines3 model) {EXTRA_HINT}\n", err


def test_rl_help_step_matches_the_environment():
    """commands/rl.py states the micado controller rate for its help's milliseconds: it must be the config's."""
    from jaxsim.commands import rl as cmd
    from jaxsim.config import load_config
    from jaxsim.rl import core

    assert cmd.RATE_HZ == load_config("micado").value("controller", "rate")  # Hz
    assert cmd.STEP_MS == pytest.approx(core.TICKS_PER_STEP / cmd.RATE_HZ * 1e3)

def test_every_rl_train_option_is_explained():
    parser = main.__globals__["build_parser"]()
    sub = next(a for a in parser._actions if a.dest == "command").choices["rl"].complete()
    train = next(a for a in sub._actions if a.dest == "rl_command").choices["train"]
    for action in train._actions:
        assert action.help and len(action.help) > 15, action.option_strings


def test_extras_and_the_documented_install_commands():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    core_deps = " ".join(meta["dependencies"]).lower()
    assert "torch" not in core_deps and "stable-baselines3" not in core_deps
    rl = [re.split(r"[<>=\[ ]", d)[0].lower() for d in meta["optional-dependencies"]["rl"]]
    assert sorted(rl) == ["stable-baselines3", "torch"]
    readme = (ROOT / "README.md").read_text()
    test_command = ('python3 -m venv .venv && . .venv/bin/activate && pip install torch==2.13.0 -e ".[rl,test]" '
                    '&& ruff check . && pytest')
    assert test_command in readme
    ci = [line for line in (ROOT / ".ci" / "run").read_text().splitlines() if line and not line.startswith("#")]
    assert ci[-1] == test_command, "CI runs exactly the README's test command"
    assert "pip install -e . && derot campaign" in readme
    assert "pip install torch --index-url https://download.pytorch.org/whl/cpu" in readme
    assert "jax[cuda12]" in readme
