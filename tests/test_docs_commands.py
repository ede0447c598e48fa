"""Every command in a shell block of README.md, CONTRIBUTING.md and docs/*.md works (issue 30).

- A ```sh block (also bash, shell, console) is a little script: its commands run in turn from
  one fresh folder per document that links the repository's `benchmarks/`, `examples/` and
  `tests/`, so later commands read what earlier ones wrote; each must exit 0. `stsf` commands
  and pipes of them (`stsf a | stsf b > FILE`) run in this process, so the toolkit is imported
  once; other commands (`python SCRIPT`) through bash.
- Blocks of docs/results.md and blocks fenced ```sh dry-run hold long runs and are checked
  without running them: an `stsf` command whose parser has `--dry-run` runs with it (the real
  front half: inputs loaded and validated, the job list built, nothing written) unless it
  names data outside the repository; every other `stsf` command is parsed by the real parser;
  `make X` is expanded by `make -n X` and the `stsf` lines of its recipe are checked the same
  way; `python SCRIPT` must name an existing script.
- Lines that are neither `stsf`, `make` nor `python` in a dry block (`dask`, a peer's binary)
  are not checked. A failure names the document and the line.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import shutil
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from stsf.benchmarks.cli import _command_of, build_parser, main
from stsf.benchmarks.errors import UsageError

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [
    "README.md",
    "CONTRIBUTING.md",
    *(f"docs/{p.name}" for p in sorted((ROOT / "docs").glob("*.md"))),
]
DRY_DOCUMENTS = {"docs/results.md"}
SHELL_FENCES = {"sh", "bash", "shell", "console"}
FENCE = re.compile(r"^```([^\n]*)\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)
PREFIXES = re.compile(r"^(?:/usr/bin/time(?: -v)?\s+|nice(?: -n \d+)?\s+|\.venv/bin/)+")
LINKED = ("benchmarks", "examples", "tests")
BIN = Path(sys.executable).parent


@dataclass(frozen=True)
class Command:
    where: str  # document:line of the command's first line
    text: str  # continuation lines joined


@dataclass(frozen=True)
class Block:
    where: str
    dry: bool
    commands: tuple[Command, ...]


def logical_lines(body: str, first_line: int, doc: str) -> Iterator[Command]:
    """The block's commands: comment-only and blank lines dropped, `\\` continuations joined."""
    pending: list[str] = []
    start = first_line
    for offset, line in enumerate(body.splitlines()):
        stripped = line.strip()
        if not pending:
            start = first_line + offset
            if not stripped or stripped.startswith("#"):
                continue
        if stripped.endswith("\\"):
            pending.append(stripped[:-1])
            continue
        pending.append(stripped)
        yield Command(f"{doc}:{start}", " ".join(pending))
        pending = []
    if pending:
        yield Command(f"{doc}:{start}", " ".join(pending))


def blocks_of(doc: str, text: str | None = None) -> list[Block]:
    """The shell blocks of a document (`text` given: that text under the document's name)."""
    text = (ROOT / doc).read_text(encoding="utf-8") if text is None else text
    found = []
    for match in FENCE.finditer(text):
        info = match.group(1).split()
        if not info or info[0] not in SHELL_FENCES:
            continue
        line = text.count("\n", 0, match.start(2)) + 1
        dry = doc in DRY_DOCUMENTS or "dry-run" in info[1:]
        commands = tuple(logical_lines(match.group(2), line, doc))
        found.append(Block(f"{doc}:{line - 1}", dry, commands))
    return found


# ----------------------------------------------------------------------------- dry checks


def _outside_repo(argv: list[str]) -> bool:
    """Whether the command reads data that does not ship with the repository."""
    return any("../" in arg or arg.startswith("/") for arg in argv)


DRY_RUNS_DONE: set[tuple[str, ...]] = set()  # the same sweep is quoted in several places
# A dry run generates every instance of the sweep; beyond this many robots in all (families x
# robot counts x seeds) that takes seconds to minutes, so larger sweeps are only parsed.
DRY_RUN_ROBOTS = 2000


