"""Train learned friction compensators on the Derotator-v0 environment (docs/rl.md).

    derot rl train --algo diffsim --steps 60 --seed 0 --learning-rate 1e-3 --exposure 2 --compensation lugre \
        --out out/residual.npz
    derot rl train --algo sac --steps 200000 --seed 0 --out out/sac.zip

`derot rl train --help` lists the algorithms, the files written and every option with its unit.
sac, td3 and ppo need the `rl` extra (stable-baselines3 and torch: pip install 'derot[rl]'; the
CPU build: see README); diffsim needs only the core install.
"""

from __future__ import annotations

import shlex
import sys

from ..rl.episode import DIFFSIM_BATCH, DIFFSIM_LEARNING_RATE, EXPOSURE, PRE_ROLL, RATE_HZ, TICKS_PER_STEP
from ..rl.episode import OBSERVATION as _COLUMNS
from . import nonnegative_int, positive_int

NAME = "rl"
HELP = "train learned friction compensators (stable-baselines3 SAC/TD3/PPO, or diffsim through the JAX plant)"
ALGOS = ("sac", "td3", "ppo", "diffsim")

# The environment's defaults come from jaxsim.rl.episode (plain data, so the parser imports no JAX).
OBSERVATION = tuple(c[0] for c in _COLUMNS)  # the observation's column names, in order
STEP_MS = round(TICKS_PER_STEP / RATE_HZ * 1e3, 6)  # ms of plant time per environment step

TRAIN_DESCRIPTION = f"""\
Train one learned friction compensator on the Derotator-v0 environment
(docs/rl.md).

An episode is one field-rotation track of the environment's scenario space
on the micado derotator, drawn evenly from its regimes (stick_slip,
near_zenith, rate_reversal, friction_change, easy_sky; docs/rl.md). The
classical closed loop starts from rest and runs alone for {PRE_ROLL:g} s (the
campaign's pre-roll); then, for --exposure s, the compensator adds a torque to
the classical controller's command once per environment step ({TICKS_PER_STEP} controller
periods = {STEP_MS:g} ms of plant time; the default {EXPOSURE:g} s episode is {EXPOSURE * 1000 / STEP_MS:.0f} steps).
The reward is the requirement's: the cryostat error's rms about its mean and
its PtV over the episode, in units of 2 and 6 arcsec (a privileged signal: the
policy observes only the sensors, the torque command and the reference).

Training scenarios are drawn with campaign seed --scenario-seed (default 1);
seed 0 is kept for the held-out comparison of `derot compensators`.

Algorithms (--algo):
  sac, td3, ppo  stable-baselines3 on the vectorised environment: --envs
                 lanes stepped in one jitted call, MLP [64, 64] (ReLU for
                 sac/td3, tanh for ppo); --steps counts environment steps
                 over all lanes. Needs the rl extra (stable-baselines3 and
                 torch): pip install 'derot[rl]' (the CPU build: README).
                 Writes MODEL.zip, MODEL.json (algorithm, environment,
                 command: what `derot compensators --models MODEL.zip`
                 needs), MODEL.csv (SB3's progress log) and checkpoints
                 MODEL_ckpt/ALGO_N_steps.zip.
  diffsim        a small MLP ({len(OBSERVATION)} -> 32 -> 32 -> 1, tanh) trained by Adam
                 through the differentiable JAX plant (jaxsim.rl.diffsim);
                 --steps counts Adam iterations, each over --envs whole
                 episodes. Core install only, no torch. Writes MODEL.npz
                 (a compensator checkpoint, format in jaxsim/rl/policies.py)
                 and MODEL.csv (loss, gradient norm, validation return per
                 iteration).

Examples:
  derot rl train --algo diffsim --steps 60 --seed 0 --learning-rate 1e-3 \\
      --exposure 2 --validate-every 10 --compensation lugre --out out/residual.npz
  derot rl train --algo sac --steps 200000 --seed 0 --out out/sac.zip
  derot compensators --models out/residual.npz out/sac.zip --n 40
"""


