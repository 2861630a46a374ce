"""MkDocs hook: the pages that are generated from the code, so they cannot drift from it.

A page asks for a generated part with a marker comment on a line of its own:

- `<!-- generated: config-reference -->`: every key of the config format, from the
  schema tables of `rrr3jax.robots.config_schema` (type, shape, bounds, default, unit, where it
  applies), the meanings from the docstrings of `rrr3jax.robots.params` and `rrr3jax.robots.config`;
- `<!-- generated: cli-reference -->`: every command and option of the `rrr3jax`
  parser (`rrr3jax.cli._parser()`) with its help, and each command module's docstring;
- `<!-- generated: status-codes -->`: the status codes of `rrr3jax.dynamics.base`;
- `<!-- generated: packaged-robots -->`: the TOML of every packaged robot (`rrr3jax.robots`).

`tests/test_docs.py` imports this file to check that the generated parts cover
every key, option and code.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import re

MARKER = "<!-- generated: {} -->"


# --- shared -------------------------------------------------------------------------------


def _cell(text: str) -> str:
    """Text for a Markdown table cell: one line, pipes escaped outside code spans (inside
    them a table does not split, and an escape would show)."""
    pieces = re.split(r"(`[^`]*`)", " ".join(str(text).split()))
    return "".join(p if p.startswith("`") else p.replace("|", "\\|") for p in pieces)


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _docstring_parts(obj) -> tuple[str, dict[str, str]]:
    """`(text, {attribute: description})` of a Google-style docstring."""
    from griffe import Docstring

    text, attributes = [], {}
    for section in Docstring(inspect.getdoc(obj) or "").parse("google", warnings=False):
        if section.kind.value == "text":
            text.append(section.value)
        elif section.kind.value == "attributes":
            attributes |= {a.name: a.description for a in section.value}
    return "\n\n".join(text), attributes


def _without_shape(description: str) -> str:
    """A docstring attribute's description without its leading shape, `(3,) ...`."""
    return re.sub(r"^\(\d*(?:, ?\d+)*,?\)\s*", "", description)


# --- config reference ---------------------------------------------------------------------

_KINDS = {
    "real": "float",
    "int": "integer",
    "sign": "integer (1 or -1)",
    "choice": "string",
    "path": "string (file path)",
    "table": "table",
}


# Where the meaning of each section's keys is documented: the class the section is read
# into, and the attribute of a key where its name differs from the key.
_DOCUMENTED_IN = {
    "geometry": (
        "rrr3jax.robots.params.Geometry",
        {"proximal": "proximal_length", "distal": "distal_length"},
    ),
    "inertia": ("rrr3jax.robots.params.Inertia", {}),
    "environment": ("rrr3jax.robots.params.RobotParams", {}),
    "initial": (
        "rrr3jax.robots.config.Config",
        {"pose": "initial_pose", "velocity": "initial_velocity"},
    ),
    "model": ("rrr3jax.robots.config.ModelConfig", {}),
    "controller": ("rrr3jax.robots.config.ControllerConfig", {}),
    "controller.trajectory": ("rrr3jax.robots.config.TrajectoryConfig", {}),
    "simulation": ("rrr3jax.robots.config.SimulationConfig", {}),
}
# Keys whose units another class documents.
_SEE_ALSO = {
    "controller.kp": ("rrr3jax.controllers.Gains", "kp"),
    "controller.kd": ("rrr3jax.controllers.Gains", "kd"),
}


def _object(path: str):
    module, name = path.rsplit(".", 1)
    return getattr(importlib.import_module(module), name)


def _attributes(path: str) -> dict[str, str]:
    """`{attribute: description}` of a class's docstring, `a, b: ...` entries split."""
    described = {}
    for names, description in _docstring_parts(_object(path))[1].items():
        for name in names.split(","):
            described[name.strip()] = _without_shape(description)
    return described


def key_meanings() -> dict[str, str]:
    """`{"section.key": meaning}` of every key some docstring documents (see `_DOCUMENTED_IN`)."""
    meanings = {}
    for section, (path, renamed) in _DOCUMENTED_IN.items():
        attributes = _attributes(path)
        for key in _schema_fields(section):
            text = attributes.get(renamed.get(key, key), "")
            if f"{section}.{key}" in _SEE_ALSO:
                other, attribute = _SEE_ALSO[f"{section}.{key}"]
                text = " ".join(p for p in (text, _attributes(other).get(attribute, "")) if p)
            if text:
                meanings[f"{section}.{key}"] = text
    return meanings


