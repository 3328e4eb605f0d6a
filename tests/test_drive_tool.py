import numpy as np
import pygame
import pytest

from mixed_traffic.cli import main
from mixed_traffic.drivers.data import read_decisions
from mixed_traffic.drivers.observation import CROSSING, MV_OBS_SIZE, MVObs
from mixed_traffic.env import render
from mixed_traffic.tools import drive as drive_tool
from mixed_traffic.tools.drive import BAR, DriveSession, drive

# The paper's layout with every vehicle at the traffic's 5.56 m/s: green, blocked by red,
# 10 m ahead of the ego in the other lane; the built-in scenarios may change, this does not.
PAPER_START = """
schema = 1
name = "paper-start"
[road]
length = 400.0
lanes = 2
lane_width = 3.5
[ego]
lane = 1
x = 20.0
speed = 5.56
[[mvs]]
name = "green"
lane = 0
x = 34.6
speed = 5.56
best_speed = 12.5
[[mvs]]
name = "red"
lane = 0
x = 54.2
speed = 5.56
best_speed = 5.56
"""


@pytest.fixture
def paper_start(write_scenario):
    return write_scenario(PAPER_START, "paper-start.toml")


def test_a_scripted_lane_change_is_recorded(paper_start):
    # Green is stuck behind red, the ego 10 m behind it in the other lane.
    session = DriveSession(paper_start, episodes=1, vary=False, fps=None)
    steps = 0
    while steps < 60 and session.step():
        steps += 1
        if steps == 3:  # after three decision steps the driver presses "up": the lane to the left
            pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_UP))
        if steps == 4:
            pygame.event.post(pygame.event.Event(pygame.KEYUP, key=pygame.K_UP))
    lane = session.infos["green"]["lane"]
    session.close()
    data, extra = session.log.data(), session.log.extra_columns()
    assert data.changed.tolist() == [False, False, False, True]  # nothing is logged while the change runs
    assert extra["side"] == ["left"] * 4 and extra["mv"] == ["green"] * 4
    assert extra["time"] == [0.0, 0.2, 0.4, 0.6]
    assert data.d.tolist() == [10.0] * 4 and (data.v_b == 12.5).all()
    assert lane == 1  # the change happened in the world


def test_held_keys_accelerate_and_brake(paper_start):
    session = DriveSession(paper_start, episodes=1, vary=False, fps=None, window=False)
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_LEFT))
    for _ in range(5):
        session.step()
    slowed = session.infos["green"]["speed"]
    pygame.event.post(pygame.event.Event(pygame.KEYUP, key=pygame.K_LEFT))
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_RIGHT))
    for _ in range(5):
        session.step()
    assert slowed < 5.0 < session.infos["green"]["speed"]
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_ESCAPE))
    assert drive(session) is session.log


def test_a_finished_session_stays_finished(paper_start):
    session = DriveSession(paper_start, episodes=1, vary=False, fps=None, window=False)
    steps = 0
    while session.step():
        steps += 1
    logged = len(session.log)
    assert steps > 10 and not session.step() and not session.step()
    assert session.episode == 1 and len(session.log) == logged
    session.close()


