"""The evaluation's progress counts the episodes that will be played: the probe, then each round as
the stopping rule asks for it, never the most seeds a suite holds."""

from mixed_traffic.benchmark import evaluate, load_submission


def progress_of(submissions, name, suite, scenarios, episodes):
    reports = []
    results, _ = evaluate(
        load_submission(submissions / name),
        suite,
        scenarios=scenarios,
        episodes=episodes,
        progress=lambda done, total: reports.append((done, total)),
    )
    played = sum(len(s["episode_records"]["outcome"]) for s in results["scenarios"].values())
    return reports, played


def test_a_fixed_scenario_scored_as_one_episode_counts_its_probe_only(submissions, tiny_suite):
    # guards: the bar's total started at every seed the suite could play (7000 for suite v2), then dropped
    reports, played = progress_of(submissions, "steady", tiny_suite, ["paper-two-lane"], episodes=20)
    assert played == 1  # one distinct episode, of the probe's 3
    assert reports[-1] == (tiny_suite.probe_episodes, tiny_suite.probe_episodes)
    assert max(total for _, total in reports) == tiny_suite.probe_episodes


def test_rounds_join_the_total_as_they_are_planned(submissions, tiny_suite):
    reports, _ = progress_of(submissions, "random", tiny_suite, ["paper-random"], episodes=9)
    totals = [total for _, total in reports]
    assert totals == sorted(totals)  # the total only grows, and ends where the run does
    assert reports[-1][0] == reports[-1][1] == 9
    assert tiny_suite.probe_episodes in totals and tiny_suite.min_episodes in totals
    assert all(done <= total for done, total in reports)
