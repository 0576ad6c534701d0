"""The README's tour runs as written, its links lead somewhere, and it stays a README."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def test_readme_python_example_runs(capsys, tmp_path, monkeypatch):
    """Every Python block, in order, in one namespace, in a scratch folder (the tour writes and reads files)."""
    monkeypatch.chdir(tmp_path)
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)
    assert len(blocks) >= 5, "the README's tour: simulate and fit, your CSV, save and load, compare, sweep"
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, str(README), "exec"), namespace)
    out = capsys.readouterr().out
    assert "Evaluation(" in out and "Diagnosis of KalmanASAMI" in out and "KalmanASAMI   sensor" in out
    assert (tmp_path / "heater_models.json").exists() and (tmp_path / "results.sqlite").exists()


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text()
    commands = re.findall(r"```\n(python3 -m venv .*?)\n```", README.read_text(encoding="utf-8"))
    test_command = [c for c in commands if "pytest" in c]
    assert len(test_command) == 1 and test_command[0] in ci


def test_readme_links_point_at_files():
    """The README is not part of the docs build, so its relative links are checked here."""
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", README.read_text(encoding="utf-8"))
    local = [t for t in targets if "://" not in t]
    assert local, "the README links the docs"
    missing = [t for t in local if not (ROOT / t).exists()]
    assert not missing, missing


def test_readme_stays_short():
    """About 250 lines: what it is, the two commands, a tour; the rest lives in docs/ (issue 26)."""
    assert len(README.read_text(encoding="utf-8").splitlines()) <= 250


def test_readme_and_the_notebooks_page_list_every_notebook():
    """Issue 26 found the README listing 2 of 5 notebooks: each one is named in both places, and the count too."""
    names = sorted(p.name for p in (ROOT / "notebooks").glob("*.ipynb"))
    words = {5: "Five", 6: "Six", 7: "Seven", 8: "Eight", 9: "Nine"}
    for path in (README, ROOT / "docs" / "guide" / "notebooks.md"):
        text = path.read_text(encoding="utf-8")
        assert [n for n in names if f"`{n}`" not in text] == [], path.name
        assert f"{words[len(names)]} notebooks" in text, (path.name, len(names))


def test_license_citation_and_python_version_agree():
    """Issue 26: a LICENSE file, a CITATION.cff, a stated Python version; the four places say the same."""
    import tomllib

    yaml = __import__("pytest").importorskip("yaml")
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    assert (ROOT / "LICENSE").read_text(encoding="utf-8").startswith("BSD 3-Clause License")
    assert project["license"]["text"] == citation["license"] == "BSD-3-Clause"
    assert citation["version"] == project["version"]
    assert project["requires-python"] == ">=3.11"
    assert "Python 3.11 or later" in README.read_text(encoding="utf-8")
