"""Do the tests catch the seven changes of issue 21? Each applied to a copy of the repository, its tests run.

    python benchmarks/mutations.py [--only NAME ...] [--no-baseline] [--keep]

Each mutation is one edit, found by a source string that must occur exactly once (so the script
fails loudly, naming the file, when the code it mutates has moved or changed). For each, the
repository is copied to a temporary folder (the working tree as it is, without ``.git`` and
caches; this checkout is never edited), the edit applied there, and the test files that should
catch it run there with ``pytest -x -q -p no:cacheprovider`` (the default run's options from
``pyproject.toml``: doctests, ``-m 'not slow'``). Caught: pytest reports a failed test (exit
status 1). Any other status (a collection error, an internal error, an interrupt) stops the script.

Numba's cache is fresh in every copy (``NUMBA_CACHE_DIR`` inside it, no ``__pycache__`` copied):
a cached kernel is not recompiled when a module it inlines changes, so a cache carried over could
hide a mutation. The seconds therefore include compiling the kernels the tests use.

First, unless ``--no-baseline``, the unmutated copy runs every listed test file: they must pass,
or a "caught" below would say nothing.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Mutation:
    name: str
    path: str  # the file it edits, from the repository's root
    old: str  # found exactly once
    new: str
    tests: tuple[str, ...]  # the test files that should catch it


MUTATIONS = (
    Mutation(
        "Joseph form -> short form P - K h^T P (kernel update)",
        "asami_prob/estimators/kernels/kalman.py",
        "p[i, j] = p[i, j] - (ki * u[j] + u[i] * kj) + s_var * (ki * kj)",
        "p[i, j] = p[i, j] - ki * u[j]",  # P - K u^T, u = P h: P - K h^T P
        ("tests/test_kalman.py", "tests/test_pinned.py"),
    ),
    Mutation(
        "MAX_REJECTIONS = 2 (noise.py)",
        "asami_prob/estimators/noise.py",
        "\nMAX_REJECTIONS = 1\n",
        "\nMAX_REJECTIONS = 2\n",
        ("tests/test_noise.py",),
    ),
    Mutation(
        "MAX_RUN = 2 (divergence.py)",
        "asami_prob/estimators/divergence.py",
        "\nMAX_RUN = 1\n",
        "\nMAX_RUN = 2\n",
        ("tests/test_divergence.py",),
    ),
    Mutation(
        "stuck run of exactly the limit not skipped (>= to >)",
        "asami_prob/screening.py",
        "long = lengths >= length",
        "long = lengths > length",
        ("tests/test_screening.py",),
    ),
    Mutation(
        "sweep key taken before the snapshot interval is set",
        "asami_prob/experiments/sweep_core.py",
        """                interval = self._interval(duration)
                if interval is not None:
                    try:
                        prototype.set_params(snapshot_interval=interval)
                    except ValueError as exc:
                        raise ValueError(f"configuration {label!r}: cannot set the snapshot interval: {exc}") from None
                # the key after the interval is set: two sweeps that differ only in it are different trials
                settings = settings_key(prototype, label)
                params = json.dumps(params_key(prototype, label), sort_keys=True)
""",
        """                settings = settings_key(prototype, label)
                params = json.dumps(params_key(prototype, label), sort_keys=True)
                interval = self._interval(duration)
                if interval is not None:
                    try:
                        prototype.set_params(snapshot_interval=interval)
                    except ValueError as exc:
                        raise ValueError(f"configuration {label!r}: cannot set the snapshot interval: {exc}") from None
