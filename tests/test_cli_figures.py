"""``edubot-opt figures``: usage errors exit 2 with one line (the run is in test_paper)."""

from edubot_opt.cli.main import main


def test_unknown_preset_is_a_usage_error(capsys, tmp_path):
    assert main(["figures", "--preset", "nope", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown preset 'nope'" in err[0] and "edubot" in err[0]


def test_out_must_be_a_directory(capsys, tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("x")
    assert main(["figures", "--out", str(f), "--quick"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a directory" in err[0]
