"""Run a notebook's code cells in order and store each cell's figures as its outputs (PNG).

No Jupyter needed: the cells run in one namespace, as ``tests/test_notebooks.py`` runs them, and
every figure a cell creates is saved into that cell's outputs, so the committed notebook shows
its plots without being run. Usage: ``python notebooks/execute.py notebooks/domains.ipynb``.

A notebook with a fast mode (its code reads ``ASAMI_FULL``) is written back in place only for its
full run (``ASAMI_FULL=1``): run fast, it is written to a copy in a temporary folder, whose path is
printed, so a quick look never overwrites the committed full-run outputs. ``--out DIR`` writes the
executed copies into ``DIR`` instead, whatever the mode.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import io
import json
import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


#: Resolution of the stored figures (the notebooks' figures are read on screen).
DPI = 120


def has_fast_mode(notebook: dict) -> bool:
    """Whether the notebook's code switches between a fast and a full run on ``ASAMI_FULL``."""
    return any("ASAMI_FULL" in "".join(c["source"]) for c in notebook["cells"] if c["cell_type"] == "code")


def destination(path: Path, notebook: dict, out: Path | None = None) -> Path:
    """Where the executed notebook goes: ``out``, in place, or (a fast run) a temporary copy."""
    if out is not None:
        return Path(out) / path.name
    if has_fast_mode(notebook) and os.environ.get("ASAMI_FULL") != "1":
        return Path(tempfile.mkdtemp(prefix="asami-notebook-")) / path.name
    return path


def execute(path: Path, out: Path | None = None) -> Path:
    """Run ``path``'s code cells, store their printed output and figures; returns where it was written."""
    path = Path(path)
    notebook = json.loads(path.read_text())
    target = destination(path, notebook, out)
    namespace: dict = {}
    count = 0
    for cell in notebook["cells"]:
        if cell["cell_type"] != "code":
            continue
        count += 1
        before = set(plt.get_fignums())
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            exec(compile("".join(cell["source"]), str(path), "exec"), namespace)
        outputs = []
        if printed.getvalue():
            outputs.append({"output_type": "stream", "name": "stdout", "text": printed.getvalue().splitlines(True)})
        for number in sorted(set(plt.get_fignums()) - before):
            buffer = io.BytesIO()
            plt.figure(number).savefig(buffer, format="png", dpi=DPI, bbox_inches="tight")
            outputs.append(
                {
                    "output_type": "display_data",
                    "data": {"image/png": base64.b64encode(buffer.getvalue()).decode("ascii"), "text/plain": ["<Figure>"]},
                    "metadata": {},
                }
            )
        cell["outputs"] = outputs
        cell["execution_count"] = count
    plt.close("all")
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(notebook, indent=1, ensure_ascii=False) + "\n")
    return target


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("notebooks", nargs="+", type=Path, help="the .ipynb files to run")
    parser.add_argument("--out", type=Path, default=None, help="write the executed copies into this folder")
    arguments = parser.parse_args(argv)
    for path in arguments.notebooks:
        target = execute(path, arguments.out)
        if target == path:
            print(f"executed {path} (written in place)")
        else:
            fast = "" if arguments.out is not None else " (fast mode: set ASAMI_FULL=1 to rewrite the committed outputs)"
            print(f"executed {path}: written to {target}{fast}")


if __name__ == "__main__":
    main()