def add_arguments(parser) -> None:
    import argparse

    sub = parser.add_subparsers(dest="rl_command", metavar="SUBCOMMAND", required=True,
                                help="train: train one compensator")
    t = sub.add_parser("train", help="train one compensator", description=TRAIN_DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    t.add_argument("--algo", choices=ALGOS, required=True,
                   help="learner: sac, td3, ppo (stable-baselines3; the rl extra) or diffsim (gradient through "
                        "the JAX plant); see Algorithms above")
    t.add_argument("--steps", type=positive_int, required=True, metavar="N",
                   help=f"sac/td3/ppo: environment steps in all, summed over the lanes (one step = "
                        f"{STEP_MS:g} ms of plant time); diffsim: Adam iterations")
    t.add_argument("--seed", type=nonnegative_int, default=0, metavar="N",
                   help="training seed: network initialisation, exploration, scenario draws (default 0)")
    t.add_argument("--out", required=True, metavar="MODEL",
                   help="output file: MODEL.zip (sac/td3/ppo) or MODEL.npz (diffsim); the files listed above "
                        "are written beside it")
    t.add_argument("--envs", type=positive_int, default=None, metavar="N",
                   help="sac/td3/ppo: environment lanes stepped together (default 16 for sac/td3, 64 for ppo); "
                        f"diffsim: scenarios (whole episodes) per gradient batch (default {DIFFSIM_BATCH})")
    t.add_argument("--scenario-seed", type=nonnegative_int, default=1, metavar="N",
                   help="campaign seed of the training scenarios (default 1; 0, the held-out seed of "
                        "derot compensators, is refused)")
    t.add_argument("--learning-rate", type=float, default=None, metavar="LR",
                   help="optimiser step size, dimensionless (default: SB3's for the algorithm, 3e-4 for sac "
                        "and ppo, 1e-3 for td3; diffsim 3e-3, the start of a cosine decay to 5 %% of it)")
    t.add_argument("--checkpoint-every", type=positive_int, default=None, metavar="N",
                   help="sac/td3/ppo: save a checkpoint every N environment steps, summed over the lanes "
                        "(default --steps / 4); diffsim: unused")
    t.add_argument("--compensation", choices=("none", "lugre"), default="none",
                   help="the controller the compensator adds to: none (classical, default) or lugre (a residual "
                        "on the model-based LuGre friction compensation)")
    t.add_argument("--exposure", type=float, default=EXPOSURE, metavar="S",
                   help=f"episode length, s of plant time after the {PRE_ROLL:g} s classical pre-roll from rest "
                        f"(default {EXPOSURE:g}: {EXPOSURE * 1000 / STEP_MS:.0f} steps)")
    t.add_argument("--validate-every", type=nonnegative_int, default=25, metavar="N",
                   help="diffsim: every N Adam iterations measure the environment return (the real plant) on 64 "
                        "fixed training scenarios and keep the policy of the best median (default 25; 0: off, keep "
                        "the last); "
                        "sac/td3/ppo: unused")
    t.add_argument("--inputs", default=None, metavar="COLS",
                   help="diffsim: the observation columns the network sees, comma-separated without spaces, "
                        "e.g. position_error,omega_ref,alpha_ref (default all: " + ", ".join(OBSERVATION) +
                        "; docs/rl.md); sac/td3/ppo: unused")
    t.add_argument("--loss", choices=("reward", "log"), default="reward",
                   help="diffsim: reward (default), the environment's mean reward; log, log(floor + f) of each "
                        "episode's requirement objective f (docs/rl.md), so every scenario counts by its relative "
                        "change; sac/td3/ppo: unused")
    t.add_argument("--quiet", action="store_true", help="no progress bar (on stderr)")


def run(args) -> int:
    from ..cli import UserError, check_output_file

    if args.rl_command != "train":
        raise UserError(f"unknown rl subcommand {args.rl_command}")
    if args.scenario_seed == 0:
        raise UserError("--scenario-seed 0 is the held-out seed of derot compensators; train on another")
    command = "derot " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:2] == ["rl"] else \
        f"derot rl train --algo {args.algo} --steps {args.steps} --seed {args.seed} --out {args.out}"
    if args.algo == "diffsim":
        if not args.out.endswith(".npz"):
            raise UserError("--algo diffsim saves a compensator checkpoint: --out must end in .npz")
        check_output_file(args.out, "--out", suffix=".npz")
        if args.inputs:
            bad = [c for c in args.inputs.split(",") if c not in OBSERVATION]
            if bad:
                raise UserError(f"--inputs: unknown observation column '{bad[0]}' (columns: {', '.join(OBSERVATION)})")
        from ..rl.diffsim import train_diffsim
        from ..rl.policies import save_policy

        log = args.out[:-4] + ".csv"
        policy = train_diffsim(args.steps, seed=args.seed, batch=args.envs or DIFFSIM_BATCH,
                               learning_rate=args.learning_rate or DIFFSIM_LEARNING_RATE,
                               env_kwargs={"scenario_seed": args.scenario_seed, "compensation": args.compensation,
                                           "exposure": args.exposure}, log_csv=log,
                               validate_every=args.validate_every,
                               inputs=tuple(args.inputs.split(",")) if args.inputs else None,
                               progress=not args.quiet, command=command, loss=args.loss)
        save_policy(args.out, policy)
        tr = policy.meta["training"]
        print(f"diffsim: {args.steps} iterations in {tr['wall_s']} s, loss {tr['first_loss']:.4g} -> "
              f"{tr['final_loss']:.4g}; wrote {args.out} and {log}")
        return 0
    if not args.out.endswith(".zip"):
        raise UserError(f"--algo {args.algo} saves a stable-baselines3 model: --out must end in .zip")
    check_output_file(args.out, "--out", suffix=".zip")
    from ..rl import require_sb3

    require_sb3(f"--algo {args.algo}")  # before JAX starts: the one-line error comes at once
    from ..rl.sb3 import train_sb3

    info = train_sb3(args.algo, args.steps, seed=args.seed, out=args.out, n_envs=args.envs,
                     learning_rate=args.learning_rate, checkpoint_every=args.checkpoint_every,
                     scenario_seed=args.scenario_seed, compensation=args.compensation, exposure=args.exposure,
                     progress=not args.quiet, command=command)
    print(f"{args.algo}: {args.steps} steps in {info['wall_s']} s; wrote {args.out}, {info['log']} and {info['meta']}")
    return 0
