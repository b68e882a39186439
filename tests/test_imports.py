"""Imports without side effects (jaxsim.runtime): importing derot computes nothing on a device.

Each check runs in a fresh Python process (this one has JAX started by the other tests)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from fresh_python import WALK_MODULES, fresh_python

ROOT = Path(__file__).resolve().parents[1]


_STATE = """
import json, os, sys
def backend():
    if "jax" not in sys.modules:
        return False
    from jax._src import xla_bridge
    return xla_bridge.backends_are_initialized()
def x64():
    return bool(sys.modules["jax"].config.jax_enable_x64) if "jax" in sys.modules else False
"""


def test_cli_parser_imports_no_jax():
    state = fresh_python(_STATE + """
import jaxsim, jaxsim.cli
jaxsim.cli.build_parser().parse_args(["campaign", "--n", "64"])
print(json.dumps({"jax": "jax" in sys.modules, "backend": backend(), "xla_flags": os.environ.get("XLA_FLAGS")}))
""")
    assert state == {"jax": False, "backend": False, "xla_flags": None}


def test_every_command_parser_starts_no_backend():
    # Every command's options and help, sub-subcommands included: no JAX, no heavy library imported, so that
    # `derot X --help` answers at once (a JAX import alone takes ~1 s).
    state = fresh_python(_STATE + """
import argparse
import jaxsim.cli
def walk(p):
    p.format_help()
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            for q in a.choices.values():
                walk(q)
walk(jaxsim.cli.build_parser(complete=True))
heavy = sorted(m for m in ("jax", "torch", "stable_baselines3", "xarray", "scipy", "matplotlib", "dask")
               if m in sys.modules)
print(json.dumps({"backend": backend(), "x64": x64(), "xla_flags": os.environ.get("XLA_FLAGS"), "heavy": heavy}))
""")
    assert state == {"backend": False, "x64": False, "xla_flags": None, "heavy": []}


def test_importing_every_module_starts_no_backend_and_leaves_jax_settings():
    state = fresh_python(_STATE + "stop = backend\n" + WALK_MODULES + """
print(json.dumps({"last": names[-1], "n": len(names), "backend": backend(), "x64": x64(),
                  "xla_flags": os.environ.get("XLA_FLAGS")}))
""")
    assert state["n"] > 50
    assert not state["backend"], f"importing {state['last']} started the JAX backend"
    assert not state["x64"], "an import switched float64 on"
    assert state["xla_flags"] is None


def test_float64_for_library_users():
    # Documented path: make_model switches float64 on; jaxsim.enable_x64() does it explicitly.
    state = fresh_python(_STATE + """
import jaxsim
from jaxsim.config import load_config
from jaxsim.model import make_model
before = x64()
model, params = make_model(load_config("test_stand"))
print(json.dumps({"before": before, "after": x64(), "dtype": str(params["controller"]["rate"].dtype)}))
""")
    assert state == {"before": False, "after": True, "dtype": "float64"}


def test_runtime_flags_keep_the_users():
    from jaxsim import runtime

    assert runtime.xla_flags(1, "") == " ".join(runtime.CPU_CODEGEN_FLAGS)
    assert runtime.xla_flags(4, "").split()[0] == "--xla_force_host_platform_device_count=4"
    mine = "--xla_force_host_platform_device_count=3 --xla_cpu_prefer_vector_width=256"
    flags = runtime.xla_flags(2, mine).split()
    assert flags[:2] == mine.split() and "--xla_force_host_platform_device_count=2" not in flags
    assert "--xla_cpu_experimental_ynn_fusion_type=" in flags
    assert runtime.without_device_count(mine) == "--xla_cpu_prefer_vector_width=256"


def test_main_sets_the_command_devices_before_jax_starts():
    # `derot campaign --devices 2` in a fresh process: XLA_FLAGS set before the backend starts, no restart.
    state = fresh_python(_STATE + """
import jaxsim.cli
from jaxsim.commands import campaign
seen = {}
def run(args):
    import jax
    seen.update(devices=len(jax.devices()), x64=x64(), pid=os.getpid(), xla_flags=os.environ["XLA_FLAGS"])
    return 0
campaign.run = run
rc = jaxsim.cli.main(["campaign", "--devices", "2"])
print(json.dumps({"rc": rc, **seen}))
""")
    assert state["rc"] == 0 and state["devices"] == 2 and state["x64"]
    assert "--xla_force_host_platform_device_count=2" in state["xla_flags"]


def _derot() -> list[str]:
    script = Path(sys.executable).with_name("derot")
    assert script.exists(), f"the derot console script is not installed beside {sys.executable}"
    return [str(script)]


@pytest.mark.parametrize("command", [None, [sys.executable, "-m", "jaxsim.cli"]], ids=["derot", "python-m"])
def test_a_campaign_file_typo_is_one_line_without_traceback(tmp_path, command):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "typo"\nexposre = 20.0\n', encoding="utf-8")
    env = dict(os.environ)
    env.pop("XLA_FLAGS", None)
    proc = subprocess.run([*(command or _derot()), "campaign", str(bad), "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("derot campaign: error:") and "exposre" in lines[0], proc.stderr
    assert not (tmp_path / "out").exists()


def test_derot_help():
    proc = subprocess.run([*_derot(), "--help"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "campaign" in proc.stdout and "simulate" in proc.stdout
