import json

import pytest

from mixed_traffic.cli import main
from mixed_traffic.drivers.data import read_decisions
from mixed_traffic.drivers.decision import DecisionRule
from mixed_traffic.regret import net_advantage
from mixed_traffic.scenarios.profile import load_profile


def test_simulate_fit_and_plot_a_driver(tmp_path, capsys):
    data, profile, result, image = (tmp_path / n for n in ("d.csv", "me.toml", "fit.json", "b.png"))
    simulate = ["drivers", "simulate", "--profile", "cautious", "--sample", "800", "--noise", "3", "--out", str(data)]
    assert main(simulate) == 0
    assert len(read_decisions(data)) == 800
    args = [
        "drivers",
        "fit",
        str(data),
        "--out",
        str(profile),
        "--json",
        str(result),
        "--starts",
        "1",
        "--folds",
        "3",
        "--quiet",
    ]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "accuracy" in out and "held-out" in out and "tau_s" in out
    summary = json.loads(result.read_text())
    assert set(summary["params"]) == {"sigma1", "sigma2", "sigma3", "eta1", "beta1", "beta2", "tau_s"}
    assert summary["n"] == 800 and 0.85 < summary["accuracy"] <= 1.0
    assert 0.8 < summary["heldout_accuracy"] <= 1.0
    fitted = load_profile(profile)
    assert fitted.name == "me" and fitted.extra["fit"]["n"] == 800
    assert fitted.decision == DecisionRule("logit", summary["k"])  # it decides as it was fitted
    assert [getattr(fitted.params, k) for k in summary["params"]] == list(summary["params"].values())
    assert main(["drivers", "plot", "pilot-subject", str(profile), "--out", str(image)]) == 0
    assert image.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*.tmp"))


def test_simulate_episodes_writes_situations_and_their_provenance(tmp_path):
    out = tmp_path / "sim.csv"
    args = ["drivers", "simulate", "--episodes", "4", "--time-limit", "10", "--out", str(out), "--quiet"]
    assert main(args) == 0
    header = out.read_text().splitlines()[0]
    assert header == "v_s,v_c,v_f,v_b,d,decision,episode,mv,time,side"
    data = read_decisions(out)
    assert len(data) >= 4 and ((net_advantage(*data.situations) > 0) == data.changed).all()


@pytest.mark.parametrize(
    "args, message",
    [
        (["drivers", "simulate", "--profile", "nobody", "--out", "x.csv"], "unknown driver profile 'nobody'"),
        (["drivers", "simulate", "--noise", "-1", "--out", "x.csv"], "--noise: must be a finite number of at least 0"),
        (["drivers", "plot", "pilot-subject", "--out", "b.png", "--v-f-max", "3"], "--v-f-max"),
        (["drivers", "fit", "missing.csv"], "cannot read"),
    ],
)
def test_errors_are_one_line(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_fit_names_the_bad_line(tmp_path, capsys):
    path = tmp_path / "bad.csv"
    path.write_text("v_s,v_c,v_f,v_b,d,decision\n5.56,5.56,12.5,12.5,10,K\n5.56,5.56,12.5,12.5,10,maybe\n")
    assert main(["drivers", "fit", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "line 3: unknown decision 'maybe'" in err[0]
