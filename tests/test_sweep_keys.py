"""Sweep keys from what a configuration means; the store's rollback; configuration errors before any trial."""

from __future__ import annotations

import functools
import time
import types
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.experiments import ResultStore, Sweep
from asami_prob.experiments.sweep import TrialSeeds, UnstableKeyError, describe, load_config, seed_key
from asami_prob.models import RBF, Polynomial
from asami_prob.sims import DOMAINS

S, A = Polynomial(3), Polynomial(4)


def doubled(c):
    """A named starting action model, at module level."""
    return 2.0 * c


class Scaled:
    """A callable object with the default repr (which holds its address)."""

    def __init__(self, factor):
        self.factor = factor

    def __call__(self, c):
        return self.factor * c


def fresh_copy(function):
    """The same function as a new object (a new address), as another process would have it."""
    copy = types.FunctionType(function.__code__, function.__globals__, function.__name__, function.__defaults__)
    copy.__qualname__, copy.__module__ = function.__qualname__, function.__module__
    return copy


def test_describe_is_repr_where_repr_is_stable():
    """Stores written before keep resuming: the key is the old repr wherever that held no address."""
    for cls in DOMAINS.values():
        domain = cls()
        assert describe(domain) == repr(domain)
    for estimator in (ClassicASAMI(S, A), KalmanASAMI(S, RBF(4), a0="constant")):
        assert describe(estimator) == repr(estimator)
    assert describe(np.float64(0.5)) == "0.5" and describe(np.arange(3.0)) == "array([0.0, 1.0, 2.0], dtype='<f8')"
    # an array is never summarised: two arrays differing past numpy's print threshold differ
    big = np.zeros(2000)
    other = big.copy()
    other[1000] = 1e-12
    assert describe(big) != describe(other)


def test_named_callables_by_qualified_name_never_an_address():
    a, b = fresh_copy(doubled), fresh_copy(doubled)
    assert a is not b and repr(a) != repr(b)  # repr holds the address
    assert describe(a) == describe(b) == f"{__name__}.doubled"
    assert describe(Scaled(2.0)) == describe(Scaled(2.0)) == f"{__name__}.Scaled(factor=2.0)"
    assert describe(Scaled(2.0)) != describe(Scaled(3.0))
    assert describe(functools.partial(doubled)) == f"functools.partial({__name__}.doubled)"
    assert "0x" not in describe(ClassicASAMI(S, A, a0=Scaled(0.5)))


def test_unnamed_lambda_and_local_function_refused_before_any_trial():
    with pytest.raises(UnstableKeyError, match="unnamed lambda.*define it with def at module level"):
        Sweep([("c", lambda: ClassicASAMI(S, A, a0=lambda c: c))], ["aibo"], seeds=1)

    def local(c):
        return c

    with pytest.raises(UnstableKeyError, match="configuration 'c': a0 is .*local.*defined inside another function"):
        Sweep([("c", lambda: ClassicASAMI(S, A, a0=local))], ["aibo"], seeds=1)


def test_three_runs_of_the_same_sweep_store_the_same_trials(tmp_path):
    """The issue's case: a callable a0 made anew in each run (as each process does) stored 4, 8, 12 trials."""
    path = tmp_path / "r.sqlite"
    counts, frames = [], []
    for _ in range(3):
        a0, scaled = fresh_copy(doubled), Scaled(1.5)
        sweep = Sweep([("doubled", functools.partial(ClassicASAMI, S, A, a0=a0)),
                       ("scaled", functools.partial(ClassicASAMI, S, A, a0=scaled))],
                      ["aibo"], seeds=2, duration=25.0, snapshots=2)
        frames.append(sweep.run(store=path))
        with ResultStore(path) as store:
            counts.append(store.count())
        assert sweep.last_run.written == (4 if not frames[1:] else 0)
    assert counts == [4, 4, 4]
    assert all(len(f) == len(frames[0]) for f in frames)


