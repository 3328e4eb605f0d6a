"""Top-down rendering with pygame (imported here only, so rendering off costs nothing).

Lanes in grey with dashed markings, the ego blue, MVs green, a crashed vehicle red. A
blocked MV (a slower leader ahead) carries its current decision: an arrow towards the
lane it is changing to, or a bar for "keep" in orange. A dropped lane is grass beyond
its end. The camera follows the ego. A legend of these colours runs along the top right
of every frame (:data:`LEGEND`).
"""

from __future__ import annotations

import math
import os

import numpy as np

from mixed_traffic.scenario import Scenario

PIXELS_PER_METRE = 8
VIEW_LENGTH = 120.0  # [m] of road shown, 30 m behind the ego and 90 m ahead
BEHIND = 30.0  # [m]
MARGIN = 2.0  # [m] shown beyond each road edge
COLOURS = {
    "grass": (70, 110, 70),
    "road": (90, 90, 90),
    "marking": (230, 230, 230),
    "edge": (250, 250, 250),
    "ego": (40, 90, 220),
    "mv": (40, 170, 70),
    "crashed": (220, 40, 40),
    "decision": (255, 160, 0),
    "text": (255, 255, 255),
}


LEGEND = (  # (colour, what it marks), drawn left to right at the top right of a frame
    ("ego", "ego"),
    ("mv", "MV"),
    ("crashed", "crashed"),
    ("decision", "blocked MV's decision: arrow = change lane, bar = keep"),
)


class Renderer:
    def __init__(self, scenario: Scenario, mode: str, fps: int):
        if mode == "rgb_array":
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        import pygame

        self.pygame = pygame
        self.scenario = scenario
        self.mode = mode
        self.fps = fps
        pygame.init()
        self.size = (int(VIEW_LENGTH * PIXELS_PER_METRE), int((scenario.road.width + 2 * MARGIN) * PIXELS_PER_METRE))
        self.surface = pygame.Surface(self.size)
        self.window = pygame.display.set_mode(self.size) if mode == "human" else None
        self.clock = pygame.time.Clock() if mode == "human" else None
        self.font = pygame.font.Font(None, 16)

    def _to_pixels(self, x: float, y: float, x0: float) -> tuple[int, int]:
        """World metres to pixels: x to the right, y (left of the road) upwards."""
        return (
            int(round((x - x0) * PIXELS_PER_METRE)),
            int(round((self.scenario.road.width + MARGIN - y) * PIXELS_PER_METRE)),
        )

    def draw(self, world, infos: dict, names: list[str] | None = None, x0: float | None = None, legend: bool = True):
        """One frame; ``names``: the agent of each world vehicle (default: the ego, then the scenario's MVs).

        ``x0`` [m]: the road's x at the frame's left edge (default: follow the ego); ``legend``:
        whether to draw the legend of the colours.
        """
        pg, road, surface = self.pygame, self.scenario.road, self.surface
        state = world.state()
        x0 = state.x[0] - BEHIND if x0 is None else x0
        surface.fill(COLOURS["grass"])
        top_left = self._to_pixels(x0, road.width, x0)
        pg.draw.rect(surface, COLOURS["road"], (*top_left, self.size[0], int(road.width * PIXELS_PER_METRE)))
        for k in range(road.n_lanes + 1):
            y = k * road.lane_width
            edge = k in (0, road.n_lanes)
            start = math.floor(x0 / 6) * 6
            for x in np.arange(start, x0 + VIEW_LENGTH, 1 if edge else 6):
                pg.draw.line(
                    surface,
                    COLOURS["edge" if edge else "marking"],
                    self._to_pixels(x, y, x0),
                    self._to_pixels(x + (1 if edge else 3), y, x0),
                    2,
                )
        end = self._to_pixels(road.length, 0, x0)[0]
        pg.draw.line(surface, COLOURS["marking"], (end, top_left[1]), (end, self._to_pixels(0, 0, x0)[1]), 3)
        names = names or ["ego", *(mv.name for mv in self.scenario.mvs)]
        for end in road.lane_ends:  # a dropped lane is grass beyond its end
            left, top = self._to_pixels(end.x, (end.lane + 1) * road.lane_width, x0)
            left = max(left, 0)
            height = road.lane_width * PIXELS_PER_METRE
            pg.draw.rect(surface, COLOURS["grass"], (left, top, self.size[0] - left, height))
        for i in range(world.n_vehicles):
            info = infos[names[i]]
            crashed = info["collision"] or info["off_road"]
            colour = COLOURS["crashed"] if crashed else COLOURS["ego" if i == 0 else "mv"]
            pg.draw.polygon(surface, colour, [self._to_pixels(x, y, x0) for x, y in world.corners(i)])
            if i > 0 and info["blocked"]:
                self._draw_decision(state.x[i], state.y[i], info, x0)
        label = f"t = {infos['ego']['time']:.1f} s   v = {infos['ego']['speed']:.1f} m/s"
        surface.blit(self.font.render(label, True, COLOURS["text"]), (4, 4))
        if legend:
            self._draw_legend()
        if self.mode == "human":
            self.window.blit(surface, (0, 0))
            pg.event.pump()
            pg.display.flip()
            self.clock.tick(self.fps)
            return None
        return np.transpose(pg.surfarray.array3d(surface), (1, 0, 2)).copy()

    def _draw_legend(self) -> None:
        """A swatch and a word for each colour of :data:`LEGEND`, right-aligned along the top."""
        pg, surface = self.pygame, self.surface
        words = [(COLOURS[colour], self.font.render(text, True, COLOURS["text"])) for colour, text in LEGEND]
        width = sum(12 + word.get_width() + 10 for _, word in words)
        x = self.size[0] - width - 2
        for colour, word in words:
            pg.draw.rect(surface, colour, (x, 5, 9, 9))
            surface.blit(word, (x + 12, 4))
            x += 12 + word.get_width() + 10

    def _draw_decision(self, x: float, y: float, info: dict, x0: float) -> None:
        """An arrow towards the lane a blocked MV is moving to, or a bar when it keeps."""
        pg, surface, colour = self.pygame, self.surface, COLOURS["decision"]
        cx, cy = self._to_pixels(x, y, x0)
        if info["decision"] == "keep":
            pg.draw.line(surface, colour, (cx - 8, cy), (cx + 8, cy), 3)
            return
        direction = -1 if info["decision"] == "left" else 1  # screen y grows downwards
        tip = cy + 14 * direction
        pg.draw.line(surface, colour, (cx, cy), (cx, tip), 3)
        pg.draw.polygon(surface, colour, [(cx - 5, tip - 5 * direction), (cx + 5, tip - 5 * direction), (cx, tip)])

    def close(self) -> None:
        if self.window is not None:
            self.pygame.display.quit()
        self.window = None
