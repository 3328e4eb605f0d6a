"""What the commands print besides their results: the help names the defaults a user relies on."""

from mixed_traffic.cli import main


def test_run_help_names_the_default_policy(capsys):
    # guards: run played the random policy without saying so
    assert main(["run", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "uniformly random actions (the default)" in out and "cruise" in out


def test_the_snapshot_tells_the_ego_its_lane_on_a_road_of_three_lanes():
    import mixed_traffic

    env = mixed_traffic.ego_env("dense-highway", time_limit=4.0)
    observation, info = env.reset(seed=0)
    seen = set()
    for action in [7] * 15 + [4] * 5:  # left, then keep: through the lanes towards the leftmost
        snapshot = env.snapshot()
        assert env.scenario.road.n_lanes == 3 and snapshot.lanes.shape == snapshot.x.shape
        assert snapshot.lanes[0] == info["lane"] == snapshot.road.lane_of(snapshot.y[0])
        seen.add(int(snapshot.lanes[0]))
        observation, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    assert len(seen) >= 2  # it changed lanes, and the snapshot followed


def test_the_api_reference_covers_what_a_policy_reads():
    import dataclasses
    from pathlib import Path

    from mixed_traffic.env.snapshot import TrafficSnapshot

    api = (Path(__file__).resolve().parents[1] / "docs" / "api.md").read_text(encoding="utf-8")
    for target in ("env.snapshot.TrafficSnapshot", "world.road.Road", "env.observe", "common.actions"):
        assert f"::: mixed_traffic.{target}" in api
    table = TrafficSnapshot.__doc__
    for field in [f.name for f in dataclasses.fields(TrafficSnapshot)] + ["lanes"]:
        assert f"``{field}``" in table, f"TrafficSnapshot's docstring does not describe {field}"
