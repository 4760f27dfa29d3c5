"""Runs every notebook in examples/ against a live server with nbclient, as a reader would
run it top to bottom, and checks what it shows: no cell raises (each notebook's last cells
assert what its text claims), and the rich displays are there (a run, comparison or
study as HTML, each figure as SVG, the matplotlib figure as an image). The executed
notebooks are written to OUT_DIR.

Usage: python run_notebooks.py BASE_URL OUT_DIR
"""

import os
import pathlib
import sys

import nbformat
from nbclient import NotebookClient

base, out = sys.argv[1], pathlib.Path(sys.argv[2])
out.mkdir(parents=True, exist_ok=True)
os.environ["QUADSIM_URL"] = base  # the kernels inherit it

notebooks = sorted(pathlib.Path("examples").glob("*.ipynb"))
assert len(notebooks) >= 3, notebooks
for path in notebooks:
    nb = nbformat.read(path, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), f"{path}: committed with outputs"
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": "examples"}}).execute()
    kinds = [set(o.get("data", {})) for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    shown = set().union(*kinds)
    assert "text/html" in shown, f"{path}: no rich display of a run, comparison or study"
    assert "image/svg+xml" in shown, f"{path}: no figure drawn inline"
    if "matplotlib" in path.read_text():
        assert "image/png" in shown, f"{path}: its own matplotlib figure is not shown"
    nbformat.write(nb, out / path.name)
    print(f"{path.name}: {len(nb.cells)} cells ran, outputs {sorted(shown)}")
