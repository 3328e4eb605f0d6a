"""Top-down rendering with pygame (imported here only, so rendering off costs nothing).

Lanes in grey with dashed markings, the ego blue, MVs green, a crashed vehicle red. A
blocked MV (a slower leader ahead) carries its current decision: an arrow towards the
lane it is changing to, or a bar for "keep" in orange. A dropped lane is grass beyond
its end. The camera follows the ego unless told where the frame starts. A legend of these
colours runs along the top right of every frame (:data:`LEGEND`).

A *focus* vehicle (the MV a person drives in the drive tool) is framed in yellow, and the
gaps its driver reads (:func:`gap_lines`: its leader's, and in each side lane the nearest
vehicle's ahead and behind) are drawn as lines along the lanes with their metres; while the
ego is outside the frame, an arrow at the edge says how far away it is.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mixed_traffic.drivers.observation import CROSSING, SIDES, MVObs
from mixed_traffic.drivers.regret_driver import observed_range
from mixed_traffic.scenarios import Scenario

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
    "driven": (255, 220, 0),
    "gap": (120, 230, 255),
    "text": (255, 255, 255),
    "label": (30, 30, 30),
}
FOCUS_LEGEND = ("driven", "you drive; lines: the gaps you decide on")  # added when a vehicle is in focus


LEGEND = (  # (colour, what it marks), drawn left to right at the top right of a frame
    ("ego", "ego"),
    ("mv", "MV"),
    ("crashed", "crashed"),
    ("decision", "blocked MV's decision: arrow = change lane, bar = keep"),
)


@dataclass(frozen=True)
class GapLine:
    """A gap a driver reads, drawn along the centre of ``lane`` from ``x_from`` to ``x_to`` [m]."""

    lane: int
    x_from: float  # [m] the driver's bumper
    x_to: float  # [m] the other vehicle's bumper (or the end of the sensing range)
    label: str
    seen: bool  # False: nobody within sensing range; the line runs to the range's end
    label_edge: int = 0  # where the label goes: +1 the lane's left edge, -1 its right, 0 on the line


def gap_lines(view, x: float, length: float, sensing_range: float) -> list[GapLine]:
    """The gaps in an MV's driver view (layout :class:`MVObs`), placed on the road.

    ``x`` [m], ``length`` [m]: the MV's centre and length. One line for the leader in its
    own lane, and in each side lane that exists one to the nearest vehicle ahead and one to
    the nearest behind (the rear gap is the regret model's ``d``, its vehicle's speed
    ``v_f``). Someone alongside (a negative gap) gives a zero-length line labelled so.
    A vehicle ahead one lane further that is moving into a side lane (the crossing fields
    the driver's guard reads) gets a line in its lane, drawn only while there is one.
    A side lane's labels sit on its far edge, between the lanes' vehicles, where they hide
    nobody; the own lane's on its line where it fits between the bumpers.
    """
    lane = int(round(float(view[MVObs.LANE])))
    front, rear = x + length / 2, x - length / 2
    lines = [_gap_line(lane, front, +1, view[MVObs.LEADER_GAP], view[MVObs.LEADER_SPEED], sensing_range, "v_s")]
    for side, (step, exists, rear_gap, rear_speed, front_gap, front_speed) in SIDES.items():
        if view[exists] < 0.5:
            continue
        for bumper, direction, gap, speed, names in (
            (front, +1, view[front_gap], view[front_speed], ("v", "")),
            (rear, -1, view[rear_gap], view[rear_speed], ("v_f", "d ")),
        ):
            line = _gap_line(lane + step, bumper, direction, gap, speed, sensing_range, *names)
            lines.append(dataclasses.replace(line, label_edge=step))
        crossing_gap, crossing_speed = CROSSING[side]
        if view[crossing_gap] < observed_range(sensing_range):
            gap, speed = float(view[crossing_gap]), float(view[crossing_speed])
            label = f"moving in: {gap:.1f} m, v {speed:.1f} m/s" if gap >= 0.0 else "moving in alongside"
            lines.append(GapLine(lane + 2 * step, front, front + max(gap, 0.0), label, True, label_edge=step))
    return lines


def _gap_line(lane, bumper, direction, gap, speed, sensing_range, speed_name, gap_name="") -> GapLine:
    gap, speed = float(gap), float(speed)
    if gap >= observed_range(sensing_range):
        end = bumper + direction * sensing_range
        return GapLine(lane, bumper, end, f"nobody within {sensing_range:.0f} m", False)
    if gap < 0.0:
        return GapLine(lane, bumper, bumper, "alongside", True)
    return GapLine(lane, bumper, bumper + direction * gap, f"{gap_name}{gap:.1f} m, {speed_name} {speed:.1f} m/s", True)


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

    def draw(
        self,
        world,
        infos: dict,
        names: list[str] | None = None,
        x0: float | None = None,
        legend: bool = True,
        focus: int | None = None,
        gaps: Sequence[GapLine] = (),
    ):
        """One frame; ``names``: the agent of each world vehicle (default: the ego, then the scenario's MVs).

        ``x0`` [m]: the road's x at the frame's left edge (default: follow the ego); ``legend``:
        whether to draw the legend of the colours; ``focus``: the world index of a vehicle to
        frame in yellow, with ``gaps`` (:func:`gap_lines`) drawn and an arrow towards the ego
        while it is out of the frame.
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
        if focus is not None:
            self._draw_focus(world, state, focus, gaps, x0)
        whose = "ego v" if focus is not None else "v"  # beside a driven MV, say whose speed it is
        label = f"t = {infos['ego']['time']:.1f} s   {whose} = {infos['ego']['speed']:.1f} m/s"
        surface.blit(self.font.render(label, True, COLOURS["text"]), (4, 4))
        if legend:
            self._draw_legend(LEGEND + ((FOCUS_LEGEND,) if focus is not None else ()))
        if self.mode == "human":
            self.window.blit(surface, (0, 0))
            pg.event.pump()
            pg.display.flip()
            self.clock.tick(self.fps)
            return None
        return np.transpose(pg.surfarray.array3d(surface), (1, 0, 2)).copy()

    def _draw_focus(self, world, state, i: int, gaps: Sequence[GapLine], x0: float) -> None:
        """The focus vehicle's yellow frame, its gap lines, and where the ego is when out of sight."""
        pg, surface = self.pygame, self.surface
        xs, ys = zip(*(self._to_pixels(x, y, x0) for x, y in world.corners(i)), strict=True)
        left, top = min(xs) - 3, min(ys) - 3
        pg.draw.rect(surface, COLOURS["driven"], (left, top, max(xs) + 4 - left, max(ys) + 4 - top), 2)
        for line in gaps:
            self._draw_gap(line, x0)
        ego_x = float(state.x[0])
        if not x0 <= ego_x <= x0 + VIEW_LENGTH:
            ahead = ego_x > x0
            where = f"ego {abs(ego_x - state.x[i]):.0f} m {'ahead' if ahead else 'behind'}"
            text = self.font.render(where, True, COLOURS["text"])
            cy = self._to_pixels(ego_x, float(state.y[0]), x0)[1]
            tip = self.size[0] - 2 if ahead else 2
            back = tip - 12 if ahead else tip + 12
            pg.draw.polygon(surface, COLOURS["ego"], [(tip, cy), (back, cy - 7), (back, cy + 7)])
            left = back - 4 - text.get_width() if ahead else back + 4
            top = cy - text.get_height() // 2
            pg.draw.rect(surface, COLOURS["label"], (left - 2, top - 1, text.get_width() + 4, text.get_height() + 2))
            surface.blit(text, (left, top))

    def _draw_gap(self, line: GapLine, x0: float) -> None:
        """A line with end ticks along the lane's centre (dashed if nobody is seen) and its label.

        The label is centred along the line, on it or on the lane's edge that ``label_edge``
        names; an own-lane label too long for its line goes on the lane's left edge.
        """
        pg, surface, colour = self.pygame, self.surface, COLOURS["gap"]
        y = float(self.scenario.road.lane_center(line.lane))
        (a, cy), (b, _) = self._to_pixels(line.x_from, y, x0), self._to_pixels(line.x_to, y, x0)
        if line.seen:
            pg.draw.line(surface, colour, (a, cy), (b, cy), 2)
        else:
            step = 10 if b >= a else -10
            for start in range(a, b, step):
                pg.draw.line(surface, colour, (start, cy), (start + step // 2, cy), 2)
        for end in (a, b) if line.seen else (a,):
            pg.draw.line(surface, colour, (end, cy - 5), (end, cy + 5), 2)
        text = self.font.render(line.label, True, colour)
        width, height = text.get_size()
        edge = line.label_edge or (+1 if width + 8 > abs(b - a) else 0)
        label_y = y + edge * self.scenario.road.lane_width / 2
        left = min(max((a + b) // 2 - width // 2, 2), self.size[0] - width - 2)  # kept inside the frame
        top = self._to_pixels(line.x_from, label_y, x0)[1] - height // 2
        pg.draw.rect(surface, COLOURS["label"], (left - 2, top - 1, width + 4, height + 2))
        surface.blit(text, (left, top))

    def _draw_legend(self, entries=LEGEND) -> None:
        """A swatch and a word for each ``(colour, text)`` entry, right-aligned along the top."""
        pg, surface = self.pygame, self.surface
        words = [(COLOURS[colour], self.font.render(text, True, COLOURS["text"])) for colour, text in entries]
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