def test_the_key_is_taken_after_the_snapshot_interval_is_set(tmp_path):
    """Two sweeps differing only in their snapshots are different trials (the interval is in the key)."""
    five = Sweep([("c", functools.partial(ClassicASAMI, S, A))], ["aibo"], seeds=1, duration=30.0, snapshots=5)
    two = Sweep([("c", functools.partial(ClassicASAMI, S, A))], ["aibo"], seeds=1, duration=30.0, snapshots=2)
    assert "snapshot_interval=6.0" in five.settings()["c"]["aibo"]
    assert "snapshot_interval=15.0" in two.settings()["c"]["aibo"]
    path = tmp_path / "r.sqlite"
    first = five.run(store=path)
    second = two.run(store=path)
    assert two.last_run.done == 0 and two.last_run.written == 1
    assert len(first) == 6 and len(second) == 3  # 5 and 2 snapshots, and the final models


def _trial():
    key = dict(configuration="c", settings="C()", domain="aibo", state_dependent=False, domain_repr="Aibo()",
               seed="0/0", duration=30.0)
    return dict(key, params="{}", sensor_floor=1.0, action_floor=1.0, fit_seconds=0.1, trial_seconds=0.2,
                n_observations=10, success=True, reason="")


SNAP = dict(snapshot=0, final=True, t=30.0, sensor_error=2.0, action_error=1.0, scale_consistency=0.0, success=True)


def test_a_failed_write_is_rolled_back(tmp_path):
    """A trial whose snapshots cannot be written leaves nothing: not a trial row without its snapshots."""
    with ResultStore(tmp_path / "r.sqlite") as store:
        with pytest.raises(Exception):
            store.write_trial(_trial(), [SNAP, SNAP])  # the same snapshot twice: the primary key refuses it
        assert store.count() == 0 and store.finished_keys() == set()
        with pytest.raises(KeyError):
            store.write_trial(_trial(), [{"snapshot": 0}])  # a snapshot without its columns
        assert store.count() == 0
        assert store.write_trial(_trial(), [SNAP]) is True  # the trial is still to be written, and is
        assert store.count() == 1 and len(store.rows()) == 1


def test_trial_seeds_streamed_are_the_spawned_seeds():
    spawned = np.random.SeedSequence(7).spawn(5)
    streamed = TrialSeeds(7, 5)
    assert len(streamed) == 5 and [seed_key(s) for s in streamed] == [seed_key(s) for s in spawned]
    for a, b in zip(streamed, spawned):
        assert np.array_equal(a.generate_state(4), b.generate_state(4))
    assert seed_key(streamed[-1]) == seed_key(spawned[-1])


def test_a_million_seeds_start_at_once(tmp_path):
    start = time.perf_counter()
    sweep = Sweep([("c", functools.partial(ClassicASAMI, S, A))], ["aibo"], seeds=1_000_000, duration=25.0,
                  snapshots=1, batch_size=1)
    assert sweep.n_trials == 1_000_000
    seen = []

    def stop_after_three(done, total):
        seen.append(total)
        if done == 3:
            raise KeyboardInterrupt

    path = tmp_path / "r.sqlite"
    with ThreadPoolExecutor(max_workers=1) as pool, pytest.raises(KeyboardInterrupt):
        sweep.run(store=path, executor=pool, progress=stop_after_three)
    assert time.perf_counter() - start < 60.0  # a materialised million took 123 s and 1.7 GB before the first
    assert seen[0] == 1_000_000 and sweep.last_run.written == 3
    with ResultStore(path) as store:
        assert 3 <= store.count() <= 3 + 4  # what was in flight when stopped, no more


