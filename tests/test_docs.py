"""The documentation's code runs, and its generated pages cover what they describe.

Every fenced block of `docs/` and of the README is one of: `python` (exec'd, in order, in
one namespace per page), `bash`/`sh`/`console` (each command run; in `console` blocks, the
lines after `$ `), or `toml`/`text`/`mermaid` (shown, not run). A page's blocks run in one
temporary working folder, so a later block reads what an earlier one wrote. A command is
run if it starts with `rrr3jax` (through `rrr3jax.cli.main`, in process, and must exit 0);
the only commands not run are installs, the test suite and the docs build
(`ALLOWED_UNRUN`). A block preceded by `<!-- docs-test: skip (reason) -->` is not run; the
skipped blocks are exactly `EXPECTED_SKIPS`. So a new block that cannot run fails here.

The generated parts (`docs/hooks.py`) are checked against the schema, the parser and the
status codes they are generated from.
"""

from __future__ import annotations

import importlib.util
import re
import shlex
from pathlib import Path
from typing import NamedTuple

import pytest

from rrr3jax import cli

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
RUN_LANGUAGES = {"python", "bash", "sh", "console"}
SHOWN_LANGUAGES = {"toml", "text", "mermaid"}
ALLOWED_UNRUN = (("pip", "install"), ("python", "-m", "pytest"), ("mkdocs",))
EXPECTED_SKIPS = {
    ("README.md", "pip install . && rrr3jax reproduce-paper --out paper-results"),
    ("getting-started.md", "pip install . && rrr3jax reproduce-paper --out paper-results"),
    ("tutorials/reproduce-paper.md", "rrr3jax reproduce-paper --out paper-results"),
}
FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,}|~{3,})\s*(?P<info>[^`]*?)\s*$")
SKIP = re.compile(r"^\s*<!--\s*docs-test:\s*skip\s*\((?P<reason>[^)]*)\)\s*-->\s*$")


class Block(NamedTuple):
    page: str  # relative to docs/ (README.md: the repository's)
    line: int  # of the opening fence, 1-based
    language: str
    code: str
    skip_reason: str | None


def page_blocks(path: Path) -> list[Block]:
    """The fenced blocks of a Markdown page, in order."""
    lines = path.read_text().splitlines()
    blocks, i = [], 0
    while i < len(lines):
        opening = FENCE.match(lines[i])
        if opening is None:
            i += 1
            continue
        indent, fence = opening["indent"], opening["fence"]
        previous = next((line for line in reversed(lines[:i]) if line.strip()), "")
        skip = SKIP.match(previous)
        body, j = [], i + 1
        while j < len(lines):
            closing = FENCE.match(lines[j])
            if closing and not closing["info"] and closing["fence"][0] == fence[0]:
                if len(closing["fence"]) >= len(fence):
                    break
            body.append(lines[j][len(indent) :] if lines[j].startswith(indent) else lines[j])
            j += 1
        assert j < len(lines), f"{path.name}:{i + 1}: a code block is not closed"
        language = opening["info"].split()[0] if opening["info"] else ""
        page = path.relative_to(DOCS if path.is_relative_to(DOCS) else REPO).as_posix()
        blocks.append(
            Block(page, i + 1, language, "\n".join(body) + "\n", skip and skip["reason"].strip())
        )
        i = j + 1
    return blocks


def commands(block: Block) -> list[str]:
    """The commands of a shell block: its lines (in `console` blocks, those after `$ `),
    continuation lines joined, comments and blank lines left out."""
    result, pending = [], ""
    for line in block.code.splitlines():
        if block.language == "console" and not pending:
            if not line.startswith("$ "):
                continue  # output
            line = line[2:]
        line = line.strip()
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        command, pending = (pending + line).strip(), ""
        if command and not command.startswith("#"):
            result.append(command)
    return result


def parts(command: str) -> list[list[str]]:
    """The words of each part of `a && b`."""
    return [shlex.split(part, comments=True) for part in command.split("&&")]


def is_allowed_unrun(words: list[str]) -> bool:
    return any(tuple(words[: len(prefix)]) == prefix for prefix in ALLOWED_UNRUN)


PAGES = [REPO / "README.md", *sorted(DOCS.rglob("*.md"))]
ALL_BLOCKS = [block for page in PAGES for block in page_blocks(page)]
RUN_PAGES = sorted(
    {b.page for b in ALL_BLOCKS if b.language in RUN_LANGUAGES and b.skip_reason is None}
)


def test_every_block_is_run_or_shown():
    """No block of an unknown language (which would be left out silently)."""
    known = RUN_LANGUAGES | SHOWN_LANGUAGES
    unknown = [f"{b.page}:{b.line} {b.language!r}" for b in ALL_BLOCKS if b.language not in known]
    assert not unknown, f"blocks of a language this test neither runs nor shows: {unknown}"
    assert RUN_PAGES, "found no runnable blocks under docs/"


def test_the_skipped_blocks_are_exactly_the_reproduce_paper_runs():
    skipped = [b for b in ALL_BLOCKS if b.skip_reason is not None]
    assert {(b.page, b.code.strip().splitlines()[0]) for b in skipped} == EXPECTED_SKIPS
    assert all(b.skip_reason for b in skipped), "say why a block is skipped"


def test_every_shell_command_is_rrr3jax_or_an_allowed_one():
    """Commands that are neither run (`rrr3jax ...`) nor allowed to stay unrun fail here,
    before any is run."""
    bad = [
        f"{b.page}:{b.line}: {command}"
        for b in ALL_BLOCKS
        if b.language in RUN_LANGUAGES - {"python"} and b.skip_reason is None
        for command in commands(b)
        for words in parts(command)
        if not (words[:1] == ["rrr3jax"] or is_allowed_unrun(words))
    ]
    assert not bad, f"commands the docs test cannot run: {bad}"


@pytest.mark.parametrize("page", RUN_PAGES)
def test_page_runs(page, tmp_path, monkeypatch, capsys):
    """Every block of `page`, in order, in one working folder and one namespace."""
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": f"docs.{page}"}
    for block in (b for b in ALL_BLOCKS if b.page == page and b.skip_reason is None):
        where = f"{page}:{block.line}"
        if block.language == "python":
            exec(compile(block.code, where, "exec"), namespace)
        elif block.language in RUN_LANGUAGES:
            for command in commands(block):
                for words in parts(command):
                    if words[:1] == ["rrr3jax"]:
                        code = cli.main(words[1:])
                        out = capsys.readouterr()
                        assert code == 0, f"{where}: {' '.join(words)} exited {code}:\n{out.err}"
                    else:
                        assert is_allowed_unrun(words), f"{where}: cannot run {words}"


# --- the generated pages ------------------------------------------------------------------


@pytest.fixture(scope="module")
def hooks():
    spec = importlib.util.spec_from_file_location("docs_hooks", DOCS / "hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_generation_marker_has_a_generator(hooks):
    used = {
        name
        for page in DOCS.rglob("*.md")
        for name in re.findall(r"<!-- generated: ([\w-]+) -->", page.read_text())
    }
    assert used == set(hooks.GENERATORS)


def test_config_reference_has_a_row_for_every_key(hooks):
    from rrr3jax.robots import config_schema

    text = hooks.config_reference()
    for section, fields in config_schema._SECTIONS.items():
        assert f"## `[{section}]`" in text
        for key, spec in fields.items():
            rows = [row for row in hooks.config_rows(section, fields, {}) if row[0] == f"`{key}`"]
            assert len(rows) == 1, f"{section}.{key}"
            if spec.kind == "table" and spec.fields:
                assert f"### `[{section}.{key}]`" in text
                for sub in spec.fields:
                    assert f"| `{sub}` |" in text


def test_config_reference_meanings_come_from_the_docstrings(hooks):
    """Every key of the sections read into documented classes has a docstring meaning:
    a new key without one (or a renamed attribute) fails here."""
    from rrr3jax.robots import config_schema

    meanings = hooks.key_meanings()
    missing = [
        f"{section}.{key}"
        for section in hooks._DOCUMENTED_IN
        for key, spec in hooks._schema_fields(section).items()
        if spec.kind != "table" and f"{section}.{key}" not in meanings
    ]
    assert not missing, f"keys no docstring documents: {missing}"
    assert set(hooks._DOCUMENTED_IN) >= set(config_schema._SECTIONS)


def test_cli_reference_has_every_command_and_option(hooks):
    parser = cli._parser()
    text = hooks.cli_reference()
    for name, command in hooks._commands(parser).items():
        assert f"## `rrr3jax {name}`" in text
        for action in command._actions:
            for flag in action.option_strings:
                if flag in ("-h", "--help"):
                    continue
                assert f"`{flag}" in text or f", {flag}" in text, f"{name} {flag}"
    assert set(hooks._commands(parser)) == set(cli.COMMANDS)


def test_status_table_lists_every_code(hooks):
    from rrr3jax.dynamics import base

    codes = hooks.status_codes()
    assert [c for c, *_ in codes] == sorted(base.STATUS_NAMES)
    for code, constant, name, _ in codes:
        assert getattr(base, constant) == code and base.STATUS_NAMES[code] == name
