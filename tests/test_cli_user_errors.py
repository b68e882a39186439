"""Every user error of every subcommand: exit status 2, one line on stderr (what, where, how to mend),
no traceback, nothing written (issue 14).

Each case runs the installed console script (`derot` beside sys.executable; a few `python -m
jaxsim.cli`) in a subprocess, in a fresh directory holding only the case's input files, and checks:
exit status 2; stderr one line `derot SUB: error: ...` (argparse's usage + error form is accepted
for argparse-level errors) holding the expected text and none of the forbidden; no 'Traceback' in
stdout or stderr; stdout empty; the directory exactly as it was (no output, no partial output, the
inputs unchanged). The subprocesses of the selected cases run in a few threads at once (started by
the first test that needs a result), so the file takes about as long as its slowest cases, not
their sum. A case with a `timeout` is one whose command, left unfixed, starts the work before
refusing: it fails (with that message) rather than running on. No case passes --quiet: an error
found only after the work started shows as the progress printed before it (stderr not one line).
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from jaxsim.cli import COMMANDS

DEROT = Path(sys.executable).parent / "derot"
MODULE = [sys.executable, "-m", "jaxsim.cli"]
REPO = Path(__file__).resolve().parents[1]

# --- input files ---------------------------------------------------------------------------------

RUN = "t,theta,tau_motor\n" + "".join(f"{i * 1e-3:.3f},{1e-3 * i * 1e-3:.9f},0.1\n" for i in range(400))
SHORT = "t,theta,tau_motor\n0,0,0.1\n0.001,1e-6,0.1\n0.002,2e-6,0.1\n"
TEST_STAND = (REPO / "jaxsim" / "configs" / "test_stand.toml").read_text(encoding="utf-8")
TYPO = TEST_STAND.replace("[motor]\ninertia =", "[motor]\ninerta =", 1)
NEGATIVE = TEST_STAND.replace("[load]\ninertia = { value = 325.0", "[load]\ninertia = { value = -325.0", 1)
assert TYPO != TEST_STAND and NEGATIVE != TEST_STAND, "test_stand.toml changed: update TYPO/NEGATIVE"
BAD_TOML = 'name = "x"\n[motor\ninertia = 1\n'
STALE_MANIFEST = ('{"format": "derot-campaign", "format_version": 1, "spec_hash": "stale", '
                  '"spec": {"name": "mini", "n": 32, "lanes": 16}, "chunk_size": 16}\n')

INPUTS = {
    "good.csv": RUN,
    "short.csv": SHORT,
    "nonnumeric.csv": "t,theta\n0,0\n0.001,abc\n",
    "nocolumn.csv": "t,tau_motor\n0,0.1\n0.001,0.1\n",
    "notincreasing.csv": "t,theta\n0,0\n0.001,1e-6\n0.001,2e-6\n",
    "nan.csv": "t,theta\n0,0\n0.001,nan\n",
    "empty.csv": "",
    "bad.toml": BAD_TOML,
    "typo.toml": TYPO,
    "negative.toml": NEGATIVE,
    "section.toml": TEST_STAND.replace("[motor]", "[motr]", 1),
    "basetypo.toml": 'base = "test_stnad"\n',
    "afile": "a plain file where a directory is expected\n",
    "full/keep.txt": "an existing non-empty directory\n",
    "mini.toml": 'name = "mini"\nn = 16\n',
    "campaign_typo.toml": 'name = "typo"\nexposre = 20.0\n',
    "prev/campaign.json": STALE_MANIFEST,
    "rundir/": None,
}


@dataclasses.dataclass(frozen=True)
class Case:
    id: str
    args: tuple[str, ...]
    expect: tuple[str, ...]  # substrings of the error line
    inputs: tuple[str, ...] = ()  # names in INPUTS
    forbid: tuple[str, ...] = ()  # substrings the line must not hold (a raw exception's text)
    module: bool = False  # python -m jaxsim.cli instead of the console script
    timeout: float = 120.0

    @property
    def sub(self) -> str:
        return self.args[0] if self.args and self.args[0] in COMMANDS else ""


def case(id_, args, expect, inputs=(), **kw) -> Case:
    return Case(id_, tuple(args.split()) if isinstance(args, str) else tuple(args),
                (expect,) if isinstance(expect, str) else tuple(expect),
                (inputs,) if isinstance(inputs, str) else tuple(inputs), **kw)


# A command that does not refuse before it starts its work runs into these (s): enough to refuse.
EARLY = 25.0

CASES = [
    # derot itself
    case("derot-unknown-command", "nope", "invalid choice: 'nope'"),
    case("derot-no-command", [], "required"),
    # simulate
    case("simulate-config-unknown-name", "simulate --config nope --out r.csv", "nope: no such configuration"),
    case("simulate-config-name-typo", "simulate --config test-stand --out r.csv", "did you mean 'test_stand'"),
    case("simulate-config-missing-file", "simulate --config missing.toml --out r.csv",
         "missing.toml: no such configuration"),
    case("simulate-config-bad-toml", "simulate --config bad.toml --out r.csv", ("bad.toml", "not valid TOML", "line 2"),
         "bad.toml"),
    case("simulate-config-key-typo", "simulate --config typo.toml --out r.csv",
         ("typo.toml", "motor.inerta", "did you mean 'inertia'"), "typo.toml"),
    case("simulate-config-negative-value", "simulate --config negative.toml --out r.csv",
         ("negative.toml", "load.inertia", "must be > 0"), "negative.toml"),
    case("simulate-duration-negative", "simulate --duration -1 --out r.csv", "--duration must be > 0"),
    case("simulate-duration-not-a-number", "simulate --duration abc --out r.csv", ("--duration", "'abc'")),
    case("simulate-duration-too-long", "simulate --duration 1e9 --out r.csv", ("--duration", "at most")),
    case("simulate-velocity-nan", "simulate --profile constant --velocity nan --out r.csv",
         "--velocity nan: must be a finite number"),
    case("simulate-profile-unknown", "simulate --profile nope --out r.csv", ("--profile", "'nope'")),
    case("simulate-option-not-for-profile", "simulate --profile constant --period 3 --out r.csv",
         "--period does not apply to profile constant"),
    case("simulate-rate-not-a-divisor", "simulate --rate 7 --out r.csv", "must divide the controller rate"),
    case("simulate-seed-out-of-range", "simulate --seed 1180591620717411303424 --out r.csv", ("--seed", "2^63")),
    case("simulate-effect-unknown", "simulate --effect nope --out r.csv", "--effect nope: unknown effect 'nope'"),
    case("simulate-effect-key-twice", "simulate --effect backlash:width=1e-5,width=2e-5 --out r.csv",
         "'width' is given twice"),
    case("simulate-effect-name-typo", "simulate --effect backlsh --out r.csv", "did you mean 'backlash'"),
    case("simulate-effect-parameter-typo", "simulate --effect backlash:widht=1 --out r.csv",
         ("--effect backlash:widht=1", "no parameter 'widht'", "did you mean 'width'")),
    case("simulate-effect-out-of-bounds", "simulate --effect backlash:width=-1 --out r.csv",
         ("--effect backlash:width=-1", "width must be >= 0")),
    case("simulate-effect-non-numeric", "simulate --effect backlash:width=abc --out r.csv", "non-numeric value 'abc'"),
    case("simulate-effect-no-value", "simulate --effect backlash:width --out r.csv", "expected key=value"),
    case("simulate-effect-twice", "simulate --effect backlash --effect backlash:width=1e-5 --out r.csv",
         "--effect backlash given twice"),
    case("simulate-effect-needs-transmission", "simulate --config emps --effect backlash --out r.csv",
         "needs a [transmission]"),
    case("simulate-zenith-limit", "simulate --profile field --dec -24.6 --ha 0 --out r.csv", "zenith limit"),
    case("simulate-out-wrong-extension", "simulate --out r.txt", ("--out r.txt", "must end in .csv")),
    case("simulate-out-sidecar-name", "simulate --out r.json", ("--out r.json", "must end in .csv")),
    case("simulate-out-is-a-directory", "simulate --out rundir", ("--out rundir", "is a directory"), "rundir/"),
    case("simulate-out-under-a-file", "simulate --duration 0.01 --out afile/r.csv",
         ("--out afile/r.csv", "afile is a file"), "afile"),
    case("simulate-out-missing", "simulate", "required: --out"),
    case("simulate-unrecognized-argument", "simulate --out r.csv extra", ("derot simulate", "unrecognized", "extra")),
    case("simulate-python-m-out-under-a-file", "simulate --duration 0.01 --out afile/r.csv", "afile is a file",
         "afile", module=True),
    # trajectory
    case("trajectory-dec-out-of-range", "trajectory --dec -100 --ha -1 --duration 5 --out t.csv",
         "--dec must lie in [-90, 90]"),
    case("trajectory-duration-negative", "trajectory --dec -30 --ha -1 --duration -5 --out t.csv",
         "--duration must be > 0"),
    case("trajectory-rate-zero", "trajectory --dec -30 --ha -1 --duration 5 --rate 0 --out t.csv",
         "--rate must be > 0"),
    case("trajectory-rate-not-a-number", "trajectory --dec -30 --ha -1 --duration 5 --rate abc --out t.csv",
         ("--rate", "'abc'")),
    case("trajectory-dec-missing", "trajectory --ha -1 --duration 5 --out t.csv", "required: --dec"),
    case("trajectory-ha-nan", "trajectory --dec -30 --ha nan --duration 5 --out t.csv", "--ha nan: must be a finite"),
    case("trajectory-too-many-samples", "trajectory --dec -30 --ha -1 --duration 1e12 --out t.csv",
         ("samples", "lower --rate or --duration")),
    case("trajectory-pressure-negative",
         "trajectory --dec -30 --ha -1 --duration 5 --refraction --pressure -5 --out t.csv", "--pressure must be >= 0"),
    case("trajectory-zenith-limit", "trajectory --dec -24.6 --ha 0 --duration 5 --out t.csv", "zenith limit"),
    case("trajectory-below-horizon", "trajectory --dec 80 --ha 12 --duration 5 --out t.csv", "below the horizon"),
    case("trajectory-out-is-a-directory", "trajectory --dec -30 --ha -1 --duration 5 --out rundir",
         ("--out rundir", "is a directory"), "rundir/"),
    case("trajectory-out-under-a-file", "trajectory --dec -30 --ha -1 --duration 5 --out afile/t.csv",
         ("--out afile/t.csv", "afile is a file"), "afile"),
    # reproduce
    case("reproduce-unknown", "reproduce nope", ("invalid choice: 'nope'", "drive-sizing")),
    case("reproduce-out-is-a-file", "reproduce drive-sizing --out afile", ("--out afile", "is a file"), "afile"),
    case("reproduce-out-under-a-file", "reproduce drive-sizing --out afile/figs", ("--out afile/figs", "afile is a file"),
         "afile"),
    case("reproduce-markdown-under-a-file", "reproduce drive-sizing --out figs --markdown afile/r.md",
         ("--markdown afile/r.md", "afile is a file"), "afile"),
    case("reproduce-markdown-wrong-extension", "reproduce drive-sizing --out figs --markdown r.txt",
         ("--markdown r.txt", "must end in .md")),
    case("reproduce-markdown-is-a-directory", "reproduce drive-sizing --out figs --markdown rundir",
         ("--markdown rundir", "is a directory"), "rundir/"),
    # config
    case("config-unknown-action", "config nope", "invalid choice: 'nope'"),
    case("config-no-action", "config", "required"),
    case("config-show-no-name", "config show", "required"),
    case("config-show-unknown-name", "config show nope", ("nope: no such configuration", "test_stand")),
    case("config-show-name-typo", "config show micado2", "did you mean 'micado'"),
    case("config-show-missing-file", "config show ./missing.toml", "missing.toml: no such configuration"),
    case("config-show-directory", "config show rundir", "is a directory", "rundir/"),
    case("config-show-bad-toml", "config show bad.toml", ("bad.toml", "not valid TOML", "line 2"), "bad.toml"),
    case("config-show-key-typo", "config show typo.toml", ("motor.inerta", "did you mean 'inertia'"), "typo.toml"),
    case("config-show-section-typo", "config show section.toml", ("[motr]", "did you mean 'motor'"), "section.toml"),
    case("config-show-base-typo", "config show basetypo.toml", ("base 'test_stnad'", "did you mean 'test_stand'"),
         "basetypo.toml"),
    case("config-show-negative-value", "config show negative.toml", ("load.inertia", "must be > 0"), "negative.toml"),
    case("config-show-not-a-configuration", "config show empty.csv", ("empty.csv", "missing section"), "empty.csv"),
    # effects
    case("effects-unknown", "effects nope", ("unknown effect 'nope'", "backlash")),
    case("effects-name-typo", "effects backlsh", "did you mean 'backlash'"),
    case("effects-unrecognized-argument", "effects backlash extra", ("derot effects", "unrecognized", "extra")),
    # bench
    case("bench-batches-not-integers", "bench --batches x", ("--batches", "'x'")),
    case("bench-batches-zero", "bench --batches 0", ("--batches", "positive")),
    case("bench-ticks-negative", "bench --ticks -1", ("--ticks", "'-1'")),
    case("bench-devices-zero", "bench --devices 0", ("--devices", "'0'")),
    case("bench-dtype-unknown", "bench --dtypes float16 --devices 1", ("--dtypes", "float16", "float64")),
    case("bench-impl-unknown", "bench --impls nope --devices 1", ("--impls", "nope", "numpy-loop")),
    case("bench-seconds-negative", "bench --seconds -1 --devices 1", "--seconds must be"),
    case("bench-error-batch-negative", "bench --error-batch -1 --devices 1", "--error-batch must be >= 0"),
    # demo-data
    case("demo-data-scenario-unknown", "demo-data out --scenario nope", ("--scenario nope", "unknown scenario")),
    case("demo-data-scenario-typo", "demo-data out --scenario backlsh", "did you mean 'backlash'"),
    case("demo-data-effect-unknown", "demo-data out --effect nope", "--effect nope: unknown effect 'nope'"),
    case("demo-data-effect-parameter-typo", "demo-data out --effect backlash:widht=1",
         ("--effect backlash:widht=1", "did you mean 'width'")),
    case("demo-data-effect-and-scenario", "demo-data out --effect backlash --scenario none", "exclude each other"),
    case("demo-data-outdir-is-a-file", "demo-data afile --scenario none", ("afile", "is a file"), "afile"),
    case("demo-data-outdir-under-a-file", "demo-data afile/demo --scenario none", ("afile/demo", "afile is a file"),
         "afile"),
    case("demo-data-outdir-missing", "demo-data", "required: OUTDIR"),
    case("demo-data-seed-not-a-number", "demo-data out --seed x", ("--seed", "'x'")),
    # campaign (jaxsim/commands/campaign.py, jaxsim/campaign/*)
    case("campaign-file-missing", "campaign missing.toml --out o --devices 1", "missing.toml"),
    case("campaign-file-bad-toml", "campaign bad.toml --out o --devices 1", ("bad.toml", "line 2"), "bad.toml"),
    case("campaign-file-key-typo", "campaign campaign_typo.toml --out o --devices 1", "exposre", "campaign_typo.toml"),
    case("campaign-config-unknown", "campaign --config nope --out o --devices 1", "nope: no such configuration"),
    case("campaign-n-zero", "campaign --n 0 --out o", ("--n", "'0'")),
    case("campaign-workers-and-scheduler", "campaign --workers 2 --scheduler tcp://127.0.0.1:9 --out o",
         ("--scheduler", "not allowed with")),
    case("campaign-out-not-empty", "campaign mini.toml --out full --devices 1 --no-pictures", "full",
         ("mini.toml", "full/keep.txt"), timeout=EARLY),
    case("campaign-out-is-a-file", "campaign mini.toml --out afile --devices 1 --no-pictures", "afile",
         ("mini.toml", "afile"), timeout=EARLY),
    case("campaign-out-under-a-file", "campaign mini.toml --out afile/o --devices 1 --no-pictures",
         "afile", ("mini.toml", "afile"), timeout=EARLY),
    case("campaign-resume-missing-directory", "campaign --resume nothing --devices 1", ("nothing", "no campaign")),
    case("campaign-resume-without-directory", "campaign --resume --devices 1", "--resume needs the directory"),
    case("campaign-resume-another-spec", "campaign mini.toml --resume prev --devices 1", "another spec",
         ("mini.toml", "prev/campaign.json"), timeout=EARLY),
    # compensators (jaxsim/commands/compensators.py, jaxsim/rl/compare.py)
    case("compensators-models-missing", "compensators --models nope.npz --n 1 --devices 1", "nope.npz",
         forbid=("Errno",)),
    case("compensators-models-not-a-checkpoint", "compensators --models afile --n 1 --devices 1", "afile", "afile",
         forbid=("pickle",)),
    case("compensators-exposure-negative", "compensators --exposure -1", ("--exposure", "'-1'")),
    case("compensators-n-zero", "compensators --n 0", ("--n", "'0'")),
    case("compensators-out-is-a-file", "compensators --models --n 1 --devices 1 --out afile", "afile", "afile",
         timeout=EARLY),
    # rl (jaxsim/commands/rl.py)
    case("rl-unknown-subcommand", "rl nope", "invalid choice: 'nope'"),
    case("rl-algo-unknown", "rl train --algo nope --steps 1 --out x.npz", ("--algo", "'nope'")),
    case("rl-steps-zero", "rl train --algo diffsim --steps 0 --out x.npz", ("--steps", "'0'")),
    case("rl-diffsim-out-wrong-extension", "rl train --algo diffsim --steps 1 --out x.zip", ".npz"),
    case("rl-sb3-out-wrong-extension", "rl train --algo sac --steps 1 --out x.npz", ".zip"),
    case("rl-scenario-seed-held-out", "rl train --algo diffsim --steps 1 --out x.npz --scenario-seed 0", "held-out"),
    case("rl-out-under-a-file", "rl train --algo diffsim --steps 1 --out afile/x.npz", "afile", "afile",
         timeout=EARLY),
    case("rl-inputs-unknown", "rl train --algo diffsim --steps 1 --out x.npz --inputs nope", "nope",
         timeout=EARLY),
    # compare, diagnose, fit (jaxsim/commands/compare.py, diagnose.py, fit.py, diagnosis_common.py, jaxsim/diagnosis/*)
    case("compare-run-missing", "compare missing.csv --config test_stand", "missing.csv: no such file"),
    case("compare-run-non-numeric", "compare nonnumeric.csv --config test_stand",
         ("nonnumeric.csv:3:2", "non-numeric value 'abc'"), "nonnumeric.csv"),
    case("compare-run-missing-column", "compare nocolumn.csv --config test_stand",
         ("nocolumn.csv:1", "missing required column 'theta'"), "nocolumn.csv"),
    case("compare-run-time-not-increasing", "compare notincreasing.csv --config test_stand",
         ("notincreasing.csv:4:1", "not strictly increasing"), "notincreasing.csv", forbid=("np.float64",)),
    case("compare-run-nan", "compare nan.csv --config test_stand", ("nan.csv:3:2", "NaN"), "nan.csv"),
    case("compare-run-empty", "compare empty.csv --config test_stand", ("empty.csv", "empty file"), "empty.csv"),
    case("compare-run-is-a-directory", "compare rundir --config test_stand", ("rundir", "is a directory"), "rundir/"),
    case("compare-run-too-short", "compare short.csv --config test_stand", "short.csv", "short.csv",
         forbid=("padlen",), timeout=EARLY),
    case("compare-config-unknown", "compare good.csv --config nope", "nope: no such configuration", "good.csv"),
    case("compare-config-not-given", "compare good.csv", "--config", "good.csv"),
    case("compare-plots-is-a-file", "compare good.csv --config test_stand --plots afile", "afile", ("good.csv", "afile"),
         timeout=EARLY),
    case("diagnose-run-nan", "diagnose nan.csv --config test_stand", ("nan.csv:3:2", "NaN"), "nan.csv"),
    case("diagnose-no-run", "diagnose --config test_stand", "required"),
    case("fit-run-nan", "fit nan.csv --config test_stand --out f.toml", ("nan.csv:3:2", "NaN"), "nan.csv"),
    case("fit-add-unknown-effect", "fit good.csv --config test_stand --add nope --out f.toml", "nope", "good.csv",
         timeout=EARLY),
    case("fit-out-under-a-file", "fit good.csv --config test_stand --out afile/f.toml", "afile", ("good.csv", "afile"),
         timeout=EARLY),
    case("fit-out-wrong-extension", "fit good.csv --config test_stand --out f.txt", ".toml", "good.csv",
         timeout=EARLY),
]
assert len({c.id for c in CASES}) == len(CASES), "case ids must be unique"
BY_ID = {c.id: c for c in CASES}


@dataclasses.dataclass
class Outcome:
    returncode: int | None
    stdout: str
    stderr: str
    seconds: float
    before: dict
    after: dict


def _snapshot(root: Path) -> dict:
    """{relative path: bytes (files) or None (directories)} of everything under root."""
    return {p.relative_to(root).as_posix(): (None if p.is_dir() else p.read_bytes())
            for p in sorted(root.rglob("*"))}


def _env() -> dict:
    env = dict(os.environ)
    env.pop("XLA_FLAGS", None)  # as a user starts it: derot sets its own
    env.setdefault("JAX_PLATFORMS", "cpu")
    env["PYTHONUNBUFFERED"] = "1"
    try:
        from shared_data import shared_dir

        env["DEROT_SHARED"] = str(shared_dir())
    except FileNotFoundError:
        pass  # no case reads the shared tree
    return env


def _run(c: Case, root: Path) -> Outcome:
    for name in c.inputs:
        content = INPUTS[name]
        path = root / name
        if content is None:
            path.mkdir(parents=True, exist_ok=True)
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(content, encoding="utf-8")
    before = _snapshot(root)
    command = (MODULE if c.module else [str(DEROT)]) + list(c.args)
    start = time.monotonic()
    try:
        proc = subprocess.run(command, cwd=root, env=_env(), capture_output=True, text=True, timeout=c.timeout)
        returncode, stdout, stderr = proc.returncode, proc.stdout, proc.stderr
    except subprocess.TimeoutExpired as exc:
        def text(x):
            return x.decode(errors="replace") if isinstance(x, bytes) else (x or "")
        returncode, stdout, stderr = None, text(exc.stdout), text(exc.stderr)
    return Outcome(returncode, stdout, stderr, time.monotonic() - start, before, _snapshot(root))


@pytest.fixture(scope="module")
def outcomes(request, tmp_path_factory):
    """Futures of the selected cases' outcomes, all started at once in a few threads."""
    assert DEROT.exists(), f"the derot console script is not installed beside {sys.executable}"
    selected = [item.callspec.params["c"].id for item in request.session.items
                if getattr(item, "originalname", None) == "test_user_error" and item.module.__name__ == __name__
                and hasattr(item, "callspec")]
    workers = max(2, min(4, (os.cpu_count() or 2) + 1))
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=workers)
    # the slow ones first, so that they do not finish the run alone
    order = sorted(selected, key=lambda i: -BY_ID[i].timeout)
    futures = {i: pool.submit(_run, BY_ID[i], tmp_path_factory.mktemp(i)) for i in order}
    yield futures
    pool.shutdown(wait=True, cancel_futures=True)


