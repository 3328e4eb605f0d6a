import pygame

from mixed_traffic.cli import main
from mixed_traffic.drive_tool import DriveSession, drive
from mixed_traffic.drivers.data import read_decisions


def test_a_scripted_lane_change_is_recorded():
    # The paper's start: green is stuck behind red, the ego 10 m behind it in the other lane.
    session = DriveSession("paper-two-lane", episodes=1, vary=False, fps=None)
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


def test_held_keys_accelerate_and_brake():
    session = DriveSession("paper-two-lane", episodes=1, vary=False, fps=None, window=False)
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


def test_drive_command_writes_the_decisions(tmp_path, capsys):
    out = tmp_path / "me.csv"
    assert main(["drive", "--out", str(out), "--episodes", "1", "--no-vary", "--fps", "0"]) == 0
    data = read_decisions(out)
    assert len(data) > 10 and not data.changed.any()  # nobody pressed a key: every decision was K
    assert f"written to {out}" in capsys.readouterr().out


def test_drive_names_the_mvs_when_the_mv_is_unknown(tmp_path, capsys):
    assert main(["drive", "--out", str(tmp_path / "x.csv"), "--mv", "blue"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "green" in err[0] and "red" in err[0]
