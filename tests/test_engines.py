"""The engines' contract at the edges: no writable compile cache, one compile whatever the arrays' flags."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from numba.core.dispatcher import Dispatcher

from asami_prob import Log
from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.estimators.kernels import classic, jit, kalman, linear
from asami_prob.models import RBF, Polynomial
from asami_prob.sims import Aibo

ROOT = Path(__file__).resolve().parents[1]

#: numba finds no place to cache (no writable NUMBA_CACHE_DIR, package directory or home): its
#: locators all refuse, which is what this does, before the library is imported. The simulators'
#: own compiled loop (``asami_prob.sims.compiled``) is imported too: it compiles the same way.
NO_CACHE = """
import warnings
import numba.core.caching as caching
caching.CacheImpl._locator_classes = []
warnings.simplefilter("always")
with warnings.catch_warnings(record=True) as caught:
    import numpy as np
    from asami_prob import Log
    from asami_prob.estimators import ClassicASAMI, KalmanASAMI
    from asami_prob.estimators.kernels.jit import CacheWarning
    from asami_prob.sims import compiled  # its loops are set up at import, through the same fallback
    from asami_prob.models import Polynomial
    t = np.arange(600) * 0.05  # 30 s: a sine of a state, read through a cubic, commands every 2 s
    command = np.where(np.arange(600) % 40 == 0, np.sin(t / 3.0), np.nan)
    log = Log(t=t, command=command, observation=20.0 + 10.0 * np.sin(t / 2.0) + 0.1 * np.cos(7.0 * t))
    {fit}
print(sum(issubclass(w.category, CacheWarning) for w in caught), len(caught))
"""


def _run(fit: str) -> tuple[int, int]:
    code = textwrap.dedent(NO_CACHE).format(fit=fit)
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=600,
                         env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr[-2000:]
    cache_warnings, total = (int(v) for v in out.stdout.split())
    return cache_warnings, total


def test_without_a_writable_cache_the_library_imports_with_one_warning_and_runs():
    """The readable engine needs no compile: it runs; the compiled steps are set up to compile in memory."""
    cache_warnings, _ = _run('est = ClassicASAMI(Polynomial(3), Polynomial(4), engine="python").fit(log)')
    assert cache_warnings == 1


@pytest.mark.slow
def test_without_a_writable_cache_the_compiled_engine_compiles_in_memory():
    """Both estimators compiled in memory (about a minute of CPU): still one warning, no error."""
    cache_warnings, _ = _run("ClassicASAMI(Polynomial(3), Polynomial(4)).fit(log); "
                             "KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)")
    assert cache_warnings == 1


def _compiled_steps():
    for module in (classic, kalman, linear, jit):
        for name, value in vars(module).items():
            if isinstance(value, Dispatcher) and value.py_func.__module__ == module.__name__:
                yield f"{module.__name__}.{name}", value


def test_one_specialisation_of_each_step_whatever_the_arrays_flags():
    """A log's arrays are read-only, a screened log's writable, a streaming call's inputs Python floats or
    numpy scalars or ints: the steps see one type each (kernels.jit.plain, float()), so each compiles once."""
    log = Aibo().simulate(30.0, 1)
    readings = log.observation.copy()
    readings[np.flatnonzero(~np.isnan(readings))[50]] = 1e9  # skipped by the screening: its arrays are new
    screened = Log(t=log.t, command=log.command, observation=readings)
    for cls in (ClassicASAMI, KalmanASAMI):
        for a_log in (log, screened):
            with pytest.warns(Warning) if a_log is screened else _nothing():
                est = cls(Polynomial(3), RBF(4)).fit(a_log)
            est.on_command(31, 3)  # ints
            est.on_observation(np.float64(31.1), np.int64(30))
            est.sensor_model, est.history.snapshots
    for name, dispatcher in _compiled_steps():
        assert len(dispatcher.signatures) <= 1, (name, dispatcher.signatures)


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False
