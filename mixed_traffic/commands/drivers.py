"""``mixed-traffic drivers``: fit regret parameters to decisions, simulate decisions, plot a driver.

mixed-traffic drivers fit DATA.csv [--out profile.toml] [--json result.json]
mixed-traffic drivers simulate --profile NAME|FILE --scenario NAME --episodes N --out DATA.csv [--noise K]
mixed-traffic drivers plot PROFILE [PROFILE ...] --out FILE.png [--v-s 5.56 --v-b 12.5]
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from mixed_traffic.cli import CommandError
from mixed_traffic.commands.values import COUNT, POSITIVE, SEED, Real, Whole
from mixed_traffic.common.fileio import atomic_write, atomic_write_text
from mixed_traffic.drivers.data import DecisionDataError, read_decisions, write_decisions
from mixed_traffic.drivers.decision import MAX_K, DecisionRule
from mixed_traffic.scenarios import ScenarioError
from mixed_traffic.scenarios.profile import DriverProfile, ProfileError, load_profile, save_profile


def cmd_fit(args) -> int:
    from tqdm import tqdm

    from mixed_traffic.drivers.fit import CV_STARTS, fit

    try:
        data = read_decisions(args.data)
    except DecisionDataError as error:
        raise CommandError(str(error)) from None
    if len(data) == 0:
        raise CommandError(f"{args.data}: no decisions to fit")
    cross_validated = args.folds >= 2 and len(data) >= 2 * args.folds
    runs = args.starts + (args.folds * min(CV_STARTS, args.starts) if cross_validated else 0)
    with tqdm(total=runs, desc="fitting", unit="run", disable=args.quiet) as bar:
        result = fit(data, starts=args.starts, folds=args.folds, seed=args.seed, progress=bar.update)
    print(fit_summary(result))
    if args.json:
        atomic_write_text(args.json, json.dumps({"data": str(args.data), **result.to_dict()}, indent=2) + "\n")
    if args.out:
        name = args.name or Path(args.out).stem
        description = f"Fitted to {result.n} decisions in {Path(args.data).name} (accuracy {result.accuracy:.2%})."
        decision = DecisionRule("logit", min(result.k, MAX_K))  # decides as it was fitted: sigmoid(k e_ck)
        profile = DriverProfile(name, result.params, description, decision=decision)
        save_profile(profile, args.out, extra_toml=result.fit_toml())
    return 0


def fit_summary(result) -> str:
    held = "n/a" if math.isnan(result.heldout_accuracy) else f"{result.heldout_accuracy:.2%} ({result.folds}-fold)"
    lines = [
        f"decisions {result.n}  (C {result.change_share:.1%})",
        f"accuracy {result.accuracy:.2%}  held-out {held}  log-likelihood {result.log_likelihood:.2f}",
        f"{'parameter':<10}{'value':>12}{'std err':>12}  identified",
    ]
    for name, ident in result.identification.items():
        se = "at bound" if ident.at_bound else f"{ident.se:.4g}"
        lines.append(f"{name:<10}{ident.value:>12.5g}{se:>12}  {'yes' if ident.identified else 'no'}")
    return "\n".join(lines)


def cmd_simulate(args) -> int:
    from tqdm import tqdm

    from mixed_traffic.tools.decisions import sample_decisions, simulate_decisions

    profile = _load_profile(args.profile)
    try:
        if args.sample is not None:
            data = sample_decisions(profile.params, args.scenario, args.sample, args.noise, args.seed)
            extra = None
        else:
            with tqdm(total=args.episodes, desc="simulating", unit="episode", disable=args.quiet) as bar:
                log = simulate_decisions(
                    profile.params,
                    args.scenario,
                    args.episodes,
                    args.noise,
                    args.seed,
                    time_limit=args.time_limit,
                    progress=bar.update,
                )
            data, extra = log.data(), log.extra_columns()
    except ScenarioError:
        raise
    except ValueError as error:
        raise CommandError(str(error)) from None
    write_decisions(data, args.out, extra)
    print(f"{len(data)} decisions ({int(np.sum(data.changed))} C) written to {args.out}")
    return 0


def cmd_plot(args) -> int:
    profiles = [_load_profile(p) for p in args.profiles]
    v_c = args.v_s if args.v_c is None else args.v_c
    if not args.v_f_max > v_c:
        raise CommandError(f"--v-f-max ({args.v_f_max}) must exceed v_c ({v_c})")
    figure = boundary_figure(profiles, args.v_s, v_c, args.v_b, args.v_f_max, args.d_max)
    out = Path(args.out)
    file_format = out.suffix.lstrip(".") or "png"
    atomic_write(out, lambda handle: figure.savefig(handle, format=file_format, dpi=120), sync=False)
    print(f"decision boundaries of {', '.join(p.name for p in profiles)} written to {out}")
    return 0


def boundary_figure(profiles: list[DriverProfile], v_s: float, v_c: float, v_b: float, v_f_max: float, d_max: float):
    """A figure of each profile's decision boundary d*(v_f): change above the line, keep below."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from mixed_traffic.drivers.boundary import decision_boundary

    v_f = np.linspace(v_c, v_f_max, 400)
    figure = Figure(figsize=(7, 4.5))
    axes = figure.subplots()
    for profile in profiles:
        d_star = np.minimum(decision_boundary(profile.params, v_s, v_c, v_f, v_b), d_max)
        axes.plot(v_f, d_star, label=profile.name)
        if len(profiles) == 1:
            axes.fill_between(v_f, d_star, d_max, alpha=0.15, label="change (C)")
            axes.fill_between(v_f, 0, d_star, alpha=0.15, color="grey", label="keep (K)")
    axes.set_xlim(v_c, v_f_max)
    axes.set_ylim(0, d_max)
    axes.set_xlabel("speed of the vehicle approaching in the target lane, v_f [m/s]")
    axes.set_ylabel("gap to it, d [m]")
    axes.set_title(f"Lane-change boundary: change above the line (v_s = {v_s:g}, v_c = {v_c:g}, v_b = {v_b:g} m/s)")
    axes.title.set_fontsize(9)
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8, loc="upper left")
    figure.tight_layout()
    return figure


