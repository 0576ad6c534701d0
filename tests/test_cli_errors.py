"""Every failure of every ``asami-prob`` command is one line on stderr and a non-zero exit: a corpus of bad inputs.

Each case runs ``main([...])`` in this process (a traceback would be an exception here, failing the test),
and the output must be exactly one line, naming the command, with no traceback. The interrupt and the
resume are run as real processes.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from asami_prob.cli import ABOUT, build_parser, main

ROOT = Path(__file__).resolve().parents[1]

CONFIG = """domains = ["aibo"]
seeds = 2
duration = 25.0
snapshots = 2

[[configuration]]
label = "classic"
estimator = "classic"
"""


@pytest.fixture(scope="module")
def place(tmp_path_factory):
    """A folder of bad (and a few good) inputs."""
    root = tmp_path_factory.mktemp("bad")
    (root / "folder").mkdir()
    (root / "a_file").write_text("not a folder\n")
    os.mkfifo(root / "fifo")
    (root / "empty.csv").write_bytes(b"")
    (root / "binary.csv").write_bytes(bytes(range(256)) * 4)
    (root / "underflow.csv").write_text("t,command,observation\n0,1e-400,2\n1,,3\n")
    (root / "long_s.csv").write_text("t,command,\u017ftate,observation\n0,1,2,3\n", encoding="utf-8")
    (root / "huge.csv").write_text("t,command,observation\n0,1,1e299\n1,,2\n")
    (root / "huge_command.csv").write_text("t,command,observation\n0,1e300,1\n1,,2\n")
    (root / "late_time.csv").write_text("t,command,observation\n-1.7e308,1,2\n1.7e308,,3\n")
    (root / "good.csv").write_text("t,command,observation\n" + "".join(
        f"{0.05 * i!r},{'' if i % 20 else (100.0 if i % 40 else -100.0)},{30.0 + np.sin(i / 40):.3f}\n"
        for i in range(380)))  # 19 s
    (root / "short.csv").write_text("t,command,observation\n" + "".join(
        f"{0.05 * i!r},{'' if i % 20 else 100.0},{30.0 + np.sin(i / 40):.3f}\n" for i in range(90)))  # 90 readings
    (root / "good.toml").write_text(CONFIG)
    (root / "bad.toml").write_text('domains = ["aibo"\n')
    (root / "neg_seed.toml").write_text(CONFIG.replace("seeds = 2", "seeds = [-1]"))
    (root / "big_basis.toml").write_text(CONFIG + 'sensor = "poly:100000"\n')
    (root / "table_basis.toml").write_text(CONFIG + "sensor = {degree = 3}\n")
    (root / "deep.toml").write_text("x = " + "[" * 100_000 + "]" * 100_000 + "\n")
    (root / "wrong_type.toml").write_text(CONFIG + 'gamma = "0.9"\n')
    (root / "corrupt.sqlite").write_bytes(b"SQLite format 3\x00" + os.urandom(4000))
    (root / "text.sqlite").write_text("hello\n" * 100)
    other = sqlite3.connect(root / "other.sqlite")
    other.execute("CREATE TABLE trials (id INTEGER PRIMARY KEY, name TEXT)")
    other.commit()
    other.close()
    return root


def cases():
    """(argv with {p} for the folder, the message's key part)."""
    return [
        ([], "required"),
        (["--bogus"], "required"),
        (["launch"], "invalid choice"),
        # simulate
        (["simulate", "mars", "--seed", "0", "--out", "{p}/x.csv"], "invalid choice"),
        (["simulate", "aibo", "--seed", "0", "--duration", "1e12", "--out", "{p}/x.csv"], "at most 86400"),
        (["simulate", "aibo", "--seed", "0", "--duration", "nan", "--out", "{p}/x.csv"], "positive number"),
        (["simulate", "aibo", "--seed", "0", "--duration", "abc", "--out", "{p}/x.csv"], "must be a number"),
        (["simulate", "aibo", "--seed", "-1", "--out", "{p}/x.csv"], "non-negative integer"),
        (["simulate", "aibo", "--seed", "1.5", "--out", "{p}/x.csv"], "non-negative integer"),
        (["simulate", "aibo", "--seed", "99999999999999999999999", "--out", "{p}/x.csv"], "non-negative integer"),
        (["simulate", "aibo", "--seed", "0", "--out", "{p}/missing/x.csv"], "does not exist"),
        (["simulate", "aibo", "--seed", "0", "--out", "{p}/folder"], "is a folder"),
        (["simulate", "aibo", "--seed", "0", "--out", "{p}/a_file/x.csv"], "is not a folder"),
        # calibrate
        (["calibrate"], "required"),
        (["calibrate", "mars"], "invalid choice"),
        # table1, compare, domains
        (["table1", "--trials", "0"], "must lie in 1..10000"),
        (["table1", "--trials", "1000000000"], "must lie in 1..10000"),
        (["table1", "--jobs", "100000"], "must lie in 1..256"),
        (["table1", "--seed", "-4"], "non-negative integer"),
        (["table1", "--json", "{p}/missing/t.json"], "does not exist"),
        (["compare", "--backend", "magic"], "invalid choice"),
        (["compare", "--trials", "abc"], "must be an integer"),
        (["compare", "--json", "{p}/folder"], "is a folder"),
        (["domains", "--trials", "-3"], "must lie in"),
        (["domains", "--json", "{p}/a_file/d.json"], "is not a folder"),
        # fit: the log
        (["fit", "{p}/nope.csv"], "No such file"),
        (["fit", "{p}/folder"], "a folder, not a regular file"),
        (["fit", "{p}/fifo"], "a FIFO, not a regular file"),
        (["fit", "/dev/urandom"], "a device, not a regular file"),
        (["fit", "{p}/empty.csv"], "empty"),
        (["fit", "{p}/binary.csv"], "not UTF-8"),
        (["fit", "{p}/underflow.csv"], "too small for a float"),
        (["fit", "{p}/long_s.csv"], "unknown column"),
        (["fit", "{p}/huge.csv"], "beyond ±1e+100"),
        (["fit", "{p}/huge_command.csv"], "beyond ±1e+100"),
        (["fit", "{p}/late_time.csv"], "beyond ±1e+100"),
        # fit: the flags, checked before the fit
        (["fit", "{p}/good.csv", "--sensor", "poly:100000"], "the size must lie in 1..200, got 100000"),
        (["fit", "{p}/good.csv", "--action", "rbf:-3"], "bad basis"),
        (["fit", "{p}/good.csv", "--columns", "t=a,,"], "column mapping"),
        (["fit", "{p}/good.csv", "--units", "1:x,2:3"], "bad units"),
        (["fit", "{p}/good.csv", "--plot", "{p}/out.xyz"], "unknown image format 'xyz'"),
        (["fit", "{p}/good.csv", "--plot", "{p}/missing/out.png"], "does not exist"),
        (["fit", "{p}/good.csv", "--out", "{p}/missing/models.json"], "does not exist"),
        (["fit", "{p}/good.csv", "--out", "{p}/folder"], "is a folder"),
        (["fit", "{p}/good.csv", "--estimator", "batch", "--drift", "poly:1"], "not offered"),
        # sweep: the file
        (["sweep", "{p}/nope.toml", "--store", "{p}/r1.sqlite"], "No such file"),
        (["sweep", "{p}/fifo", "--store", "{p}/r1.sqlite"], "not a regular file"),
        (["sweep", "{p}/bad.toml", "--store", "{p}/r1.sqlite"], "bad TOML"),
        (["sweep", "{p}/neg_seed.toml", "--store", "{p}/r1.sqlite"], "seeds[0]: a seed is a non-negative integer"),
        (["sweep", "{p}/big_basis.toml", "--store", "{p}/r1.sqlite"], "the size must lie in 1..200, got 100000"),
        (["sweep", "{p}/table_basis.toml", "--store", "{p}/r1.sqlite"], "sensor: needs a basis string"),
        (["sweep", "{p}/deep.toml", "--store", "{p}/r1.sqlite"], "nested too deep"),
        (["sweep", "{p}/wrong_type.toml", "--store", "{p}/r1.sqlite"], "gamma must be a number and lie in (0, 1], got '0.9' (str)"),
        # sweep: the store
        (["sweep", "{p}/good.toml", "--store", "{p}/corrupt.sqlite"], "not a results store"),
        (["sweep", "{p}/good.toml", "--store", "{p}/text.sqlite"], "not a results store"),
        (["sweep", "{p}/good.toml", "--store", "{p}/other.sqlite"], "not a results store"),
        (["sweep", "{p}/good.toml", "--store", "{p}/folder"], "not a file"),
        (["sweep", "{p}/good.toml", "--store", "{p}/a_file/r.sqlite"], "cannot"),
        (["sweep", "{p}/good.toml", "--store", "{p}/r1.sqlite", "--jobs", "0"], "must lie in"),
        (["sweep", "{p}/good.toml", "--store", "{p}/r1.sqlite", "--threshold", "-2"], "positive number"),
    ]


@pytest.mark.parametrize("argv, message", cases(), ids=lambda x: " ".join(x)[:60] if isinstance(x, list) else None)
def test_every_failure_is_one_line_and_a_non_zero_exit(place, capsys, argv, message):
    argv = [a.replace("{p}", str(place)) for a in argv]
    try:
        code = main(argv)
    except SystemExit as stop:  # argparse's usage errors
        code = stop.code
    captured = capsys.readouterr()
    err = captured.err
    assert code not in (0, None), err
    assert "Traceback" not in err and "Traceback" not in captured.out
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("asami-prob"), err
    assert message in lines[0], lines[0]
    assert not (place / "r1.sqlite").exists()  # a refused sweep makes no store


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_a_read_only_place_is_one_line(place, capsys, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        for argv in (["sweep", str(place / "good.toml"), "--store", str(locked / "r.sqlite")],
                     ["simulate", "aibo", "--seed", "0", "--out", str(locked / "x.csv")]):
            assert main(argv) == 2
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and "not writable" in err[0]
    finally:
        locked.chmod(0o700)


def test_a_short_classic_fit_learns_from_its_last_three_quarters(place, capsys):
    """Classic ASAMI on a log shorter than the paper's t_start (90 readings in 4.5 s): before issue 23 the
    default t_start = 20 s left it without an action model (an error); fit now ends the ramp-up at the
    log's 22nd reading (a quarter of them) and learns both models."""
    assert main(["fit", str(place / "short.csv"), "--estimator", "classic"]) == 0
    assert "90 readings" in capsys.readouterr().out


def test_version_descriptions_and_examples(capsys):
    from asami_prob import __version__

    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0 and capsys.readouterr().out.strip() == f"asami-prob {__version__}"
    parser = build_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices
    for name, sub in commands.items():
        assert name in ABOUT, f"{name} has no description and example in cli.ABOUT"
        assert sub.description and sub.epilog.startswith("example:\n  asami-prob " + name)
        text = sub.format_help()
        assert sub.description.split()[0] in text and "example:" in text


def _store_count(path) -> int:
    try:
        db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            return db.execute("SELECT COUNT(*) FROM trials").fetchone()[0]
        finally:
            db.close()
    except sqlite3.Error:
        return 0


def test_interrupt_saves_and_the_rerun_resumes(tmp_path):
    """Ctrl-C: "N trials saved in ...; rerun the same command to resume", status 130; the rerun says what it skips."""
    config = tmp_path / "sweep.toml"
    # 4000 trials: about 25 s uninterrupted on this machine; with 400 (2.4 s) a loaded machine's poll
    # could oversleep past the end of the sweep, and the SIGINT then came at the exit (status 0)
    config.write_text(CONFIG.replace("seeds = 2", "seeds = 4000"))
    store = tmp_path / "results.sqlite"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    command = [sys.executable, "-m", "asami_prob.cli", "sweep", str(config), "--store", str(store)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 300
        while _store_count(store) < 1 and time.monotonic() < deadline and process.poll() is None:
            time.sleep(0.2)
        assert process.poll() is None, process.communicate()
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, (err, out[-300:])
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    saved = _store_count(store)
    assert saved >= 1
    line = err.strip().splitlines()[-1]
    assert line == (f"asami-prob sweep: interrupted: {saved} trial{'s' if saved != 1 else ''} saved in {store}; "
                    "rerun the same command to resume")
    # the rerun: a smaller sweep (the first seeds) says how many it found done
    config.write_text(CONFIG.replace("seeds = 2", f"seeds = {saved + 1}"))
    rerun = subprocess.run(command, capture_output=True, text=True, env=env, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert f"resumed: {saved} done, 1 to run" in rerun.stderr


def _interrupt_inside_a_kernel(*args, **kwargs):
    """What a Ctrl-C during a numba call looks like when control returns to Python."""
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt as inner:
        raise SystemError("CPUDispatcher(<function explore_kernel>) returned a result with an exception set") from inner


def test_an_interrupt_inside_compiled_code_is_an_interrupt(tmp_path, capsys, monkeypatch):
    """A SIGINT that lands in a compiled kernel surfaces as SystemError (its cause the KeyboardInterrupt):
    the sweep still says what it saved and exits 130 (the clean-clone CI run of 22 Dec 2026 got status 1)."""
    from asami_prob.experiments.sweep_core import Sweep

    config = tmp_path / "sweep.toml"
    config.write_text(CONFIG)
    store = tmp_path / "results.sqlite"
    monkeypatch.setattr(Sweep, "run", _interrupt_inside_a_kernel)
    assert main(["sweep", str(config), "--store", str(store)]) == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"asami-prob sweep: interrupted: 0 trials saved in {store}; rerun the same command to resume")
    import asami_prob.cli.app as app

    monkeypatch.setattr(app, "_simulate", _interrupt_inside_a_kernel)
    assert main(["simulate", "aibo", "--seed", "0", "--out", str(tmp_path / "log.csv")]) == 130
    assert capsys.readouterr().err.strip() == "asami-prob simulate: interrupted"


def test_a_system_error_of_another_cause_is_an_internal_error(tmp_path, capsys, monkeypatch):
    import asami_prob.cli.app as app

    def broken(args):
        raise SystemError("something else")

    monkeypatch.setattr(app, "_simulate", broken)
    assert main(["simulate", "aibo", "--seed", "0", "--out", str(tmp_path / "log.csv")]) == 1
    assert "internal error" in capsys.readouterr().err


@pytest.mark.parametrize("flags, message", [
    (["--plot", "{p}/out.xyz"], "--plot {p}/out.xyz: unknown image format 'xyz'"),
    (["--plot", "{p}/missing/out.png"], "--plot {p}/missing/out.png: the folder {p}/missing does not exist"),
    (["--out", "{p}/missing/models.json"], "--out {p}/missing/models.json: the folder {p}/missing does not exist"),
    (["--out", "{p}/a_file/models.json"], "--out {p}/a_file/models.json: {p}/a_file is not a folder"),
    (["--out", "{p}/folder"], "--out {p}/folder: is a folder"),
])
def test_fit_outputs_are_checked_before_the_fit_naming_the_path_given(place, capsys, monkeypatch, flags, message):
    """Issue 26: `--plot out.xyz` failed after the whole fit, a bad `--out` folder was reported as a temporary
    file's path. Now the flag and the path as given are named, and the fit never starts."""
    import asami_prob.cli.app as app

    def no_fit(args):
        raise AssertionError("the fit ran before its outputs were checked")

    monkeypatch.setattr(app, "_fit", no_fit)  # build_parser binds run=_fit when main calls it
    flags = [f.replace("{p}", str(place)) for f in flags]
    assert main(["fit", str(place / "good.csv"), *flags]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("asami-prob fit: error: " + message.replace("{p}", str(place)))


def test_fit_validation_plot_is_checked_before_the_fit(place, capsys, monkeypatch):
    import asami_prob.cli.app as app

    monkeypatch.setattr(app, "_fit", lambda args: 0)  # never reached: the path is checked first
    code = main(["fit", str(place / "good.csv"), "--holdout", "0.3", "--validation-plot", str(place / "v.xyz")])
    assert code == 2 and "unknown image format 'xyz'" in capsys.readouterr().err
