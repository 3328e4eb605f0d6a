"""``mixed-traffic drive``: drive a blocked MV yourself; your lane-change decisions go to a CSV."""

from __future__ import annotations

import numpy as np

from mixed_traffic.cli import CommandError
from mixed_traffic.commands.values import COUNT, SEED, Real


def cmd_drive(args) -> int:
    try:
        import pygame
    except ImportError:
        raise CommandError('the drive tool needs pygame: pip install "mixed-traffic[render]"') from None
    from mixed_traffic.drivers.data import write_decisions
    from mixed_traffic.tools.drive import DriveSession, display_problem, drive

    problem = display_problem()
    if problem:
        raise CommandError(f"drive needs a window to drive in, and none can open here: {problem}")
    try:
        session = DriveSession(
            args.scenario, mv=args.mv, episodes=args.episodes, seed=args.seed, vary=not args.no_vary, fps=args.fps
        )
    except ValueError as error:
        raise CommandError(str(error)) from None
    except pygame.error as error:
        raise CommandError(f"cannot open a window: {error}") from None
    log = drive(session)
    write_decisions(log.data(), args.out, log.extra_columns())
    changes = int(np.sum(log.data().changed)) if len(log) else 0
    print(f"{len(log)} decisions ({changes} lane changes) written to {args.out}")
    return 0


def register(commands) -> None:
    drive = commands.add_parser(
        "drive", help="drive a blocked MV with the arrow keys; your lane-change decisions go to a CSV"
    )
    drive.add_argument("--scenario", default="paper-two-lane", help="built-in name or .toml path")
    drive.add_argument("--out", required=True, help="decision CSV to write (v_s,v_c,v_f,v_b,d,decision)")
    drive.add_argument("--mv", help="the MV to drive (default: the first one blocked at the start)")
    drive.add_argument("--episodes", type=COUNT, default=5, help="episodes to drive (default: %(default)s)")
    drive.add_argument("--seed", type=SEED, default=0, help="episode i uses seed + i for its start")
    drive.add_argument("--no-vary", action="store_true", help="start every episode as the scenario says")
    drive.add_argument("--fps", type=Real(0), default=5.0, help="steps a second, 0: no waiting (default: 5, real time)")
    drive.set_defaults(func=cmd_drive)
