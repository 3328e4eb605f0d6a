import dataclasses
import json
import math

import numpy as np
import pytest
import torch

from mixed_traffic.drivers.data import DecisionData
from mixed_traffic.drivers.fit import PARAM_NAMES, net_advantage_torch
from mixed_traffic.regret import FitResult, RegretParams, decision_boundary, fit, net_advantage
from mixed_traffic.scenarios.profile import DriverProfile, load_profile, save_profile
from mixed_traffic.tools.decisions import sample_decisions

TRUE = RegretParams()  # the Table I driver
NOISE = 2.0  # P(C) = sigmoid(2 e_ck): the true parameters get about 97% of sampled decisions right
V_F = np.linspace(5.56, 16.67, 200)  # [m/s] the plotted range of `drivers plot` (its defaults)


def theta(params: RegretParams) -> torch.Tensor:
    return torch.tensor([getattr(params, n) for n in PARAM_NAMES], dtype=torch.float64)


def accuracy(params: RegretParams, data: DecisionData) -> float:
    return float(np.mean((np.asarray(net_advantage(*data.situations, params)) > 0) == data.changed))


def test_torch_net_advantage_agrees_with_numpy_including_edge_cases():
    rng = np.random.default_rng(0)
    n = 3000
    v_c = rng.uniform(0, 15, n)
    v_f = np.where(rng.random(n) < 0.2, v_c - rng.uniform(0, 3, n), rng.uniform(0, 25, n))  # some not approaching
    d = rng.uniform(0, 80, n)
    d[::11], d[::13] = np.inf, 0.0
    situations = (rng.uniform(0, 15, n), v_c, np.maximum(v_f, 0), rng.uniform(0, 20, n), d)
    drivers = [TRUE, RegretParams(beta1=0.0), RegretParams(beta2=0.0, tau_s=8.0), RegretParams(sigma2=3.0, eta1=900.0)]
    for params in drivers:
        expected = np.asarray(net_advantage(*situations, params))
        got = net_advantage_torch(*situations, theta(params)).numpy()
        np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10)


def test_torch_gradients_are_finite_at_the_edges():
    situations = ([5.56] * 4, [5.56] * 4, [12.5, 12.5, 5.0, 12.5], [12.5] * 4, [0.0, math.inf, 10.0, 24.42])
    params = theta(TRUE).requires_grad_(True)
    net_advantage_torch(*situations, params).sum().backward()
    assert torch.isfinite(params.grad).all()


@pytest.mark.parametrize("params", [TRUE, load_profile("cautious").params, RegretParams(beta2=0.0, beta1=0.2)])
def test_decision_boundary_separates_keep_from_change(params):
    d_star = decision_boundary(params, 5.56, 5.56, V_F, 12.5)
    below = np.asarray(net_advantage(5.56, 5.56, V_F, 12.5, np.maximum(d_star - 0.01, 0.0), params))
    above = np.asarray(net_advantage(5.56, 5.56, V_F, 12.5, d_star + 0.01, params))
    assert (above > 0).all()
    assert (below[d_star > 0.01] <= 0).all()


def test_decision_boundary_of_the_paper_driver_is_near_17_m():
    assert decision_boundary(TRUE, 5.56, 5.56, 12.5, 12.5) == pytest.approx(17.3, abs=0.05)
    assert decision_boundary(TRUE, 5.56, 5.56, 5.0, 12.5) == 0.0  # nobody gaining: change at any gap
    assert math.isinf(decision_boundary(TRUE, 12.5, 5.56, 14.0, 12.5))  # not blocked: never


@pytest.fixture(scope="module")
def recovered():
    # One draw of 2,000 decisions (seed 0); benchmarks/fit.py reports the spread over seeds
    # (at this noise about 1 draw in 12 misses the 1 m bar at the v_f = 16.67 m/s edge).
    train = sample_decisions(TRUE, n=2000, noise=NOISE, seed=0)
    return fit(train, starts=4, folds=0), sample_decisions(TRUE, n=4000, noise=NOISE, seed=100)


def test_fit_recovers_accuracy_and_boundary_of_a_known_driver(recovered):
    result, heldout = recovered
    true_accuracy = accuracy(TRUE, heldout)
    assert 0.85 < true_accuracy < 0.99  # the noise is real
    assert accuracy(result.params, heldout) >= true_accuracy - 0.02
    fitted = decision_boundary(result.params, 5.56, 5.56, V_F, 12.5)
    true = decision_boundary(TRUE, 5.56, 5.56, V_F, 12.5)
    assert np.abs(fitted - true).max() < 1.0
    assert result.k == pytest.approx(NOISE, rel=0.3)  # the reported scale is Table I's: k comes back too


