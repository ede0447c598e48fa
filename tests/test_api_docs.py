"""docs/API.md is executed: every ```pycon block, in order, in one namespace, in a temp dir."""

from __future__ import annotations

import doctest
import re
from pathlib import Path

import pytest

API_DOC = Path(__file__).resolve().parents[1] / "docs" / "API.md"
FENCE = re.compile(r"^```pycon\n(.*?)^```$", re.MULTILINE | re.DOTALL)
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def pycon_blocks(text: str) -> list[tuple[int, str]]:
    """(line number of the first line, text) of every ```pycon block."""
    return [(text.count("\n", 0, m.start(1)), m.group(1)) for m in FENCE.finditer(text)]


def test_every_block_is_a_doctest():
    blocks = pycon_blocks(API_DOC.read_text(encoding="utf-8"))
    assert len(blocks) >= 15
    for lineno, block in blocks:
        assert block.lstrip().startswith(">>>"), f"docs/API.md:{lineno + 1}: not a doctest"
    # Only pycon blocks are run: no other fence may hide a Python example.
    assert "```python" not in API_DOC.read_text(encoding="utf-8")


def test_api_examples_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    parser = doctest.DocTestParser()
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    globs: dict = {"__name__": "api_docs"}
    for lineno, block in pycon_blocks(API_DOC.read_text(encoding="utf-8")):
        test = parser.get_doctest(block, globs, "docs/API.md", str(API_DOC), lineno)
        runner.run(test, clear_globs=False)
        globs = test.globs  # DocTest copies its globals: carry them to the next block
    failed, attempted = runner.summarize(verbose=False)
    assert attempted > 50
    if failed:
        pytest.fail(f"{failed} of {attempted} examples in docs/API.md failed (output above)")