def _too_large(args: object) -> bool:
    robots = sum(getattr(args, "robots", None) or [0])
    families = getattr(args, "family", None) or getattr(args, "families", None) or ["paper"]
    seeds = getattr(args, "seeds", None) or 1
    seeds = len(seeds) if isinstance(seeds, list) else int(seeds)
    return robots * len(families) * seeds > DRY_RUN_ROBOTS


def check_stsf(argv: list[str], where: str) -> str:
    """Parse `argv` (after `stsf`) with the real parser; run it with --dry-run where the command
    has one and its data ships with the repository. Returns what was done; fails naming
    `where`."""
    command = _command_of(argv)
    if command is None:
        pytest.fail(f"{where}: `stsf {shlex.join(argv)}`: no such command")
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            args = build_parser(command).parse_args(argv)
    except UsageError as exc:  # the toolkit's parser: one line, no exit
        pytest.fail(f"{where}: `stsf {shlex.join(argv)}`: {exc}")
    except SystemExit as exc:  # --help, --version
        if exc.code:
            pytest.fail(f"{where}: `stsf {shlex.join(argv)}`: {err.getvalue().strip()}")
        return "help"
    if not hasattr(args, "dry_run") or _outside_repo(argv) or _too_large(args):
        return "parsed"
    if tuple(argv) in DRY_RUNS_DONE:
        return "dry-run"
    out, err = io.StringIO(), io.StringIO()
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main([*argv, "--dry-run"])
    finally:
        os.chdir(cwd)
    if code != 0:
        pytest.fail(f"{where}: `stsf {shlex.join(argv)} --dry-run` exit {code}: {err.getvalue()}")
    assert "dry run:" in out.getvalue(), f"{where}: the dry run printed no summary"
    DRY_RUNS_DONE.add(tuple(argv))
    return "dry-run"


FAKE_STSF = """#!/bin/sh
for a in "$@"; do printf '%s\\037' "$a"; done >> "$STSF_DOCS_LOG"
printf '\\036' >> "$STSF_DOCS_LOG"
"""


