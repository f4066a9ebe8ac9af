"""``wamctl experiment``: bad input is one line on stderr and exit 2, before anything runs."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.timeout(60)

USAGE = 2


@pytest.fixture
def cli(capsys):
    from wamctl.cli.main import main

    def run(*argv: str) -> tuple[int, str, str]:
        code = main([str(a) for a in argv])
        cap = capsys.readouterr()
        return code, cap.out, cap.err

    return run


BAD = [
    (["experiment", "no-such-experiment"], "invalid choice"),
    (["experiment", "moving-object", "--graphs", "bogus"], "--graphs"),
    (["experiment", "moving-object", "--graphs", ","], "--graphs"),
    (["experiment", "light-bulb", "--classifiers", "svm,nope"], "--classifiers"),
    (["experiment", "moving-object", "--training", "some"], "--training"),
    (["experiment", "moving-object", "--demos", "0"], "demonstrations"),
    (["experiment", "moving-object", "--trials", "-1"], "trials"),
    (["experiment", "moving-object", "--workers", "0"], "workers"),
    (["experiment", "moving-object", "--seed", "-1"], "seed"),
    (["experiment", "moving-object", "--repetitions", "0"], "repetitions"),
    (["experiment", "moving-object", "--sigmas", "abc"], "--sigmas"),
    (["experiment", "moving-object", "--sigmas", "5"], "--sigmas"),
    (["experiment", "moving-object", "--plots", "/proc/wamctl-nope"], "cannot be created"),
    (["experiment", "moving-object", "--plots", "/proc/version"], "--plots"),
    (["experiment", "moving-object", "--out", "/proc/wamctl-nope"], "cannot be created"),
]


@pytest.mark.parametrize("argv,word", BAD, ids=[" ".join(a[1:]) for a, _ in BAD])
def test_bad_input_is_one_line_and_exit_2(cli, argv, word):
    code, out, err = cli(*argv)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == USAGE, (code, err)
    assert len(lines) == 1, err
    assert word.lower() in err.lower(), err
    assert "Traceback" not in err + out
    assert out == ""


def test_an_unwritable_plots_directory_is_refused_before_the_run(cli, tmp_path):
    import os

    if os.geteuid() == 0:
        pytest.skip("root writes anywhere: no unwritable directory to test with")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        code, out, err = cli("experiment", "moving-object", "--plots", str(ro / "figs"))
    finally:
        ro.chmod(0o700)
    assert code == USAGE, err
    assert "--plots" in err and len(err.strip().splitlines()) == 1, err
