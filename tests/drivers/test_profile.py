import pytest

from mixed_traffic.regret import RegretParams
from mixed_traffic.scenarios.profile import (
    DriverProfile,
    ProfileError,
    builtin_profile_names,
    load_profile,
    save_profile,
)


def test_pilot_subject_is_the_default_driver():
    assert "pilot-subject" in builtin_profile_names()
    assert load_profile("pilot-subject").params == RegretParams()


def test_saved_profile_loads_back(tmp_path):
    profile = DriverProfile("cautious", RegretParams(tau_s=6.0, sigma1=2.0), 'a "careful" one')
    save_profile(profile, tmp_path / "cautious.toml", extra_toml="[fit]\naccuracy = 0.9\n")
    loaded = load_profile(tmp_path / "cautious.toml")
    assert loaded == profile and loaded.extra == {"fit": {"accuracy": 0.9}}
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.parametrize(
    "body, message",
    [
        ('schema = 1\nkind = "driver-profile"\nname = "x"\n[regret]\ntau = 1.0\n', "regret.tau: unknown key"),
        ('schema = 1\nkind = "driver-profile"\nname = "x"\n[regret]\neta1 = -1.0\n', "regret.eta1: must be"),
        ('schema = 1\nname = "x"\n', "kind = 'driver-profile'"),
        ("schema = [", "not valid TOML"),
    ],
)
def test_bad_profiles_are_rejected_with_the_key(tmp_path, body, message):
    path = tmp_path / "bad.toml"
    path.write_text(body)
    with pytest.raises(ProfileError, match=message):
        load_profile(path)


def test_unknown_profile_name_lists_the_builtins():
    with pytest.raises(ProfileError, match="pilot-subject"):
        load_profile("nobody")
