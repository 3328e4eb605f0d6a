"""The drive tool: a person drives one MV in a pygame window, and their decisions are logged.

The person drives the MV stuck behind a slower vehicle (by default the first MV blocked
at the start; framed in yellow) while the ego, holding its lane and speed, and the other MVs, on their
RegretDriver, approach. The camera follows the driven MV, in the middle of the frame (the
MVs' sensing range, 60 m by default, either way), and lines along the lanes show the gaps
its decision depends on, with their metres and the other vehicle's speed: to the leader
(speed ``v_s``), and in each side lane to the nearest vehicle ahead and to the nearest
behind (the regret model's ``d``, its speed ``v_f``); a dashed line reaches as far as the
driver sees when nobody is there. While the ego is out of the frame, an arrow at the edge
says how far away it is. The road runs left to right, the driver's left lane above:

| key | does                                                                      |
|-----|---------------------------------------------------------------------------|
| ↑   | change to the lane above (the driver's left); the change is then held    |
| ↓   | change to the lane below (the driver's right)                            |
| →   | accelerate while held                                                    |
| ←   | brake while held                                                         |
| Esc | stop (the decisions so far are kept)                                     |

With neither → nor ← held, speed follows IDM towards the driver's best speed (as an MV's
would), so the person only has to decide when to change lanes. At every step where the
driven MV is in a decision situation (:func:`mixed_traffic.tools.decisions.situations_of`:
blocked, no change under way) each side lane gives a row: ``C`` if the person started
a change to it at that step, else ``K``. Episodes start varied as in ``drivers
simulate`` and move on once nothing has been decided for a few seconds.

Keys are read from pygame's event queue only (KEYDOWN / KEYUP), so a test can drive
the tool headless with SDL's dummy video driver and ``pygame.event.post``.
"""

from __future__ import annotations

import os
import sys

import numpy as np

from mixed_traffic.common.actions import ACCELERATE, BRAKE, HOLD, action_index
from mixed_traffic.drivers.following import IDMParams, idm_acceleration
from mixed_traffic.drivers.observation import SIDES, MVObs
from mixed_traffic.drivers.regret_driver import lane_change_step
from mixed_traffic.env import render
from mixed_traffic.env.parallel import EGO, MixedTrafficParallelEnv
from mixed_traffic.scenarios import load_scenario
from mixed_traffic.tools.decisions import EGO_HOLD, DecisionLog, first_blocked_mv, situations_of, varied_start

SETTLE = 4.0  # [s] without a decision situation or lane change, after which the next episode starts
BAR = 58  # [px] of instructions and the colours' legend below the road
LEGEND = (  # (colour in render.COLOURS, what it marks), in the bar: the frame's top is left to the gaps
    ("driven", "you"),
    ("ego", "ego"),
    ("mv", "MV"),
    ("crashed", "crashed"),
    ("decision", "a blocked MV's decision"),
    ("gap", "the gaps you decide on (dashed: nobody within sensing range)"),
)


