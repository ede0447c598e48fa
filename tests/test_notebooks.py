"""The analysis notebooks run top to bottom on small sizes, in this virtualenv's interpreter.

The kernel is started from a kernel spec written into the test's temporary directory whose argv
is `sys.executable -m ipykernel_launcher`, so the notebooks use exactly the interpreter running
the tests (the project's .venv under `make test`) whatever kernels the user has installed, and
nothing outside the temporary directory is touched.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import nbformat
import pytest
from jupyter_client.kernelspec import KernelSpecManager
from jupyter_client.manager import KernelManager
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
NAMES = ("01-walkthrough.ipynb", "02-tradeoff.ipynb", "03-scaling.ipynb", "04-maps.ipynb")

# Small sizes through the notebooks' parameter cells (each reads these variables).
SMALL = {
    "01-walkthrough.ipynb": {
        "STSF_N": "8",
        "STSF_TIME_LIMIT": "10",
        "STSF_GIF_FPS": "4",
        "STSF_GIF_SECONDS": "2",
    },
    "02-tradeoff.ipynb": {"STSF_N": "60", "STSF_SEEDS": "3", "STSF_K": "12"},
    "03-scaling.ipynb": {
        "STSF_PLANNERS": "sequential,stsf-1,stsf-n",
        "STSF_ROBOTS": "5,8",
        "STSF_SEEDS": "1",
        "STSF_TIME_LIMIT": "10",
    },
    "04-maps.ipynb": {"STSF_AGENTS": "30", "STSF_PLANNERS": "stsf-n,stsf-lns"},
}


def venv_kernel(folder: Path) -> KernelManager:
    """A kernel manager whose only kernel spec runs `sys.executable` (this venv's python)."""
    spec = folder / "kernels" / "stsf-test"
    spec.mkdir(parents=True)
    argv = [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"]
    (spec / "kernel.json").write_text(
        json.dumps({"argv": argv, "display_name": "stsf tests", "language": "python"})
    )
    specs = KernelSpecManager(kernel_dirs=[str(folder / "kernels")], ensure_native_kernel=False)
    return KernelManager(kernel_name="stsf-test", kernel_spec_manager=specs)


def run_notebook(name: str, tmp_path: Path) -> nbformat.NotebookNode:
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    # One extra cell reports the kernel's interpreter (only in this in-memory copy).
    nb.cells.append(nbformat.v4.new_code_cell("import sys; print(sys.executable)"))
    client = NotebookClient(
        nb,
        km=venv_kernel(tmp_path),
        timeout=180,
        resources={"metadata": {"path": str(NOTEBOOKS)}},
    )
    client.execute()
    return nb


def _outputs(nb, kind: str) -> list:
    return [
        o
        for cell in nb.cells
        if cell.cell_type == "code"
        for o in cell.outputs
        if kind in o.get("data", {}) or o.get("output_type") == kind
    ]


@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs_on_small_sizes(name, tmp_path, monkeypatch):
    for key, value in SMALL[name].items():
        monkeypatch.setenv(key, value)
    monkeypatch.setenv("STSF_NB_OUT", str(tmp_path / "out"))
    monkeypatch.setenv("STSF_RESULTS", str(tmp_path / "absent.csv"))  # 03: its own tiny sweep
    monkeypatch.setenv("PYDEVD_DISABLE_FILE_VALIDATION", "1")
    # The kernel imports the checkout under test even where it is not pip-installed.
    path = os.environ.get("PYTHONPATH", "")
    monkeypatch.setenv("PYTHONPATH", str(NOTEBOOKS.parent) + (os.pathsep + path if path else ""))
    nb = run_notebook(name, tmp_path)

    interpreter = nb.cells[-1].outputs[0]["text"].strip()
    assert Path(interpreter) == Path(sys.executable)
    assert not [o for o in _outputs(nb, "error")]
    images = _outputs(nb, "image/png")
    printed = "".join(o["text"] for o in _outputs(nb, "stream"))
    if name == "01-walkthrough.ipynb":
        assert list((tmp_path / "out").glob("*.gif")), "the walkthrough writes its GIF"
        assert _outputs(nb, "image/gif") and len(images) == 2, printed  # a frame, a diagram
    elif name == "02-tradeoff.ipynb":
        # Fig. 1: at 60 robots seed 3 improves over several iterations.
        assert len(images) == 1, printed
    elif name == "03-scaling.ipynb":
        assert (tmp_path / "out" / "results.csv").exists()
        assert len(images) == 2, printed  # Fig. 5, and both profiles in one figure
    else:
        assert printed.count("valid") >= 4 and "INVALID" not in printed, printed
        assert "congestion" in printed and "avoid-endpoints" in printed
        # the paths on the map, and R_A against LaCAM3 from the committed results
        assert len(images) == 2, printed


@pytest.mark.parametrize("name", NAMES)
def test_notebooks_are_committed_clean(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(not c.outputs and c.execution_count is None for c in code)
    assert code[0].source.startswith("# Parameters")
