"""``mixed-traffic scenarios``: list, validate, show and render scenarios; print the format's schema."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from mixed_traffic.commands.values import COUNT, SEED
from mixed_traffic.common.actions import KEEP_LANE
from mixed_traffic.scenarios import ScenarioError, builtin_descriptions, load_scenario, load_template
from mixed_traffic.scenarios.build import build
from mixed_traffic.scenarios.distributions import is_random
from mixed_traffic.scenarios.export import scenario_to_file, to_toml
from mixed_traffic.scenarios.reference import json_schema, reference_markdown

GIF_FPS = 10  # frames per second of an animation (one frame per decision, 0.2 s of traffic)
STRIP_MARGIN = 10.0  # [m] a whole-road picture's strips overlap by this much


def cmd_list(args) -> int:
    entries = builtin_descriptions()
    if args.json:
        print(json.dumps(entries, indent=2))
        return 0
    width = max(len(e["name"]) for e in entries)
    for e in entries:
        print(f"{e['name']:<{width}}  {e['description']}")
    return 0


def cmd_validate(args) -> int:
    """Every problem of each file, exit 1 where any has one; a file that is not there (nor a built-in
    name) is bad input instead: one line, exit 2, before any file is checked."""
    loaded = {}
    for file in args.files:
        try:
            loaded[file] = load_template(file)
        except ScenarioError as error:
            if not Path(file).exists() and not error.source:  # no such file, nor such a built-in name
                raise
            loaded[file] = error
    failed = 0
    for file, template in loaded.items():
        if isinstance(template, ScenarioError):
            error = template
            failed += 1
            for line in error.lines():
                print(line, file=sys.stderr)
            continue
        s = build(template)
        kind = "a randomised family" if template.is_random else "fixed"
        inflow = f", inflow of up to {len(s.inflow_agents)}" if s.inflow else ""
        drawn = any(is_random(mv["count"]) for mv in template.data["mvs"])
        mvs = f"up to {len(s.possible_mv_names)} MVs" if drawn else f"{len(s.mvs)} MVs"
        print(f"{file}: ok ({s.name}: {mvs}{inflow}, {kind})")
    if failed:
        print(f"{failed} of {len(args.files)} files have problems", file=sys.stderr)
    return 1 if failed else 0


def cmd_show(args) -> int:
    scenario = load_scenario(args.scenario)
    values = scenario_to_file(scenario.draw(np.random.default_rng(args.seed)))
    print(json.dumps(values, indent=2) if args.json else to_toml(values), end="\n" if args.json else "")
    return 0


def cmd_render(args) -> int:
    import mixed_traffic
    from mixed_traffic.cli import CommandError

    out = Path(args.out)
    if out.suffix.lower() not in (".png", ".gif"):
        raise CommandError(f"--out must end in .png (the start) or .gif (an episode), got {args.out!r}")
    env = mixed_traffic.parallel_env(args.scenario, render_mode="rgb_array", infos="full", roster="on_road")
    observations, infos = env.reset(seed=args.seed)
    view = args.view or ("road" if out.suffix.lower() == ".png" else "ego")
    frames = [whole_road(env, infos) if view == "road" else env.render()]
    if out.suffix.lower() == ".gif":
        for _ in range(args.max_steps):
            if not env.agents:
                break
            observations, _, _, _, infos = env.step(env.with_mv_actions(observations, ego=KEEP_LANE))
            frames.append(whole_road(env, infos) if view == "road" else env.render())
    env.close()
    write_image(frames, out)
    print(f"{out}: {len(frames)} frame{'s' if len(frames) > 1 else ''} of {env.scenario.name} (seed {args.seed})")
    return 0


def whole_road(env, infos: dict) -> np.ndarray:
    """The whole road as a column of strips, each one ``VIEW_LENGTH`` metres, start at the top."""
    from mixed_traffic.env.render import VIEW_LENGTH, Renderer

    renderer = Renderer(env.scenario, "rgb_array", env.metadata["render_fps"])
    starts = np.arange(-STRIP_MARGIN, env.scenario.road.length + STRIP_MARGIN, VIEW_LENGTH - STRIP_MARGIN)
    strips = [renderer.draw(env.world, infos, env.agents, x0=float(x0), legend=k == 0) for k, x0 in enumerate(starts)]
    return np.concatenate(strips, axis=0)


def write_image(frames: list[np.ndarray], out: Path) -> None:
    """A PNG of the first frame, or a GIF of them all (needs Pillow)."""
    from mixed_traffic.cli import CommandError

    try:
        from PIL import Image
    except ImportError:
        raise CommandError("writing images needs Pillow: pip install pillow") from None
    images = [Image.fromarray(frame) for frame in frames]
    if out.suffix.lower() == ".png":
        images[0].save(out)
        return
    images[0].save(out, save_all=True, append_images=images[1:], duration=int(1000 / GIF_FPS), loop=0)


def cmd_schema(args) -> int:
    print(reference_markdown() if args.markdown else json.dumps(json_schema(), indent=2))
    return 0


def register(commands) -> None:
    group = commands.add_parser("scenarios", help="list, validate, show and render scenarios")
    sub = group.add_subparsers(dest="scenarios_command", required=True, metavar="ACTION")

    p = sub.add_parser("list", help="the built-in scenarios, one line each")
    p.add_argument("--json", action="store_true", help='a JSON list of {"name", "description"} objects')
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("validate", help="check scenario files; report every problem of each")
    p.add_argument("files", nargs="+", metavar="FILE", help="scenario .toml files (or built-in names)")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("show", help="a scenario's values after defaults and one seeded draw")
    p.add_argument("scenario", metavar="NAME", help="built-in name or .toml path")
    p.add_argument("--seed", type=SEED, default=0, help="seed of the draw (default: %(default)s)")
    p.add_argument("--json", action="store_true", help="JSON instead of TOML")
    p.set_defaults(func=cmd_show)

    p = sub.add_parser("render", help="a PNG of the start, or a GIF of one episode (ego keeps its lane)")
    p.add_argument("scenario", metavar="NAME", help="built-in name or .toml path")
    p.add_argument("--out", required=True, metavar="FILE", help="FILE.png or FILE.gif")
    p.add_argument("--seed", type=SEED, default=0, help="seed of the episode (default: %(default)s)")
    p.add_argument("--max-steps", type=COUNT, default=300, help="decisions at most in a GIF (default: %(default)s)")
    p.add_argument(
        "--view",
        choices=["road", "ego"],
        help="the whole road in strips (default for a PNG) or 120 m around the ego (default for a GIF)",
    )
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("schema", help="the JSON Schema of the format (for editors), or its reference in Markdown")
    p.add_argument("--markdown", action="store_true", help="the key reference of docs/scenarios.md")
    p.set_defaults(func=cmd_schema)