""",
        ("tests/test_sweep_keys.py", "tests/test_sweep.py"),
    ),
    Mutation(
        "store commits a failed trial instead of rolling back",
        "asami_prob/experiments/store.py",
        'self.db.execute("COMMIT" if kind is None else "ROLLBACK")',
        'self.db.execute("COMMIT")',
        ("tests/test_sweep_keys.py", "tests/test_sweep.py"),
    ),
    Mutation(
        "drift-domain action error without its offset m",
        "asami_prob/evaluation.py",
        "design = np.column_stack([learned, np.ones_like(learned)])",
        "design = np.column_stack([learned, np.zeros_like(learned)])",  # lstsq: m = 0, k alone
        ("tests/test_evaluation.py",),
    ),
)

IGNORE = shutil.ignore_patterns(".git", "__pycache__", ".pytest_cache", ".hypothesis", "*.egg-info", "site", ".venv")


def copy_repository(into: Path) -> Path:
    target = into / "repo"
    shutil.copytree(ROOT, target, ignore=IGNORE, symlinks=True)
    return target


def source(mutation: Mutation, repo: Path) -> str:
    """The text of the file ``mutation`` edits in ``repo``, its source string checked to occur exactly once."""
    text = (repo / mutation.path).read_text(encoding="utf-8")
    count = text.count(mutation.old)
    if count != 1:
        raise SystemExit(f"{mutation.name}: the source string is found {count} times in {mutation.path}, not once:"
                         f" the code has moved; update benchmarks/mutations.py\n{mutation.old}")
    return text


def apply(mutation: Mutation, repo: Path) -> None:
    text = source(mutation, repo)
    (repo / mutation.path).write_text(text.replace(mutation.old, mutation.new), encoding="utf-8")


def run_tests(repo: Path, tests) -> tuple[int, float, str]:
    """pytest on ``tests`` in ``repo``: (exit status, seconds, the first failed test or '')."""
    env = dict(os.environ, PYTHONPATH=str(repo), NUMBA_CACHE_DIR=str(repo / ".numba_cache"))
    env.pop("PYTEST_ADDOPTS", None)
    command = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests]
    start = time.monotonic()
    done = subprocess.run(command, cwd=repo, env=env, capture_output=True, text=True)
    seconds = time.monotonic() - start
    failed = re.findall(r"^(?:FAILED|ERROR) (\S+)", done.stdout, flags=re.MULTILINE)
    if done.returncode not in (0, 1):
        sys.stdout.write(done.stdout[-4000:] + done.stderr[-4000:])
        raise SystemExit(f"pytest exited with status {done.returncode} (not a test failure) on {' '.join(tests)}")
    return done.returncode, seconds, failed[0] if failed else ""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--only", nargs="+", metavar="WORD", help="the mutations whose name contains one of these words")
    parser.add_argument("--no-baseline", action="store_true", help="skip the run of the unmutated copy")
    parser.add_argument("--keep", action="store_true", help="keep the temporary copies (their paths are printed)")
    args = parser.parse_args(argv)
    chosen = [m for m in MUTATIONS if not args.only or any(w.lower() in m.name.lower() for w in args.only)]
    for m in chosen:  # every source string checked on this checkout before anything runs
        source(m, ROOT)
    rows = []
    scratch = Path(tempfile.mkdtemp(prefix="asami_mutations_"))
    try:
        if not args.no_baseline:
            files = sorted({f for m in chosen for f in m.tests})
            status, seconds, failed = run_tests(copy_repository(scratch / "baseline"), files)
            print(f"baseline (no mutation): {' '.join(files)}: {'passed' if status == 0 else 'FAILED ' + failed}"
                  f" in {seconds:.0f} s", flush=True)
            if status != 0:
                raise SystemExit("the unmutated tests fail: fix that first")
        for number, mutation in enumerate(chosen):
            repo = copy_repository(scratch / f"m{number}")
            apply(mutation, repo)
            status, seconds, failed = run_tests(repo, mutation.tests)
            rows.append((mutation.name, ", ".join(Path(f).name for f in mutation.tests),
                         "yes" if status == 1 else "NO", f"{seconds:.0f}", failed.split("::")[-1] if failed else "-"))
            print(f"{mutation.name}: {'caught by ' + failed if status == 1 else 'NOT caught'} ({seconds:.0f} s)",
                  flush=True)
    finally:
        if args.keep:
            print(f"copies kept in {scratch}")
        else:
            shutil.rmtree(scratch, ignore_errors=True)
    header = ("mutation", "test files", "caught", "seconds", "first failing test")
    widths = [max(len(str(r[i])) for r in (header, *rows)) for i in range(len(header))]
    print()
    for row in (header, tuple("-" * w for w in widths), *rows):
        print("  ".join(str(cell).ljust(w) for cell, w in zip(row, widths)).rstrip())
    return 0 if all(r[2] == "yes" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
