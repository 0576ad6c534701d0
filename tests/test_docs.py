"""The documentation site builds without a warning, and the Python on its pages runs.

``mkdocs build --strict`` fails on a broken link, a missing page or anchor, and an API
reference (``::: asami_prob...``) that does not resolve. The build takes about 10 s.
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.rglob("*.md"))


def _python_blocks(path: Path) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", path.read_text(encoding="utf-8"), flags=re.S | re.M)


def test_the_site_builds_in_strict_mode(tmp_path):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings_handlers.python")
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"), "-d", str(tmp_path / "site")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1", "PYTHONPATH": str(ROOT)},
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-4000:]
    assert (tmp_path / "site" / "index.html").exists()
    # every API page rendered its objects (an empty page would build silently)
    api = (tmp_path / "site" / "api" / "estimators" / "index.html").read_text(encoding="utf-8")
    assert "KalmanASAMI" in api and "ClassicASAMI" in api


def test_every_page_is_in_the_nav():
    """A page left out of mkdocs.yml's nav is not reachable; the nav names no missing page."""
    yaml = pytest.importorskip("yaml")

    def files(entry):
        if isinstance(entry, str):
            yield entry
        elif isinstance(entry, dict):
            for value in entry.values():
                yield from files(value)
        else:
            for value in entry:
                yield from files(value)

    nav = set(files(yaml.safe_load((ROOT / "mkdocs.yml").read_text())["nav"]))
    pages = {p.relative_to(DOCS).as_posix() for p in PAGES}
    assert nav == pages, (sorted(pages - nav), sorted(nav - pages))


@pytest.mark.parametrize(
    "page", [p for p in PAGES if _python_blocks(p)], ids=lambda p: p.relative_to(DOCS).as_posix()
)
def test_page_python_runs(page, tmp_path, monkeypatch, capsys):
    """Each page's Python blocks, in order, in one namespace, in a scratch folder (benchmarks/ importable, as from the root)."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    namespace: dict = {}
    for block in _python_blocks(page):
        exec(compile(block, str(page), "exec"), namespace)
    capsys.readouterr()


def test_every_script_and_file_the_docs_name_exists():
    """A number is quoted with the command that measured it: that script, test or notebook must exist."""
    texts = [p.read_text(encoding="utf-8") for p in PAGES]
    texts += [(ROOT / name).read_text(encoding="utf-8") for name in ("README.md", "ARCHITECTURE.md")]
    named = set()
    for text in texts:
        named |= set(re.findall(r"\b((?:benchmarks|tests|notebooks|asami_prob)/[\w/]+\.(?:py|ipynb|toml|json|csv))", text))
    assert len(named) > 30
    missing = sorted(name for name in named if not (ROOT / name).exists())
    assert not missing, missing


def test_the_sweep_file_page_documents_every_key_and_its_example_loads(tmp_path):
    """docs/sweep_file.md is the sweep file's schema (issue 26): each top-level key the loader takes is in its
    table, and its example file loads as written."""
    from asami_prob.experiments.sweep import load_config
    from asami_prob.experiments.sweep_config import _TOP_LEVEL

    text = (DOCS / "sweep_file.md").read_text(encoding="utf-8")
    table = text.split("## Top-level keys", 1)[1].split("\n## ", 1)[0]
    for key in _TOP_LEVEL:
        assert f"| `{key}` |" in table or f"| `[[{key}]]` |" in table, key
    example = re.findall(r"^```toml\n(.*?)^```", text, flags=re.S | re.M)[0]
    (tmp_path / "example.toml").write_text(example, encoding="utf-8")
    sweep = load_config(tmp_path / "example.toml")
    assert len(sweep.configurations) == example.count("[[configuration]]")
