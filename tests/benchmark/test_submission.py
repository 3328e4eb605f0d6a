import pytest

from mixed_traffic.benchmark.submission import SubmissionError, find_submission, load_submission


def write(folder, text):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "submission.toml").write_text(text)
    return folder


GOOD = 'name = "mine"\nauthors = ["A"]\ndescription = "d"\nlink = ""\n[agent]\nlearner = "cruise"\n'


def test_a_good_submission_is_read(tmp_path):
    s = load_submission(write(tmp_path / "mine", GOOD))
    assert (s.name, s.learner, s.entry_point, s.checkpoint) == ("mine", "cruise", None, None)
    assert s.describe()["agent"] == {"learner": "cruise"}


@pytest.mark.parametrize(
    "text, message",
    [
        ("name = ", "not valid TOML"),
        ('name = "x"\ncolour = 1\n[agent]\nlearner = "cruise"\n', "unknown key"),
        ('name = "x"\n', "missing \\[agent\\]"),
        ('name = "x"\n[agent]\nlearner = "cruise"\nentry_point = "m:C"\n', "exactly one"),
        ('name = "x"\n[agent]\nentry_point = "not an entry point"\n', "module:Class"),
        ('name = "x"\n[agent]\nlearner = "ddqn"\ncheckpoint = "model.pt"\n', "checkpoint 'model.pt' is missing"),
        ('name = "x"\n[agent]\nlearner = "ddqn"\ncheckpoint = "../../etc/passwd"\n', "outside"),
        ('name = "x"\n[agent]\nlearner = "ddqn"\ncheckpoint = ["a.pt"]\n', "holds 2 to 10 file names, got 1"),
        ('name = "x"\n[agent]\nlearner = "ddqn"\ncheckpoint = ["a.pt", "a.pt"]\n', "names a file twice"),
        ('name = "x"\n[agent]\nlearner = "ddqn"\ncheckpoint = ["a.pt", 3]\n', "a list of file names"),
        ('name = "x"\n[agent]\nlearner = "ddqn"\ncheckpoint = ["a.pt", "../b.pt"]\n', "outside"),
    ],
)
def test_a_malformed_submission_gives_one_clear_line(tmp_path, text, message):
    with pytest.raises(SubmissionError, match=message) as caught:
        load_submission(write(tmp_path / "bad", text))
    assert "\n" not in str(caught.value)


def test_a_missing_submission_names_the_ones_there(tmp_path):
    write(tmp_path / "mine", GOOD)
    with pytest.raises(SubmissionError, match="no submission 'other'.*mine"):
        find_submission("other", tmp_path)
    assert find_submission("mine", tmp_path) == (tmp_path / "mine").resolve()


def test_several_checkpoints_are_read_and_described_each(tmp_path):
    folder = write(tmp_path / "three", GOOD.replace('"mine"', '"three"') + 'checkpoint = ["s0.pt", "s1.pt", "s2.pt"]\n')
    for i in range(3):
        (folder / f"s{i}.pt").write_bytes(bytes([i]))
    s = load_submission(folder)
    assert s.checkpoints == ("s0.pt", "s1.pt", "s2.pt") and s.checkpoint_path is None
    agent = s.describe()["agent"]
    assert agent["checkpoint"] == ["s0.pt", "s1.pt", "s2.pt"]
    assert len(set(agent["checkpoint_sha256"])) == 3
    (folder / "s2.pt").unlink()
    with pytest.raises(SubmissionError, match="checkpoint 's2.pt' is missing"):
        load_submission(folder)