def _schema_fields(section: str) -> dict:
    """The schema's `{key: spec}` of a section (`controller.trajectory` for the table)."""
    from rrr3jax.robots import config_schema as schema

    top, _, sub = section.partition(".")
    fields = schema._SECTIONS[top]
    return fields[sub].fields if sub else fields


def section_texts() -> dict[str, str]:
    """The paragraph that introduces each section: the text of the docstring of the class
    it is read into (none for `[initial]`, whose keys are fields of `Config`)."""
    texts = {s: _docstring_parts(_object(p))[0] for s, (p, _) in _DOCUMENTED_IN.items()}
    texts["environment"] = "The environment of the robot."
    texts["initial"] = "The state of the platform at t = 0."
    return texts


def _shape(spec) -> str:
    if spec.kind in ("choice", "path", "table") or spec.kind == "int":
        return ""
    shape = (
        "()"
        if spec.shape == ()
        else f"({', '.join(map(str, spec.shape))}{',' * (len(spec.shape) == 1)})"
    )
    return f"{shape} or ()" if spec.broadcast else shape


def _default(spec, required) -> str:
    if spec.default is required:
        return "required"
    if spec.default is None:
        return "not set"
    if isinstance(spec.default, dict):
        return ""
    if isinstance(spec.default, tuple):
        return "[" + ", ".join(f"{v:g}" for v in spec.default) + "]"
    if isinstance(spec.default, str):
        return f'"{spec.default}"'
    return f"{spec.default:g}" if isinstance(spec.default, float) else str(spec.default)


def _bounds(spec) -> str:
    if spec.low is None or spec.low == float("-inf") or spec.kind not in ("real", "int"):
        return ""
    return f"{'>' if spec.strict else '>='} {spec.low:g}"


def _unit_and_what(spec) -> tuple[str, str]:
    """The units in the schema's `what` (bracketed) and the rest of it."""
    units = re.findall(r"\[([^\]]*)\]", spec.what)
    rest = re.sub(r"\s*\[[^\]]*\]", "", spec.what).strip()
    return ", ".join(units), rest


def config_rows(section: str, fields: dict, meanings: dict[str, str]) -> list[list[str]]:
    """One row per key of a section: key, type, shape, default, bounds, unit, applies when,
    meaning."""
    from rrr3jax.robots import config_schema as schema

    rows = []
    for name, spec in fields.items():
        if spec.kind == "table" and spec.fields is not None:
            meaning = f"a table, see [{section}.{name}] below"
        else:
            meaning = meanings.get(f"{section}.{name}", "")
        unit, what = _unit_and_what(spec)
        meaning = meaning or what
        if not unit and spec.kind != "table":  # the units the docstring states, if any
            unit = ", ".join(re.findall(r"\[([^\]]*)\]", meaning))
        kind = _KINDS[spec.kind]
        if spec.kind == "choice":
            kind = " or ".join(f'`"{c}"`' for c in schema._choices(spec))
        applies = f"kind = {' or '.join(map(repr, spec.only_for))}" if spec.only_for else ""
        rows.append(
            [
                f"`{name}`",
                kind,
                _shape(spec),
                _default(spec, schema._REQUIRED),
                _bounds(spec),
                unit,
                applies.replace("'", '"'),
                meaning,
            ]
        )
    return rows


CONFIG_HEADER = ["key", "type", "shape", "default", "bounds", "unit", "applies when", "meaning"]


def config_reference() -> str:
    """Markdown of every section and key of the config format."""
    from rrr3jax.robots import config_schema as schema

    meanings, texts = key_meanings(), section_texts()
    parts = []
    for section, fields in schema._SECTIONS.items():
        optional = section in schema._OPTIONAL_SECTIONS
        parts.append(f"## `[{section}]`\n")
        parts.append(("Optional section. " if optional else "Required section. ") + texts[section])
        parts.append(_table(CONFIG_HEADER, config_rows(section, fields, meanings)))
        for name, spec in fields.items():
            if spec.kind == "table" and spec.fields is not None:
                key = f"{section}.{name}"
                parts.append(f"### `[{key}]`\n")
                parts.append(texts.get(key, ""))
                parts.append(_table(CONFIG_HEADER, config_rows(key, spec.fields, meanings)))
    return "\n\n".join(parts)


