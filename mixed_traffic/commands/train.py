"""``mixed-traffic train``, ``reproduce`` and ``plot``: the baselines, the paper's results, figures."""

from __future__ import annotations

import argparse
import errno
import json
import sys
from pathlib import Path

from mixed_traffic.cli import CommandError
from mixed_traffic.commands.values import COUNT, POSITIVE, SEED


def cmd_train(args) -> int:
    from mixed_traffic.learner import CheckpointError, learner_names
    from mixed_traffic.learning.training import RunError, RunInterrupted, train

    if args.agent not in learner_names():
        raise CommandError(f"unknown agent {args.agent!r}; installed learners: {', '.join(learner_names())}")
    options = supervision_options(args)
    try:
        summary = train(
            args.out,
            args.agent,
            scenario=args.scenario,
            epochs=args.epochs,
            seed=args.seed,
            resume=args.resume,
            progress=not args.no_progress,
            eval_every=args.eval_every,
            eval_episodes=args.eval_episodes,
            device=args.device,
            threads=args.threads,
            num_envs=args.num_envs,
            vector_mode=args.vector_mode,
            options=options,
        )
    except RunInterrupted as stopped:
        return _stopped(str(stopped), 128 + stopped.signum)
    except KeyboardInterrupt:
        return _stopped(f"interrupted: {args.out} is as its last checkpoint left it; resume with --resume", 130)
    except (RunError, CheckpointError) as error:
        raise CommandError(str(error)) from None
    except OSError as error:
        raise CommandError(os_error_line(error)) from None
    print(json.dumps(summary, indent=2))
    return 0


SUPERVISED = ("safe-ddqn",)  # the learners the supervision options below are for
DOUBLE_DQN = ("safe-ddqn", "ddqn")  # the learners --n-step, --train-freq and --gradient-steps are for
DOUBLE_DQN_SETTINGS = ("n_step", "train_freq", "gradient_steps")  # their options, from --n-step and the like
SUPERVISOR_SWITCHES = ("braking_margin", "exempt_followers")  # the supervisor's departures from the paper
LEARNER_SWITCHES = ("safe_targets", "skip_still_unsafe", "credit_fallback")  # the learner's


def supervision_options(args) -> dict:
    """The learner options of --supervisor-prediction, --paper-faithful and the departures'
    switches; only what was given, so that the learner's and the scenario's defaults hold otherwise."""
    supervisor = {name: getattr(args, name) for name in SUPERVISOR_SWITCHES if getattr(args, name) is not None}
    if args.supervisor_prediction is not None:
        supervisor["prediction"] = args.supervisor_prediction
    if args.driver_model is not None:
        supervisor["driver_model"] = checked_driver_model(args.driver_model)
    if args.fallback_deceleration is not None:
        supervisor["fallback_deceleration"] = args.fallback_deceleration
    options = {name: getattr(args, name) for name in LEARNER_SWITCHES if getattr(args, name) is not None}
    if args.paper_faithful:
        options["paper_faithful"] = True
    if supervisor:
        options["supervisor"] = supervisor
    for name in DOUBLE_DQN_SETTINGS:  # Double DQN settings, for either learner
        if getattr(args, name) is not None:
            if args.agent not in DOUBLE_DQN:
                flag = "--" + name.replace("_", "-")
                raise CommandError(f"{flag}: only for {', '.join(DOUBLE_DQN)}, not {args.agent!r}")
            options[name] = getattr(args, name)
    supervised = {key: value for key, value in options.items() if key not in DOUBLE_DQN_SETTINGS}
    if supervised and args.agent not in SUPERVISED:
        flags = (
            "supervisor_prediction",
            "driver_model",
            "fallback_deceleration",
            *SUPERVISOR_SWITCHES,
            *LEARNER_SWITCHES,
        )
        named = [name for name in flags if getattr(args, name) is not None] + ["paper_faithful"] * args.paper_faithful
        given = ", ".join("--" + name.replace("_", "-") for name in named)
        raise CommandError(f"{given}: only for a supervised learner ({', '.join(SUPERVISED)}), not {args.agent!r}")
    return options


def checked_driver_model(value: str) -> str:
    """``--driver-model``: table-i, scenario, or a driver profile file that loads (one line if not)."""
    from mixed_traffic.safety import DRIVER_MODELS, resolve_driver_model

    if value not in DRIVER_MODELS:
        try:
            resolve_driver_model(value, None)  # a file: read now, not after the first epochs
        except ValueError as error:
            raise CommandError(f"--driver-model: {error}") from None
    return value


def os_error_line(error: OSError) -> str:
    """A failed read or write as one line: the file, the cause, and the way on."""
    from mixed_traffic.common.fileio import describe

    if error.errno == errno.ENOSPC:
        return f"{describe(error)}: free some space, then run the command again with --resume"
    if error.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
        return f"{describe(error)}: choose a folder this user can write to"
    return describe(error)


def _stopped(line: str, code: int) -> int:
    print(f"mixed-traffic: {line}", file=sys.stderr)
    return code


