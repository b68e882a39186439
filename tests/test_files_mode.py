"""Files derot writes get the user's umask, like any tool's: 0o666 less the umask (atomic writes go through
mkstemp, whose temporary files are 0o600 until jaxsim.files sets the mode)."""

import os
import stat
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

WRITE_ALL = """
import sys
from pathlib import Path
import numpy as np
from jaxsim.files import atomic_write, write_json
from jaxsim.measurement import write_run
from jaxsim.diagnosis.configio import write_fitted_config
out = Path(sys.argv[1])
write_run(out / "run.csv", {"t": np.arange(3.0), "theta": np.zeros(3)}, {"config": "test_stand"})
write_fitted_config(out / "fitted.toml", Path("jaxsim/configs/test_stand.toml").read_text())
write_json(out / "summary.json", {"a": 1})
atomic_write(out / "blob.bin", lambda tmp: tmp.write_bytes(b"x"))
"""


def _modes(tmp_path, umask):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    code = f"import os; os.umask({umask:#o})\n" + WRITE_ALL  # before jaxsim.files reads it at import
    subprocess.run([sys.executable, "-c", code, str(tmp_path)], check=True, env=env, timeout=120, cwd=ROOT)
    return {p.name: stat.S_IMODE(p.stat().st_mode) for p in tmp_path.iterdir()}


def test_written_files_follow_the_umask(tmp_path):
    for umask, expected in ((0o022, 0o644), (0o027, 0o640)):
        d = tmp_path / f"u{umask:o}"
        d.mkdir()
        modes = _modes(d, umask)
        assert set(modes) == {"run.csv", "run.json", "fitted.toml", "summary.json", "blob.bin"}
        assert set(modes.values()) == {expected}, modes