def test_fit_reports_identification_for_every_parameter(recovered):
    result, _ = recovered
    assert set(result.identification) == {*PARAM_NAMES, "k"}
    for name in PARAM_NAMES:
        assert result.identification[name].value == getattr(result.params, name)
    assert result.identification["eta1"].identified  # the boundary's main lever is pinned down
    assert result.identification["k"].identified
    summary = result.to_dict()
    json.dumps(summary)  # JSON-ready: inf and nan become strings
    assert set(summary["params"]) == set(PARAM_NAMES) and summary["n"] == 2000


def test_log_likelihood_is_that_of_the_reported_probabilities():
    data = sample_decisions(TRUE, n=300, noise=NOISE, seed=7)
    result = fit(data, starts=1, folds=0)
    p = result.probability(data)
    assert result.log_likelihood == pytest.approx(np.sum(np.log(np.where(data.changed, p, 1 - p))), rel=1e-6)
    assert result.accuracy == np.mean((p > 0.5) == data.changed)


def test_scaling_sigma1_sigma3_gives_the_same_fit():
    # (k, sigma1, sigma3) -> (k / c, c sigma1, c sigma3) is the same model: the fit must not care.
    data = sample_decisions(TRUE, n=600, noise=NOISE, seed=3)
    a = fit(data, starts=2, folds=0)
    scaled = dataclasses.replace(a.params, sigma1=3 * a.params.sigma1, sigma3=3 * a.params.sigma3)
    signs = [np.asarray(net_advantage(*data.situations, p)) > 0 for p in (scaled, a.params)]
    assert np.array_equal(*signs)
    q_collision = a.params.sigma1 * math.sinh(a.params.sigma2) + a.params.sigma3
    assert q_collision == pytest.approx(TRUE.sigma1 * math.sinh(TRUE.sigma2) + TRUE.sigma3)


def test_cross_validation_gives_a_heldout_accuracy():
    data = sample_decisions(TRUE, n=400, noise=NOISE, seed=4)
    result = fit(data, starts=1, folds=4)
    assert isinstance(result, FitResult) and result.folds == 4
    assert 0.8 < result.heldout_accuracy <= 1.0
    assert result.heldout_accuracy <= result.accuracy + 0.05


def test_noise_free_decisions_are_fitted_exactly():
    data = sample_decisions(load_profile("cautious").params, n=800, seed=5)
    result = fit(data, starts=2, folds=0)
    assert result.accuracy > 0.99


def test_fitted_profile_loads_in_a_scenario_and_changes_the_mv(tmp_path, write_scenario):
    import mixed_traffic

    cautious = load_profile("cautious").params  # changes from about 31 m where the pilot changes from 17 m
    result = fit(sample_decisions(cautious, n=1500, noise=3.0, seed=6), starts=2, folds=0)
    save_profile(DriverProfile("fitted", result.params), tmp_path / "fitted.toml", extra_toml=result.fit_toml())
    # The ego comes up at 12.5 m/s, 25 m behind the blocked green MV: the pilot changes, a cautious driver keeps.
    scenario = """
schema = 1
name = "approach"
[road]
length = 400.0
lanes = 2
[ego]
lane = 1
x = 5.0
speed = 12.5
[[mvs]]
name = "green"
lane = 0
x = 34.6
speed = 5.56
best_speed = 12.5
{driver}
[[mvs]]
name = "red"
lane = 0
x = 54.2
speed = 5.56
best_speed = 5.56
"""
    decisions = {}
    for label, driver in [("default", ""), ("fitted", f'driver = "{tmp_path / "fitted.toml"}"')]:
        env = mixed_traffic.parallel_env(
            write_scenario(scenario.format(driver=driver), f"scenario-{label}.toml"), infos="full"
        )
        assert (env.scenario.mvs[0].driver == result.params) == (label == "fitted")
        observations, _ = env.reset(seed=0)
        _, _, _, _, infos = env.step(env.with_mv_actions(observations, ego=4))
        decisions[label] = infos["green"]["decision"]
    assert decisions == {"default": "left", "fitted": "keep"}