def test_drive_command_writes_the_decisions(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(drive_tool, "display_problem", lambda: None)  # as on a desktop: the window opens (off screen)
    out = tmp_path / "me.csv"
    assert main(["drive", "--out", str(out), "--episodes", "1", "--no-vary", "--fps", "0"]) == 0
    data = read_decisions(out)
    assert len(data) > 10 and not data.changed.any()  # nobody pressed a key: every decision was K
    assert f"written to {out}" in capsys.readouterr().out


@pytest.mark.parametrize(
    "environment, named",
    [({"SDL_VIDEODRIVER": "dummy"}, "'dummy'"), ({"SDL_VIDEODRIVER": None, "DISPLAY": None}, "DISPLAY")],
)
def test_drive_refuses_in_one_line_where_no_window_can_be_seen(tmp_path, capsys, monkeypatch, environment, named):
    # guards: without a display drive hung, or with SDL's dummy driver logged rows of K nobody chose
    for name, value in {"WAYLAND_DISPLAY": None, **environment}.items():
        if value is None:
            monkeypatch.delenv(name, raising=False)
        else:
            monkeypatch.setenv(name, value)
    out = tmp_path / "me.csv"
    assert main(["drive", "--out", str(out), "--episodes", "1", "--fps", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "drive needs a window" in err[0] and named in err[0]
    assert not out.exists()


def test_drive_names_the_mvs_when_the_mv_is_unknown(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(drive_tool, "display_problem", lambda: None)
    assert main(["drive", "--out", str(tmp_path / "x.csv"), "--mv", "blue"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "green" in err[0] and "red" in err[0]


DRIVEN = (255, 220, 0)  # the yellow frame around the driven MV
LEGEND_HEIGHT = 15  # [px] the legend's row at the top, whose swatch is that yellow too


def _pixels_of(surface, colour) -> np.ndarray:
    """(k, 2) the x, y of every pixel of ``colour`` on a pygame surface."""
    rgb = pygame.surfarray.array3d(surface)  # (width, height, 3)
    return np.argwhere((rgb == colour).all(axis=2))


def test_the_view_follows_the_driven_mv_when_it_falls_behind_the_ego(paper_start):
    # Green brakes to a stop while the ego drives on at 5.56 m/s: the ego ends far ahead of it.
    session = DriveSession(paper_start, episodes=1, vary=False, fps=None)
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_LEFT))
    behind, centres = [], []
    while True:
        snap = session.env.snapshot()
        behind.append(snap.x[0] - snap.x[snap.names.index("green")])
        frame = _pixels_of(session.screen, DRIVEN)
        road = frame[(frame[:, 1] >= LEGEND_HEIGHT) & (frame[:, 1] < session.screen.get_height() - BAR)]
        assert len(road), f"the driven MV is out of the picture {behind[-1]:.1f} m behind the ego"
        centres.append((road[:, 0].min() + road[:, 0].max()) / 2)
        if not session.step() or session.episode > 0:
            break
    width = session.screen.get_width()
    session.close()
    assert max(behind) > 45.0  # the ego's camera (30 m behind it) lost green long before this
    assert np.allclose(centres, width / 2, atol=4)  # green stays in the middle of the frame


def test_the_leader_gap_is_drawn_between_the_bumpers(paper_start):
    # At the start green's leader, red, is 15 m ahead in the right lane.
    session = DriveSession(paper_start, episodes=1, vary=False, fps=None)
    frame = session.frame()
    snap = session.env.snapshot()
    green, red = snap.names.index("green"), snap.names.index("red")
    row = int(round((snap.road.width + render.MARGIN - snap.y[green]) * render.PIXELS_PER_METRE))
    x0 = session.camera_x0
    front = (snap.x[green] + snap.length[green] / 2 - x0) * render.PIXELS_PER_METRE
    rear = (snap.x[red] - snap.length[red] / 2 - x0) * render.PIXELS_PER_METRE
    session.close()
    line = np.flatnonzero((frame[row] == render.COLOURS["gap"]).all(axis=1))
    assert abs(line.min() - front) <= 2 and abs(line.max() - rear) <= 2


def test_a_short_gap_hides_neither_vehicle_under_its_label(paper_start):
    # Green accelerates into red's back: the leader gap shrinks below its label's length.
    session = DriveSession(paper_start, episodes=1, vary=False, fps=None)
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_RIGHT))
    while session.observations["green"][MVObs.LEADER_GAP] > 3.0 and session.step():
        pass
    frame, snap, x0 = session.frame(), session.env.snapshot(), session.camera_x0
    session.close()
    ppm = render.PIXELS_PER_METRE
    for name in ("green", "red"):
        i = snap.names.index(name)
        left = int((snap.x[i] - snap.length[i] / 2 - x0) * ppm) + 1
        top = int((snap.road.width + render.MARGIN - snap.y[i] - snap.width[i] / 2) * ppm) + 1
        body = frame[top : top + int(snap.width[i] * ppm) - 2, left : left + int(snap.length[i] * ppm) - 2]
        painted = (body == render.COLOURS["mv"]).all(axis=2).mean()
        assert painted > 0.8, f"{name} is hidden: {painted:.0%} of its body shows"


def _view_with_nobody_crossing() -> np.ndarray:
    view = np.zeros(MV_OBS_SIZE, dtype=np.float32)
    view[[gap for gap, _ in CROSSING.values()]] = 60.0  # nobody moving in from beyond the side lanes
    return view


def test_gap_lines_place_what_the_driver_reads():
    view = _view_with_nobody_crossing()
    view[[MVObs.LANE, MVObs.LEADER_GAP, MVObs.LEADER_SPEED]] = 1, 12.0, 5.0
    view[[MVObs.LEFT_EXISTS, MVObs.LEFT_REAR_GAP, MVObs.LEFT_REAR_SPEED, MVObs.LEFT_FRONT_GAP]] = 1, 20.0, 9.0, 60.0
    view[[MVObs.RIGHT_EXISTS, MVObs.RIGHT_REAR_GAP, MVObs.RIGHT_FRONT_GAP, MVObs.RIGHT_FRONT_SPEED]] = 1, -1, 3, 4
    lines = render.gap_lines(view, x=100.0, length=4.0, sensing_range=60.0)
    by = {(line.lane, line.x_to > line.x_from, line.x_to < line.x_from): line for line in lines}
    assert len(lines) == 5
    leader = by[(1, True, False)]
    assert (leader.x_from, leader.x_to, leader.seen) == (102.0, 114.0, True) and "12.0 m" in leader.label
    assert "v_s 5.0 m/s" in leader.label
    left_rear = by[(2, False, True)]
    assert (left_rear.x_from, left_rear.x_to) == (98.0, 78.0) and left_rear.label == "d 20.0 m, v_f 9.0 m/s"
    left_front = by[(2, True, False)]
    assert (left_front.x_to, left_front.seen) == (162.0, False) and left_front.label == "nobody within 60 m"
    alongside = [line for line in lines if line.lane == 0 and line.x_from == line.x_to]
    assert [line.label for line in alongside] == ["alongside"]
    assert by[(0, True, False)].x_to == 105.0  # the right lane's front gap, 3 m


def test_gap_lines_show_a_vehicle_moving_into_a_side_lane_from_beyond_it():
    view = _view_with_nobody_crossing()
    view[[MVObs.LEADER_GAP, MVObs.LEFT_EXISTS, MVObs.LEFT_REAR_GAP, MVObs.LEFT_FRONT_GAP]] = 60, 1, 60, 60
    view[[MVObs.LEFT_CROSSING_GAP, MVObs.LEFT_CROSSING_SPEED]] = 25.0, 20.0
    crossing = [line for line in render.gap_lines(view, 100.0, 4.0, 60.0) if line.lane == 2]
    assert len(crossing) == 1
    assert (crossing[0].x_from, crossing[0].x_to) == (102.0, 127.0)
    assert crossing[0].label == "moving in: 25.0 m, v 20.0 m/s" and crossing[0].label_edge == 1


def test_gap_lines_leave_out_a_side_lane_that_does_not_exist():
    view = _view_with_nobody_crossing()
    view[[MVObs.LEADER_GAP, MVObs.LEFT_EXISTS, MVObs.LEFT_REAR_GAP, MVObs.LEFT_FRONT_GAP]] = 60.0, 1, 5, 5
    assert sorted(line.lane for line in render.gap_lines(view, 0.0, 4.0, 60.0)) == [0, 1, 1]