def make_commands(argv: list[str], where: str, scratch: Path) -> list[list[str]]:
    """The `stsf` command lines the recipe of `make ARGV` runs, read off `make -n`: the recipe
    is executed with `.venv/bin/` pointing at stand-ins (stsf records its arguments, every
    other tool does nothing)."""
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    proc = subprocess.run(
        ["make", "-n", "--no-print-directory", "-o", ".venv/.installed-stamp", *argv],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        pytest.fail(f"{where}: `make {shlex.join(argv)}`: {proc.stderr.strip()}")
    fake = scratch / "bin"
    fake.mkdir(exist_ok=True)
    (fake / "stsf").write_text(FAKE_STSF)
    for tool in ("python", "pip", "ruff", "mypy"):
        (fake / tool).write_text("#!/bin/sh\nexit 0\n")
    for tool in fake.iterdir():
        tool.chmod(0o755)
    recipe = proc.stdout.replace(f"{ROOT}/.venv/bin/", f"{fake}/").replace(".venv/bin/", f"{fake}/")
    # a recursive $(MAKE) line: make -n has already expanded its commands
    recipe = "\n".join(line for line in recipe.splitlines() if not re.match(r"^\S*make\s", line))
    log = scratch / "stsf-calls"
    log.write_text("")
    env = {**os.environ, "STSF_DOCS_LOG": str(log)}
    run = subprocess.run(
        ["bash", "-c", recipe], cwd=ROOT, env=env, capture_output=True, text=True, check=False
    )
    if run.returncode != 0:
        pytest.fail(f"{where}: the recipe of `make {shlex.join(argv)}` failed: {run.stderr}")
    calls = [call.split("\x1f")[:-1] for call in log.read_text().split("\x1e")[:-1]]
    return calls


def check_dry(command: Command, scratch: Path) -> list[str]:
    """Check one command of a dry block; returns what was done per `stsf` call."""
    done = []
    for segment in command.text.split(" | "):
        argv = shlex.split(PREFIXES.sub("", segment.strip()), comments=True)
        if not argv:
            continue
        program, rest = argv[0], argv[1:]
        if program == "stsf":
            done.append(check_stsf(rest, command.where))
        elif program == "make":
            for call in make_commands(rest, command.where, scratch):
                done.append(check_stsf(call, f"{command.where} (make {shlex.join(rest)})"))
        elif program == "python" and rest:
            if not (ROOT / rest[0]).is_file():
                pytest.fail(f"{command.where}: `{segment.strip()}`: no such script {rest[0]}")
            done.append("script exists")
    return done


# ----------------------------------------------------------------------------- runs


def stsf_pipeline(text: str) -> tuple[list[list[str]], str | None] | None:
    """`stsf ... [| stsf ...] [> FILE]` as its stages and the file; None for anything else."""
    lexer = shlex.shlex(text, posix=True, punctuation_chars="|>")
    lexer.whitespace_split = True
    lexer.commenters = "#"
    tokens = list(lexer)
    target = None
    if len(tokens) > 2 and tokens[-2] == ">":
        tokens, target = tokens[:-2], tokens[-1]
    stages: list[list[str]] = [[]]
    for token in tokens:
        if token == "|":
            stages.append([])
        elif token in (">", ">>", "|&", "||"):
            return None
        else:
            stages[-1].append(token)
    if any(not stage or stage[0] != "stsf" for stage in stages):
        return None
    return [stage[1:] for stage in stages], target


@contextlib.contextmanager
def standard_input(text: str) -> Iterator[None]:
    saved, sys.stdin = sys.stdin, io.StringIO(text)
    try:
        yield
    finally:
        sys.stdin = saved


def run_in_process(stages: list[list[str]], target: str | None, folder: Path) -> tuple[int, str]:
    """Run `stsf` stages in this process (one import of the toolkit for all of them), each
    reading the last one's output; returns the exit code and the failing stage's stderr."""
    data, cwd = "", os.getcwd()
    os.chdir(folder)
    try:
        for argv in stages:
            out, err = io.StringIO(), io.StringIO()
            redirected = contextlib.redirect_stdout(out), contextlib.redirect_stderr(err)
            with standard_input(data), redirected[0], redirected[1]:
                try:
                    code = main(argv)
                except SystemExit as exc:  # --version, --help
                    code = exc.code if isinstance(exc.code, int) else 2
            if code != 0:
                return code, err.getvalue()
            data = out.getvalue()
        if target is not None:
            Path(target).write_text(data, encoding="utf-8")
    finally:
        os.chdir(cwd)
    return 0, ""


def run_block(block: Block, folder: Path) -> None:
    """Run the block's commands in turn from `folder`: `stsf` pipelines in this process, other
    commands (`python SCRIPT`) through bash, `make X` lines dry."""
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}"}
    for command in block.commands:
        if shlex.split(command.text, comments=True)[:1] == ["make"]:
            check_dry(command, folder)  # make targets are long: their recipe, dry
            continue
        pipeline = stsf_pipeline(command.text)
        if pipeline is not None:
            code, stderr = run_in_process(*pipeline, folder)
        else:
            proc = subprocess.run(
                ["bash", "-c", f"set -o pipefail; {command.text}"],
                cwd=folder,
                env=env,
                capture_output=True,
                text=True,
                timeout=600,
                check=False,
            )
            code, stderr = proc.returncode, proc.stderr
        if code != 0:
            tail = "\n".join(stderr.strip().splitlines()[-5:])
            pytest.fail(f"{command.where}: `{command.text}` exit {code}:\n{tail}")


def run_folder(tmp_path: Path) -> Path:
    folder = tmp_path / "work"
    folder.mkdir()
    for name in LINKED:
        (folder / name).symlink_to(ROOT / name)
    return folder


# ----------------------------------------------------------------------------- tests