class DriveSession:
    """Episodes of the parallel env in which the keyboard drives the MV ``mv``.

    Call :meth:`step` until it returns False; :attr:`log` holds the decisions.
    ``fps=None`` runs as fast as possible (tests); ``window=False`` draws nothing.
    """

    def __init__(
        self,
        scenario="paper-two-lane",
        mv: str | None = None,
        episodes: int = 5,
        seed: int = 0,
        vary: bool = True,
        fps: float | None = 5.0,
        window: bool = True,
    ):
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        import pygame

        pygame.init()  # the event queue needs the video system, window or not
        self.pygame = pygame
        self.base = load_scenario(scenario)
        self.mv = mv or first_blocked_mv(self.base)
        names = [m.name for m in self.base.mvs]
        if self.mv not in names:
            raise ValueError(
                f"no MV {self.mv!r} to drive in {self.base.name!r}; MVs: {', '.join(names) or 'none'}"
                if self.mv
                else f"no MV is blocked at the start of {self.base.name!r}; name one with mv= (MVs: {', '.join(names)})"
            )
        self.episodes, self.seed, self.vary, self.fps = episodes, seed, vary, fps
        self.log = DecisionLog()
        self.episode = -1
        self.env = None
        self.screen = None
        self.renderer = None
        self.clock = pygame.time.Clock() if fps else None  # fps None or 0: as fast as possible
        self.window = window
        self.held = {"accelerate": False, "brake": False}
        self.stopped = False
        self._next_episode()

    # --- episodes ------------------------------------------------------------------------

    def _next_episode(self) -> bool:
        self.episode += 1
        if self.episode >= self.episodes:
            return False
        rng = np.random.default_rng(self.seed + self.episode)
        scenario = varied_start(self.base, self.mv, rng) if self.vary else self.base
        if self.env is not None:
            self.env.close()
        self.env = MixedTrafficParallelEnv(scenario, infos="full", roster="on_road")
        self.observations, self.infos = self.env.reset(seed=self.seed + self.episode)
        self.target_lane: int | None = None
        self.quiet = 0.0  # [s] since the last decision situation or lane change
        self.draw()
        return True

    def step(self) -> bool:
        """Read the keys, take one decision step; False once every episode is done or Esc."""
        if self.episode >= self.episodes:  # done: another call neither steps nor counts an episode
            return False
        change = self._read_keys()
        if self.stopped:
            return False
        obs = self.observations[self.mv]
        s = self.env.scenario
        lane = int(round(float(obs[MVObs.LANE])))
        decided = False
        if self.target_lane is None:
            situations = situations_of(obs, s.mv_sensing_range)
            for situation in situations:
                self.log.add(
                    situation,
                    change == situation.side,
                    episode=self.episode,
                    mv=self.mv,
                    time=round(self.env.decisions * s.decision_period, 2),
                )
            decided = bool(situations)
            if change is not None and obs[SIDES[change][1]] > 0.5:
                self.target_lane = lane + SIDES[change][0]
        self.observations, _, _, _, self.infos = self.env.step(self._actions(obs, lane))
        changing = self.target_lane is not None
        self.quiet = 0.0 if decided or changing else self.quiet + s.decision_period
        self.draw()
        if not self.env.agents or self.quiet >= SETTLE:
            return self._next_episode()
        return True

    def _actions(self, obs: np.ndarray, lane: int) -> dict[str, int]:
        actions = {
            name: int(self.env.mv_policies[name].act(self.observations[name]))
            for name in self.env.agents
            if name not in (EGO, self.mv)
        }
        actions[EGO] = EGO_HOLD
        actions[self.mv] = action_index(self._lateral(obs, lane), self._longitudinal(obs))
        return actions

    def _lateral(self, obs: np.ndarray, lane: int) -> int:
        lateral, self.target_lane = lane_change_step(obs, lane, self.target_lane)
        return lateral

    def _longitudinal(self, obs: np.ndarray) -> int:
        if self.held["accelerate"] != self.held["brake"]:
            return ACCELERATE if self.held["accelerate"] else BRAKE
        s = self.env.scenario
        gap = float(obs[MVObs.LEADER_GAP])
        wanted = idm_acceleration(
            float(obs[MVObs.SPEED]),
            float(obs[MVObs.BEST_SPEED]),
            None if gap >= s.mv_sensing_range else max(gap, 0.0),
            float(obs[MVObs.LEADER_SPEED]),
            IDMParams(),
        )
        return ACCELERATE if wanted > s.acceleration / 2 else BRAKE if wanted < -s.acceleration / 2 else HOLD

    # --- keyboard and screen ---------------------------------------------------------------

    def _read_keys(self) -> str | None:
        """Update the held keys; the side of a lane change asked for at this step, if any."""
        pg = self.pygame
        change = None
        for event in pg.event.get():
            if event.type == pg.QUIT or (event.type == pg.KEYDOWN and event.key == pg.K_ESCAPE):
                self.stopped = True
            elif event.type in (pg.KEYDOWN, pg.KEYUP):
                down = event.type == pg.KEYDOWN
                if event.key == pg.K_RIGHT:
                    self.held["accelerate"] = down
                elif event.key == pg.K_LEFT:
                    self.held["brake"] = down
                elif down and event.key == pg.K_UP:
                    change = "left"
                elif down and event.key == pg.K_DOWN:
                    change = "right"
        return change

    def frame(self) -> np.ndarray:
        """(height, width, 3) the road as the person sees it, centred on the driven MV."""
        if self.renderer is None:
            self.renderer = render.Renderer(self.base, "rgb_array", self.env.metadata["render_fps"])
        self.renderer.scenario = self.env.scenario  # this episode's draw of the scenario
        snap = self.env.snapshot()
        i = snap.names.index(self.mv)
        view = snap.mv_observations[i - 1]
        s = self.env.scenario
        gaps = render.gap_lines(view, float(snap.x[i]), float(snap.length[i]), s.mv_sensing_range)
        x0, names = self.camera_x0, list(snap.names)
        return self.renderer.draw(self.env.world, self.infos, names, x0=x0, legend=False, focus=i, gaps=gaps)

    @property
    def camera_x0(self) -> float:
        """[m] the road's x at the frame's left edge: the driven MV is in the middle."""
        snap = self.env.snapshot()
        return float(snap.x[snap.names.index(self.mv)]) - render.VIEW_LENGTH / 2

    def draw(self) -> None:
        if not self.window:
            return
        pg = self.pygame
        frame = self.frame()
        if self.screen is None:
            pg.display.set_caption("mixed-traffic drive")
            self.screen = pg.display.set_mode((frame.shape[1], frame.shape[0] + BAR))
            self.font = pg.font.Font(None, 18)
        self.screen.fill((20, 20, 20))
        self.screen.blit(pg.surfarray.make_surface(np.transpose(frame, (1, 0, 2))), (0, 0))
        obs = self.observations[self.mv]
        blocked = bool(situations_of(obs, self.env.scenario.mv_sensing_range)) and self.target_lane is None
        status = "BLOCKED: change lanes?" if blocked else "changing lanes" if self.target_lane is not None else ""
        lines = [
            f"you drive {self.mv!r} at {float(obs[MVObs.SPEED]):.1f} m/s   episode {self.episode + 1}/{self.episodes}"
            f"   decisions logged {len(self.log)}   {status}",
            "up/down: change to the lane above/below   right/left: accelerate/brake   Esc: stop",
        ]
        for i, text in enumerate(lines):
            self.screen.blit(self.font.render(text, True, (235, 235, 235)), (6, frame.shape[0] + 4 + 18 * i))
        self._draw_legend(frame.shape[0] + 4 + 18 * len(lines))
        pg.display.flip()
        if self.clock is not None:
            self.clock.tick(self.fps)

    def _draw_legend(self, top: int) -> None:
        x = 6
        for colour, text in LEGEND:
            self.pygame.draw.rect(self.screen, render.COLOURS[colour], (x, top + 3, 9, 9))
            word = self.font.render(text, True, (235, 235, 235))
            self.screen.blit(word, (x + 13, top))
            x += 13 + word.get_width() + 14

    def close(self) -> None:
        if self.env is not None:
            self.env.close()
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None
        if self.screen is not None:
            self.pygame.display.quit()
            self.screen = None


HEADLESS_DRIVERS = ("offscreen", "dummy")  # SDL video drivers that draw where nobody sees it


def display_problem() -> str | None:
    """Why no window a person can see opens here, or None: SDL finds no display (it then falls
    back to drawing off screen), or was told to draw off screen (``SDL_VIDEODRIVER``)."""
    desktop = any(os.environ.get(name) for name in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER"))
    if not desktop and sys.platform not in ("darwin", "win32"):  # X11 and Wayland say where by these
        return "neither DISPLAY nor WAYLAND_DISPLAY is set"
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    import pygame

    try:
        pygame.display.init()
    except pygame.error as error:
        return str(error)
    driver = pygame.display.get_driver()
    pygame.display.quit()
    if driver in HEADLESS_DRIVERS:
        return f"SDL's video driver is {driver!r}, which shows nothing (is DISPLAY or WAYLAND_DISPLAY set?)"
    return None


def drive(session: DriveSession) -> DecisionLog:
    """Run a session until every episode is done or the person stops; its decisions."""
    try:
        while session.step():
            pass
    finally:
        session.close()
    return session.log