def require_matplotlib() -> None:
    """Fail before hours of training, not after, when the figures cannot be drawn."""
    import importlib.util

    if importlib.util.find_spec("matplotlib") is None:
        raise CommandError("the figures need matplotlib: pip install 'mixed-traffic[plot]'")


def _variant_groups() -> dict[str, tuple[str, ...]]:
    from mixed_traffic.learning.reproduce import ABLATION, ADDITIONS, AGENTS, DEPARTURES

    return {"ablation": ABLATION, "departures": DEPARTURES, "additions": ADDITIONS, "table4": AGENTS}


VARIANT_GROUPS = _variant_groups()


def cmd_reproduce(args) -> int:
    from mixed_traffic.learning.reproduce import Plan, reproduce, table_markdown

    require_matplotlib()

    plan = Plan.quick() if args.quick else Plan()
    variants = tuple(dict.fromkeys(v for name in args.variants or () for v in VARIANT_GROUPS.get(name, (name,))))
    given = (
        ("epochs", args.epochs),
        ("seeds", tuple(args.seeds) if args.seeds else None),
        ("variants", variants or None),
        ("scenario", args.scenario),
        ("driver_model", checked_driver_model(args.driver_model) if args.driver_model else None),
        ("variant_file", args.variant_file),
    )
    overrides = {k: v for k, v in given if v}
    if args.variant_file and not variants:  # the file's variants, all of them
        from mixed_traffic.learning.reproduce import read_variants

        try:
            overrides["variants"] = tuple(read_variants(args.variant_file))
        except ValueError as error:
            raise CommandError(str(error)) from None
    try:
        if overrides:
            plan = Plan(**{**plan.__dict__, **overrides})
        if "epochs" in overrides and not args.quick:  # keep the paper's schedule in proportion: 1000 of 1500
            plan = Plan(**{**plan.__dict__, "epsilon_decay_epochs": max(1, round(plan.epochs * 2 / 3))})
    except ValueError as error:
        raise CommandError(str(error)) from None
    from mixed_traffic.common.jobs import RayUnavailable
    from mixed_traffic.learner import CheckpointError
    from mixed_traffic.learning.reproduce import Stopped
    from mixed_traffic.learning.training import RunError

    try:
        table = reproduce(args.out, plan, workers=args.workers, progress=not args.no_progress, ray_address=args.ray)
    except (Stopped, KeyboardInterrupt) as stopped:
        code = 128 + stopped.signum if isinstance(stopped, Stopped) else 130
        return _stopped(
            f"stopped: each run in {args.out} keeps its last checkpoint; run the same command to go on", code
        )
    except (RayUnavailable, RunError, CheckpointError) as error:
        raise CommandError(str(error)) from None
    except OSError as error:
        raise CommandError(os_error_line(error)) from None
    print(table_markdown(table))
    print((Path(args.out) / "ablation.md").read_text(encoding="utf-8"))  # the supervisor's ablation, as written
    print(f"figures: {args.out}/fig5_training_return.png, {args.out}/fig6_eval_return.png, {args.out}/ablation.png")
    return 0


def cmd_plot(args) -> int:
    from mixed_traffic.learning.plots import plot_runs

    require_matplotlib()

    try:
        written = plot_runs(args.folders, args.out or args.folders[0])
    except FileNotFoundError as error:
        raise CommandError(str(error)) from None
    for path in written:
        print(path)
    return 0


