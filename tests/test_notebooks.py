"""Every notebook's code cells run, in order, and draw their figures (Agg backend)."""

import json
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs(path, tmp_path):
    cells = json.loads(path.read_text())["cells"]
    namespace = {}
    for cell in cells:
        if cell["cell_type"] == "code":
            exec(compile("".join(cell["source"]), str(path), "exec"), namespace)
    figures = [namespace[name] for name in namespace if name.startswith("fig")]
    assert figures, "the notebook draws figures"
    for i, figure in enumerate(figures):
        figure.savefig(tmp_path / f"{i}.png")
        assert (tmp_path / f"{i}.png").stat().st_size > 1000
    plt.close("all")


def test_there_is_a_notebook():
    assert NOTEBOOKS


# ---- notebooks/execute.py: a fast run never overwrites the committed outputs ----


def _executor():
    import importlib.util

    spec = importlib.util.spec_from_file_location("notebook_execute", NOTEBOOKS[0].parent / "execute.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _tiny_notebook(path, fast_mode: bool):
    source = ["import os\n", 'FULL = os.environ.get("ASAMI_FULL") == "1"\n'] if fast_mode else []
    source += ["import matplotlib.pyplot as plt\n", "fig, ax = plt.subplots()\n", "ax.plot([0, 1], [0, 1])\n", "print('ran')\n"]
    cell = {"cell_type": "code", "execution_count": None, "metadata": {}, "outputs": [], "source": source}
    notebook = {"cells": [cell], "metadata": {}, "nbformat": 4, "nbformat_minor": 5}
    path.write_text(json.dumps(notebook))
    return path.read_text()


def test_fast_run_writes_a_copy_not_the_committed_notebook(tmp_path, monkeypatch):
    execute = _executor()
    monkeypatch.delenv("ASAMI_FULL", raising=False)
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr(execute.tempfile, "tempdir", str(tmp_path / "tmp"))  # the copy's folder, cleaned up
    committed = _tiny_notebook(tmp_path / "study.ipynb", fast_mode=True)
    target = execute.execute(tmp_path / "study.ipynb")
    assert (tmp_path / "study.ipynb").read_text() == committed
    assert target.parent.parent == tmp_path / "tmp" and target.name == "study.ipynb"
    outputs = json.loads(target.read_text())["cells"][0]["outputs"]
    assert [o["output_type"] for o in outputs] == ["stream", "display_data"]
    plt.close("all")


def test_full_run_and_notebooks_without_fast_mode_are_written_in_place(tmp_path, monkeypatch):
    execute = _executor()
    monkeypatch.setenv("ASAMI_FULL", "1")
    committed = _tiny_notebook(tmp_path / "study.ipynb", fast_mode=True)
    assert execute.execute(tmp_path / "study.ipynb") == tmp_path / "study.ipynb"
    assert (tmp_path / "study.ipynb").read_text() != committed
    monkeypatch.delenv("ASAMI_FULL")
    _tiny_notebook(tmp_path / "plain.ipynb", fast_mode=False)
    assert execute.execute(tmp_path / "plain.ipynb") == tmp_path / "plain.ipynb"
    assert json.loads((tmp_path / "plain.ipynb").read_text())["cells"][0]["outputs"]
    out = execute.execute(tmp_path / "plain.ipynb", out=tmp_path / "elsewhere")
    assert out == tmp_path / "elsewhere" / "plain.ipynb" and out.exists()
    plt.close("all")


def test_committed_figures_are_stored_at_110_dpi_or_more():
    """Every figure a committed notebook holds is a PNG written at >= 110 dpi (issue 26: 80 dpi was unreadable)."""
    import base64
    import struct

    assert _executor().DPI >= 110
    for path in NOTEBOOKS:
        images = [output["data"]["image/png"] for cell in json.loads(path.read_text())["cells"]
                  for output in cell.get("outputs", []) if "image/png" in output.get("data", {})]
        assert images, f"{path.name} holds no figure"
        for image in images:
            png = base64.b64decode("".join(image) if isinstance(image, list) else image)
            at = png.find(b"pHYs")  # pixels per metre, x then y, then unit 1 (metre)
            assert at > 0, f"{path.name}: a figure without its resolution"
            per_metre, _, unit = struct.unpack(">IIB", png[at + 4:at + 13])
            assert unit == 1 and per_metre * 0.0254 >= 110, (path.name, per_metre * 0.0254)