def _error_line(c: Case, stderr: str) -> str:
    """The one error line of stderr, or an assertion naming what is wrong."""
    lines = [line for line in stderr.splitlines() if line.strip()]
    prefix = re.compile(r"derot( [\w-]+)*: error: " if not c.sub else rf"derot {re.escape(c.sub)}( [\w-]+)?: error: ")
    if len(lines) > 1 and lines[0].startswith("usage:"):  # argparse's own form: usage (wrapped) + the error
        assert all(line.startswith(" ") for line in lines[1:-1]), f"not argparse's usage + error:\n{stderr}"
        lines = lines[-1:]
    assert len(lines) == 1, f"stderr is not one line:\n{stderr}"
    assert prefix.match(lines[0]), f"the line does not start 'derot {c.sub}: error:': {lines[0]}"
    return lines[0]


@pytest.mark.parametrize("c", CASES, ids=[c.id for c in CASES])
def test_user_error(outcomes, c):
    out = outcomes[c.id].result()
    if out.returncode is None:
        pytest.fail(f"derot {' '.join(c.args)}: still running after {c.timeout:g} s: the error is not refused "
                    f"before the work starts\nstderr: {out.stderr[-2000:]}")
    assert "Traceback" not in out.stdout + out.stderr, out.stdout + out.stderr
    assert out.returncode == 2, f"exit status {out.returncode}\nstderr: {out.stderr}"
    line = _error_line(c, out.stderr)
    for text in c.expect:
        assert text in line, f"{text!r} not in the error line: {line}"
    for text in c.forbid:
        assert text not in line, f"{text!r} (an unexplained exception's text) in the error line: {line}"
    assert out.stdout == "", f"an error, but something on stdout: {out.stdout}"
    written = sorted(set(out.after) - set(out.before))
    changed = sorted(k for k in out.before if out.after.get(k, b"gone") != out.before[k])
    assert not written and not changed, f"written: {written}; changed or removed: {changed}"


def test_simulate_profiles_match_the_registry():
    """simulate names its profiles (to parse without JAX): they are jaxsim.profiles.PROFILES (less the
    measured-reference profile jaxsim.diagnosis.tracking registers), options among their parameters."""
    from jaxsim.commands.simulate import PROFILE_OPTIONS
    from jaxsim.diagnosis import tracking
    from jaxsim.profiles import PROFILES

    assert set(PROFILE_OPTIONS) == set(PROFILES) - {tracking.PROFILE}
    for name, options in PROFILE_OPTIONS.items():
        assert set(options) <= set(PROFILES[name][1]), name
