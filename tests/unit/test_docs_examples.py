"""Every example in README.md and docs/: each YAML block is a valid scenario, each Python block
compiles, and each ``sitl-bridge`` command (in a shell block or inline in the text) parses with
the real command line, naming files that exist. Nothing is flown: quick."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
import yaml

from sitl_bridge.cli import build_parser, join_negative_coordinates
from sitl_bridge.scenario import load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"^( *)```(\w*)\n(.*?)^\1```", re.S | re.M)


def _blocks(kind: str) -> list[tuple[str, str]]:
    out = []
    for page in PAGES:
        for m in BLOCK.finditer(page.read_text()):
            if m.group(2) == kind:
                indent = len(m.group(1))
                text = "\n".join(ln[indent:] for ln in m.group(3).splitlines())
                out.append((f"{page.name}:{page.read_text()[: m.start()].count(chr(10)) + 1}",
                            text))  # fmt: skip
    return out


def _commands() -> list[tuple[str, str]]:
    """``sitl-bridge ...`` commands of the shell blocks (continuations joined, comments and
    ``&&`` chains split) and of inline code spans."""
    found = []
    for where, text in _blocks("sh"):
        for line in text.replace("\\\n", " ").splitlines():
            line = re.sub(r"\s#.*$", "", line).strip().rstrip("&").strip()
            for part in line.split("&&"):
                if part.strip().startswith("sitl-bridge "):
                    found.append((where, part.strip()))
    for page in PAGES:
        for m in re.finditer(r"`(sitl-bridge [^`]+)`", page.read_text()):
            text = " ".join(m.group(1).split())
            if len(text.split()) > 2 and not re.search(r"[A-Z]{3,}|\.\.\.|\[|\|", text):
                found.append((page.name, text))  # a whole command, not a synopsis or a name
    return found


YAML_BLOCKS = _blocks("yaml")
COMMANDS = _commands()


def test_the_docs_have_examples_to_check():
    assert len(YAML_BLOCKS) >= 1 and len(_blocks("python")) >= 1
    assert len(COMMANDS) >= 14  # measured: 26


@pytest.mark.parametrize(("where", "text"), YAML_BLOCKS, ids=[w for w, _ in YAML_BLOCKS])
def test_every_yaml_example_is_a_valid_scenario(where, text):
    """A block with a ``name:`` is a whole scenario; one without is a fragment of one (a key
    shown alone), which must still be YAML."""
    if not re.search(r"^name:", text, re.M):
        assert isinstance(yaml.safe_load(text), dict), where
        return
    parse_scenario(text, where)  # raises ScenarioError, naming the key, if not


@pytest.mark.parametrize(("where", "text"), _blocks("python"))
def test_every_python_example_compiles(where, text):
    compile(text, where, "exec")


@pytest.mark.parametrize(("where", "command"), COMMANDS, ids=[c for _, c in COMMANDS])
def test_every_command_parses(where, command):
    argv = shlex.split(command)[1:]
    try:
        args = build_parser().parse_args(join_negative_coordinates(argv))
    except SystemExit as exc:
        if exc.code == 0:  # --version, --help
            return
        pytest.fail(f"{where}: {command!r} does not parse (exit {exc.code})")
    for name in ("scenario", "scenarios"):
        paths = getattr(args, name, None)
        for path in [paths] if isinstance(paths, str) else paths or []:
            if path.startswith("scenarios/"):
                files = sorted(ROOT.glob(path))
                assert files, f"{where}: {path} names no shipped scenario"
                for f in files:
                    load_scenario(f)  # a shipped scenario that exists and is valid