@pytest.mark.parametrize("doc", [d for d in DOCUMENTS if d not in DRY_DOCUMENTS])
def test_documented_commands_run(doc, tmp_path):
    blocks = [b for b in blocks_of(doc) if not b.dry]
    if not blocks:
        pytest.skip(f"{doc} has no runnable block")
    if not (BIN / "stsf").exists():
        pytest.skip(f"no stsf next to {sys.executable}")
    folder = run_folder(tmp_path)
    for block in blocks:
        run_block(block, folder)


@pytest.mark.parametrize("doc", DOCUMENTS)
def test_documented_long_runs_check(doc, tmp_path):
    blocks = [b for b in blocks_of(doc) if b.dry]
    if not blocks:
        pytest.skip(f"{doc} has no dry-run block")
    for block in blocks:
        for command in block.commands:
            check_dry(command, tmp_path)


def test_every_document_has_its_commands():
    """The extraction finds what the README promises: the set-up and four examples."""
    readme = blocks_of("README.md")
    texts = [c.text for b in readme for c in b.commands]
    assert any(t.startswith("make demo ") for t in texts)
    assert any(t.startswith("make test ") for t in texts)
    for command in ("stsf bench", "stsf import movingai", "stsf import mapf-plan", "stsf show"):
        assert any(t.startswith(command) for t in texts), command
    assert len(Path(ROOT / "README.md").read_text(encoding="utf-8").splitlines()) <= 250
    results = [c for b in blocks_of("docs/results.md") for c in b.commands]
    assert sum(c.text.startswith(("stsf bench", "make bench")) for c in results) >= 10


def test_a_wrong_flag_or_command_fails_naming_the_line(tmp_path):
    doc = "docs/results.md"  # a dry document: parsed, not run
    text = "intro\n\n```sh\nstsf solve inst.json --planner stsf-1 --no-such-flag 3\n```\n"
    (command,) = blocks_of(doc, text)[0].commands
    with pytest.raises(pytest.fail.Exception, match=r"docs/results.md:4: .*no-such-flag"):
        check_dry(command, tmp_path)
    text = "```sh dry-run\nmake bench-nothing\nstsf frobnicate x\n```\n"
    make_line, unknown = blocks_of("README.md", text)[0].commands
    with pytest.raises(pytest.fail.Exception, match=r"README.md:2: .*bench-nothing"):
        check_dry(make_line, tmp_path)
    with pytest.raises(pytest.fail.Exception, match=r"README.md:3: .*no such command"):
        check_dry(unknown, tmp_path)
    folder = run_folder(tmp_path)
    text = "```sh\nstsf generate paper --robots 5 -o a.json\nstsf verify a.json missing.json\n```\n"
    with pytest.raises(pytest.fail.Exception, match=r"README.md:3: .*exit 2"):
        run_block(blocks_of("README.md", text)[0], folder)


def test_make_lines_check_the_recipe_commands(tmp_path):
    """`make bench-exact` is `stsf bench-exact ...`: parsed; `make test` runs no stsf."""
    assert make_commands(["bench-exact"], "x", tmp_path) == [
        ["bench-exact", "--robots", "12,20,40,80", "--time-limit", "60"]
    ]
    assert make_commands(["test"], "x", tmp_path) == []


def test_bench_dry_run_writes_nothing(tmp_path, capsys):
    out = tmp_path / "rows.csv"
    argv = ["bench", "--planners", "stsf-1,stsf-n", "--robots", "5", "--seeds", "2"]
    assert main([*argv, "--time-limit", "5", "-o", str(out), "--dry-run"]) == 0
    printed = capsys.readouterr().out
    assert "todo paper-n5-s2 stsf-n" in printed and "4 runs (4 to run, 0 in" in printed
    assert not out.exists() and not out.with_suffix(".jsonl").exists()
    bad = [*argv, "--time-limit", "5", "--option", "stsf-1.nonsense=1", "-o", str(out)]
    assert main([*bad, "--dry-run"]) == 2
    assert not out.exists()