@pytest.mark.parametrize(
    "text, message",
    [
        ("seeds = [-1]", "seeds[0]: a seed is a non-negative integer"),
        ("seeds = [1, 1]", "seeds: the seeds must be distinct"),
        ("seeds = 0", "seeds: a count must lie in"),
        ("seed = -3", "seed: the master seed is a non-negative integer"),
        ("duration = -1.0", "duration: needs a positive number"),
        ("duration = inf", "duration: needs a positive number"),
        ("snapshots = true", "snapshots: needs a count"),
        ('domains = [3]', "domains[0]: needs a domain name"),
        ('[[configuration]]\nlabel = "y"\nsensor = "poly:100000"', "bad basis 'poly:100000': the size must lie in 1..200"),
        ('[[configuration]]\nlabel = "y"\naction = "rbf:1000000"', "the size must lie in 1..1000"),
        ('[[configuration]]\nlabel = "y"\naction = "rbf:500"', "more than the 200 allowed"),
        ('[[configuration]]\nlabel = "y"\nsensor = {a = 1}', "'y': sensor: needs a basis string"),
        ('[[configuration]]\nlabel = "y"\nestimator = 3', "estimator: unknown estimator 3"),
        ('[[configuration]]\nlabel = 5', "label: needs a label"),
        ('[[configuration]]\nlabel = "y"\ngamma = [[[[[[[[1]]]]]]]]', "'y': gamma: nested more than"),
        ("x = " + "[" * 100_000 + "]" * 100_000, "nested too deep"),
    ],
)
def test_configuration_errors_refused_before_any_trial(tmp_path, text, message):
    base = "" if text.startswith("domains") else 'domains = ["aibo"]\n'
    # the first table of the file comes after every top-level key (TOML puts later keys in the table)
    body = text if text.startswith("[[") else text + '\n[[configuration]]\nlabel = "x"'
    if text.startswith("x = "):
        body = 'domains = ["aibo"]\n' + text
        base = ""
    config = tmp_path / "bad.toml"
    config.write_text(base + body + "\n")
    with pytest.raises(ValueError) as caught:
        load_config(config)
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_the_sweep_file_must_be_a_regular_file(tmp_path):
    import os

    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    start = time.perf_counter()
    with pytest.raises(ValueError, match="not a regular file"):
        load_config(fifo)
    with pytest.raises(ValueError, match="not a regular file"):
        load_config("/dev/urandom")
    assert time.perf_counter() - start < 5.0
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * (1 << 20) + "\n")
    with pytest.raises(ValueError, match="more than the"):
        load_config(big)


def test_trial_seed_keys_without_making_the_seeds():
    seeds = TrialSeeds(12, 1000)
    assert list(seeds.keys()) == [seed_key(s) for s in seeds]
    start = time.perf_counter()
    assert sum(1 for _ in TrialSeeds(0, 1_000_000).keys()) == 1_000_000
    assert time.perf_counter() - start < 10.0


def test_bad_seeds_in_python_are_refused_before_any_trial():
    make = functools.partial(ClassicASAMI, S, A)
    with pytest.raises(ValueError, match=r"seeds\[0\]: a seed is a non-negative integer, got -1"):
        Sweep([("c", make)], ["aibo"], seeds=[-1])
    with pytest.raises(ValueError, match="seed: a seed is a non-negative integer"):
        Sweep([("c", make)], ["aibo"], seeds=3, seed=-2)
    with pytest.raises(TypeError, match="seeds must be a count or a sequence"):
        Sweep([("c", make)], ["aibo"], seeds="many")


def test_a_store_that_cannot_be_opened_is_a_store_error(tmp_path, monkeypatch):
    import sqlite3

    import asami_prob.experiments.store as store_module
    from asami_prob.experiments.store import StoreError

    path = tmp_path / "corrupt.sqlite"
    path.write_bytes(b"SQLite format 3\x00" + bytes(range(256)) * 16)
    with pytest.raises(StoreError, match="not a results store, or a damaged one") as caught:
        ResultStore(path)
    assert isinstance(caught.value, sqlite3.DatabaseError) and isinstance(caught.value, ValueError)

    def read_only(*args, **kwargs):
        raise sqlite3.OperationalError("attempt to write a readonly database")

    monkeypatch.setattr(store_module.sqlite3, "connect", read_only)
    with pytest.raises(StoreError, match="cannot write there"):
        ResultStore(tmp_path / "r.sqlite")


def test_streamed_executors_refill_their_window_and_give_the_serial_numbers(monkeypatch):
    """More batches than the window holds: each finished batch lets one more in, nothing lost or doubled."""
    from distributed import Client, LocalCluster

    import asami_prob.experiments.sweep_running as running

    monkeypatch.setattr(running, "IN_FLIGHT_PER_WORKER", 1)

    def sweep():
        return Sweep([("c", functools.partial(ClassicASAMI, S, A))], ["aibo"], seeds=6, duration=25.0,
                     snapshots=2, batch_size=1)

    columns = ["configuration", "seed", "snapshot", "sensor_error", "action_error"]

    def numbers(frame):
        return frame[columns].sort_values(["seed", "snapshot"]).reset_index(drop=True)

    serial = numbers(sweep().run())
    assert len(serial) == 6 * 3
    with ThreadPoolExecutor(max_workers=2) as pool:
        assert numbers(sweep().run(executor=pool)).equals(serial)
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            assert numbers(sweep().run(executor=client)).equals(serial)