def register(commands) -> None:
    train = commands.add_parser("train", help="train an ego learner (ddqn = ConvRL, safe-ddqn = SafeRL)")
    train.add_argument("--agent", required=True, help="a registered learner: safe-ddqn, ddqn, ...")
    train.add_argument("--scenario", default="paper-two-lane", help="built-in name or .toml path")
    train.add_argument("--epochs", type=COUNT, default=1500, help="training epochs, one episode each (default: 1500)")
    train.add_argument("--seed", type=SEED, default=0, help="the run's seed (default: 0)")
    train.add_argument("--out", required=True, help="the run folder (records, checkpoints, summary.json)")
    train.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    train.add_argument("--eval-every", type=COUNT, default=50, help="epochs between greedy evaluations")
    train.add_argument("--eval-episodes", type=COUNT, default=3, help="episodes per evaluation")
    train.add_argument("--device", default="cpu", help="cpu (default), cuda, or auto (cuda when available)")
    train.add_argument("--threads", type=COUNT, default=1, help="torch CPU threads (default: 1)")
    train.add_argument(
        "--num-envs",
        type=COUNT,
        default=1,
        help="epochs played at once, in rounds on a vector env (default: 1; --eval-every must be a multiple)",
    )
    train.add_argument(
        "--vector-mode",
        choices=("sync", "async"),
        default="sync",
        help="with --num-envs > 1: sub-envs in this process (sync, default) or one process each (async)",
    )
    from mixed_traffic.safety import PREDICTIONS

    train.add_argument(
        "--supervisor-prediction",
        choices=PREDICTIONS,
        help="safe-ddqn: how the supervisor predicts the MVs' lane changes (default: the scenario's [safety] "
        "prediction, regret)",
    )
    train.add_argument(
        "--driver-model",
        metavar="MODEL",
        help="safe-ddqn: the regret parameters the supervisor assumes for every MV: table-i (the paper's "
        "Table I driver), scenario (the parameters the scenario's MVs share: an oracle of parameters), or "
        "the path of a driver profile file such as drivers fit writes (default: the scenario's [safety] "
        "driver_model, table-i)",
    )
    train.add_argument(
        "--fallback-deceleration",
        type=POSITIVE,
        metavar="A",
        help="safe-ddqn: [m/s^2] how hard the supervisor's fallback (keep lane and brake) brakes, at least "
        "the action's acceleration; 7 is the MVs' emergency braking (default: the action's, 2)",
    )
    train.add_argument(
        "--paper-faithful",
        action="store_true",
        help="safe-ddqn: every departure from the paper off unless switched on below",
    )
    departures = {
        "braking_margin": "the gap to an MV ahead leaves room to brake",
        "exempt_followers": "a follower in the ego's lane is no conflict",
        "safe_targets": "the target's argmax over the actions that can reach the env",
        "skip_still_unsafe": "no unsafe experience where the replacement is unsafe too",
        "credit_fallback": "where every action is unsafe, the proposal stored with the fallback's outcome",
    }
    for name, meaning in departures.items():
        default = "off" if name == "credit_fallback" else "on, off with --paper-faithful"
        train.add_argument(
            "--" + name.replace("_", "-"),
            action=argparse.BooleanOptionalAction,
            help=f"safe-ddqn: {meaning} (default: {default})",
        )
    train.add_argument(
        "--n-step",
        type=COUNT,
        metavar="N",
        help="ddqn, safe-ddqn: rewards of N decisions summed before the target bootstraps "
        "(default: safe-ddqn 10, 1 with --paper-faithful; ddqn 1, the paper's)",
    )
    train.add_argument(
        "--train-freq",
        type=COUNT,
        metavar="N",
        help="ddqn, safe-ddqn: decisions between two updates, stable-baselines3's train_freq (default: 1, the paper's)",
    )
    train.add_argument(
        "--gradient-steps",
        type=COUNT,
        metavar="N",
        help="ddqn, safe-ddqn: mini-batch gradient steps an update, stable-baselines3's gradient_steps (default: 1)",
    )
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    train.set_defaults(func=cmd_train)

    reproduce = commands.add_parser("reproduce", help="train SafeRL and ConvRL over seeds: Table IV, Fig. 5 and 6")
    reproduce.add_argument("--out", required=True, help="folder for the runs, table4.md/json and the figures")
    reproduce.add_argument("--epochs", type=COUNT, help="epochs per run (default: 1500, --quick: 120)")
    reproduce.add_argument("--seeds", type=SEED, nargs="+", help="seeds (default: 0 1 2, --quick: 0)")
    reproduce.add_argument("--quick", action="store_true", help="a short version that finishes in a few minutes")
    from mixed_traffic.learning.reproduce import VARIANTS

    reproduce.add_argument(
        "--variants",
        nargs="+",
        metavar="VARIANT",
        help="what to train: variants by name, or groups (ablation: SafeRL with each prediction, paper-faithful "
        "SafeRL and ConvRL, the default; departures: SafeRL with one departure off each; additions: the "
        "paper-faithful SafeRL, alone and with one departure on each; table4: SafeRL and "
        f"ConvRL). Variants: {', '.join(VARIANTS)}, and those of --variant-file",
    )
    reproduce.add_argument("--scenario", help="built-in name or .toml path (default: paper-two-lane)")
    reproduce.add_argument(
        "--variant-file",
        metavar="TOML",
        help="more variants, as [variants.NAME] tables of a learner and its options (see read_variants); "
        "name them in --variants",
    )
    reproduce.add_argument(
        "--driver-model",
        metavar="MODEL",
        help="the supervised variants' driver model: table-i, scenario (an oracle of parameters; the stored "
        "ablations were made so) or a driver profile file (default: the scenario's, table-i)",
    )
    reproduce.add_argument("--workers", type=COUNT, help="parallel training processes (default: the CPU count)")
    reproduce.add_argument(
        "--ray",
        nargs="?",
        const=True,
        metavar="ADDRESS",
        help='train on Ray (pip install "mixed-traffic[ray]"): a local Ray, or the cluster at ADDRESS',
    )
    reproduce.add_argument("--no-progress", action="store_true", help="no progress bar")
    reproduce.set_defaults(func=cmd_reproduce)

    plot = commands.add_parser("plot", help="Fig. 5 and Fig. 6 from existing run folders")
    plot.add_argument("folders", nargs="+", help="run folders, or folders holding them (a reproduce --out)")
    plot.add_argument("--out", help="where to write the PNGs (default: the first folder)")
    plot.set_defaults(func=cmd_plot)