# --- command-line reference ---------------------------------------------------------------


def _commands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _value(action: argparse.Action) -> str:
    if action.nargs == 0 or not action.option_strings:  # a flag, or a positional's own name
        return ""
    if action.choices is not None:
        return "{" + ", ".join(map(str, action.choices)) + "}"
    value = action.metavar or action.dest.upper()
    return f"{value} [{value} ...]" if action.nargs == "+" else value


def _option_default(action: argparse.Action) -> str:
    if action.required:
        return "required"
    if action.default in (None, False, argparse.SUPPRESS, [], ""):
        return ""
    return f"`{action.default}`"


def _help(action: argparse.Action) -> str:
    text = action.help or ""
    if "%(" in text:
        text = text % dict(vars(action), default=action.default)
    return text


def cli_rows(parser: argparse.ArgumentParser, actions) -> list[list[str]]:
    """One row per argument: its flags (or name), value, default and help."""
    rows = []
    for action in actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        name = ", ".join(action.option_strings) or (action.metavar or action.dest)
        rows.append([f"`{name}`", _value(action), _option_default(action), _help(action)])
    return rows


def _groups(parser: argparse.ArgumentParser):
    """`(title, actions)` of each argument group that has arguments to show."""
    for group in parser._action_groups:
        actions = [
            a
            for a in group._group_actions
            if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))
        ]
        if actions:
            yield group.title, actions


CLI_HEADER = ["argument", "value", "default", "help"]


def cli_reference() -> str:
    """Markdown of the `rrr3jax` command line: every command and argument."""
    from rrr3jax import cli

    parser = cli._parser()
    parts = [f"```text\n{parser.format_usage().strip()}\n```"]
    for title, actions in _groups(parser):
        parts.append(f"**{title}**")
        parts.append(_table(CLI_HEADER, cli_rows(parser, actions)))
    for name, command in _commands(parser).items():
        parts.append(f"## `rrr3jax {name}`\n")
        summary = (command.description or "").rstrip(".")
        parts.append(summary[:1].upper() + summary[1:] + ".")
        module = importlib.import_module(cli.COMMANDS[name][0])
        # the module docstring's summary restates the usage; its body says more
        body = inspect.cleandoc(module.__doc__ or "").partition("\n\n")[2].strip()
        if body:
            parts.append(body)
        parts.append(f"```text\n{command.format_usage().strip()}\n```")
        for title, actions in _groups(command):
            parts.append(f"**{title}**")
            parts.append(_table(CLI_HEADER, cli_rows(command, actions)))
    return "\n\n".join(parts)


# --- status codes -------------------------------------------------------------------------


def status_codes() -> list[tuple[int, str, str, str]]:
    """`(code, constant, name, comment)` of every status code of `rrr3jax.dynamics.base`,
    the comment being the one on the constant's line."""
    from rrr3jax.dynamics import base

    source = inspect.getsource(base)
    comments = dict(re.findall(r"^([A-Z_]+) = \d+[ \t]*(?:#[ \t]*(.*))?$", source, re.M))
    constants = {
        value: name
        for name, value in vars(base).items()
        if name.isupper() and isinstance(value, int) and value in base.STATUS_NAMES
    }
    return [
        (code, constants[code], text, comments.get(constants[code], ""))
        for code, text in sorted(base.STATUS_NAMES.items())
    ]


def status_table() -> str:
    """Markdown table of the status codes."""
    rows = [[str(c), f"`{n}`", f'"{t}"', comment] for c, n, t, comment in status_codes()]
    return _table(["code", "constant", "`STATUS_NAMES`", "meaning"], rows)


def packaged_robots() -> str:
    """Markdown of the TOML text of every packaged robot (`rrr3jax.robots`)."""
    from rrr3jax import robots

    return "\n\n".join(
        f"### `{name}`\n\n```toml\n{robots.text(name).strip()}\n```" for name in robots.names()
    )


GENERATORS = {
    "config-reference": config_reference,
    "cli-reference": cli_reference,
    "status-codes": status_table,
    "packaged-robots": packaged_robots,
}


def on_page_markdown(markdown: str, page, config, files) -> str:
    """Replaces each generation marker of a page by what it stands for."""
    for name, generate in GENERATORS.items():
        marker = MARKER.format(name)
        if marker in markdown:
            markdown = markdown.replace(marker, generate())
    return markdown
