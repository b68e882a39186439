"""Train learned friction compensators on the Derotator-v0 environment (docs/rl.md).

    derot rl train --algo diffsim --steps 150 --seed 0 --out out/diffsim.npz
    derot rl train --algo sac --steps 20000 --seed 0 --out out/sac.zip

--algo sac|td3|ppo: stable-baselines3 on the vectorised environment (--envs lanes in one jitted
call), --steps environment steps, progress bar, checkpoints every --checkpoint-every steps next
to MODEL.zip, a CSV log (MODEL.csv: SB3's progress.csv) and MODEL.json (the algorithm, the
environment, the command). --algo diffsim: a small MLP trained by gradient descent through the
differentiable JAX plant (jaxsim.rl.diffsim), --steps Adam iterations; saved as a compensator
checkpoint (.npz, format in jaxsim/rl/policies.py) with a CSV log beside it. Training scenarios:
the campaign scenario space with seed --scenario-seed (default 1; the held-out comparison uses 0).
"""

from __future__ import annotations

import shlex
import sys

from . import nonnegative_int, positive_int

NAME = "rl"
HELP = "train learned friction compensators (stable-baselines3 SAC/TD3/PPO, or diffsim through the JAX plant)"
ALGOS = ("sac", "td3", "ppo", "diffsim")


def add_arguments(parser) -> None:
    sub = parser.add_subparsers(dest="rl_command", metavar="SUBCOMMAND", required=True,
                                help="train: train one compensator")
    t = sub.add_parser("train", help="train one compensator", description=__doc__)
    t.add_argument("--algo", choices=ALGOS, required=True,
                   help="learner: sac, td3, ppo (stable-baselines3) or diffsim (gradient through the plant)")
    t.add_argument("--steps", type=positive_int, required=True,
                   help="environment steps (SB3; one step = 5 ms of plant time by default) or Adam iterations "
                        "(diffsim)")
    t.add_argument("--seed", type=nonnegative_int, default=0, help="training seed (networks, scenario draws; default 0)")
    t.add_argument("--out", required=True, help="output model: MODEL.zip (SB3) or MODEL.npz (diffsim)")
    t.add_argument("--envs", type=positive_int, default=None,
                   help="environment lanes stepped together (SB3; default 16 for sac/td3, 64 for ppo) or "
                        "scenarios per gradient batch (diffsim; default 16)")
    t.add_argument("--scenario-seed", type=nonnegative_int, default=1,
                   help="campaign seed of the training scenarios (default 1; must differ from the held-out seed 0)")
    t.add_argument("--learning-rate", type=float, default=None,
                   help="learning rate (default: SB3's for the algorithm; diffsim 3e-3)")
    t.add_argument("--checkpoint-every", type=positive_int, default=None,
                   help="SB3: save a checkpoint every this many environment steps (default steps / 4); "
                        "diffsim: unused")
    t.add_argument("--compensation", choices=("none", "lugre"), default="none",
                   help="the controller the compensator adds to: none (classical, default) or lugre (a residual "
                        "on the model-based LuGre compensation)")
    from ..rl.core import EXPOSURE, TICKS_PER_STEP

    t.add_argument("--exposure", type=float, default=EXPOSURE,
                   help=f"s of episode from rest (default {EXPOSURE:g}: steps of {TICKS_PER_STEP} controller periods)")
    t.add_argument("--validate-every", type=nonnegative_int, default=25,
                   help="diffsim: measure the environment return on 32 fixed training scenarios every this many "
                        "iterations and keep the best policy (default 25; 0: off, the last policy)")
    t.add_argument("--inputs", default=None,
                   help="diffsim: comma-separated observation columns the network sees (default all; names in "
                        "jaxsim.rl.core.OBSERVATION, e.g. position_error,omega_ref,alpha_ref,sin_theta,cos_theta)")
    t.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args) -> int:
    from ..cli import UserError

    if args.rl_command != "train":
        raise UserError(f"unknown rl subcommand {args.rl_command}")
    if args.scenario_seed == 0:
        raise UserError("--scenario-seed 0 is the held-out seed of derot compensators; train on another")
    command = "derot " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:2] == ["rl"] else \
        f"derot rl train --algo {args.algo} --steps {args.steps} --seed {args.seed} --out {args.out}"
    if args.algo == "diffsim":
        if not args.out.endswith(".npz"):
            raise UserError("--algo diffsim saves a compensator checkpoint: --out must end in .npz")
        from ..rl.diffsim import train_diffsim
        from ..rl.policies import save_policy

        log = args.out[:-4] + ".csv"
        policy = train_diffsim(args.steps, seed=args.seed, batch=args.envs or 16,
                               learning_rate=args.learning_rate or 3e-3,
                               env_kwargs={"scenario_seed": args.scenario_seed, "compensation": args.compensation,
                                           "exposure": args.exposure}, log_csv=log,
                               validate_every=args.validate_every,
                               inputs=tuple(args.inputs.split(",")) if args.inputs else None,
                               progress=not args.quiet, command=command)
        save_policy(args.out, policy)
        tr = policy.meta["training"]
        print(f"diffsim: {args.steps} iterations in {tr['wall_s']} s, loss {tr['first_loss']:.4g} -> "
              f"{tr['final_loss']:.4g}; wrote {args.out} and {log}")
        return 0
    if not args.out.endswith(".zip"):
        raise UserError(f"--algo {args.algo} saves a stable-baselines3 model: --out must end in .zip")
    from ..rl.sb3 import train_sb3

    info = train_sb3(args.algo, args.steps, seed=args.seed, out=args.out, n_envs=args.envs,
                     learning_rate=args.learning_rate, checkpoint_every=args.checkpoint_every,
                     scenario_seed=args.scenario_seed, compensation=args.compensation, exposure=args.exposure,
                     progress=not args.quiet, command=command)
    print(f"{args.algo}: {args.steps} steps in {info['wall_s']} s; wrote {args.out}, {info['log']} and {info['meta']}")
    return 0