def _load_profile(name: str) -> DriverProfile:
    try:
        return load_profile(name)
    except ProfileError as error:
        raise CommandError(str(error)) from None


def register(commands) -> None:
    drivers = commands.add_parser("drivers", help="fit regret parameters to decisions, simulate decisions, plot")
    sub = drivers.add_subparsers(dest="drivers_command", required=True, metavar="SUBCOMMAND")

    fit = sub.add_parser("fit", help="fit a driver's regret parameters to a decision CSV (maximum likelihood)")
    fit.add_argument("data", help="decision CSV: v_s,v_c,v_f,v_b,d,decision")
    fit.add_argument("--out", help="write the fitted driver profile (TOML) here")
    fit.add_argument("--json", help="write the fit result (params, accuracy, n, standard errors) as JSON here")
    fit.add_argument("--name", help="the profile's name (default: the --out file's stem)")
    fit.add_argument("--starts", type=COUNT, default=6, help="optimiser starts (default: %(default)s)")
    fit.add_argument(
        "--folds", type=Whole(0), default=5, help="cross-validation folds, 0 for none (default: %(default)s)"
    )
    fit.add_argument("--seed", type=SEED, default=0, help="seed of the random starts and folds")
    fit.add_argument("--quiet", action="store_true", help="no progress bar")
    fit.set_defaults(func=cmd_fit)

    sim = sub.add_parser("simulate", help="log the decisions of simulated drivers with a profile")
    sim.add_argument("--profile", default="pilot-subject", help="built-in profile name or .toml path")
    sim.add_argument("--scenario", default="paper-two-lane", help="built-in name or .toml path (default: %(default)s)")
    sim.add_argument("--episodes", type=COUNT, default=100, help="episodes to play (default: %(default)s)")
    sim.add_argument("--out", required=True, help="decision CSV to write")
    sim.add_argument("--noise", type=Real(0), help="decide C with probability sigmoid(K * e_ck) (default: no noise)")
    sim.add_argument("--seed", type=SEED, default=0, help="episode i uses seed + i")
    sim.add_argument("--time-limit", type=POSITIVE, help="[s] shorten each episode (default: the scenario's)")
    sim.add_argument(
        "--sample",
        type=COUNT,
        metavar="N",
        help="instead of playing episodes, draw N situations from the scenario's ranges",
    )
    sim.add_argument("--quiet", action="store_true", help="no progress bar")
    sim.set_defaults(func=cmd_simulate)

    plot = sub.add_parser("plot", help="plot the decision boundary of one or several profiles")
    plot.add_argument("profiles", nargs="+", metavar="PROFILE", help="built-in profile names or .toml paths")
    plot.add_argument("--out", required=True, help="image to write (.png, .pdf, .svg)")
    plot.add_argument("--v-s", type=Real(0), default=5.56, help="[m/s] leader's speed (default: %(default)s)")
    plot.add_argument("--v-b", type=POSITIVE, default=12.5, help="[m/s] driver's best speed (default: %(default)s)")
    plot.add_argument("--v-c", type=Real(0), help="[m/s] driver's own speed (default: v_s)")
    plot.add_argument("--v-f-max", type=POSITIVE, default=16.67, help="[m/s] right end of the v_f axis")
    plot.add_argument("--d-max", type=POSITIVE, default=60.0, help="[m] top of the gap axis (default: %(default)s)")
    plot.set_defaults(func=cmd_plot)
