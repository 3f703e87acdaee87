"""The CLI explains itself (issue 14 item 6): a walk over the whole ``exo-codmp`` argparse tree.

The parser is built exactly as :func:`exo_codmp.cli.main` builds it (:func:`build_parser`: the
built-in commands and every ``exo_codmp.cli`` entry point, i.e. the virtual bench's), and the
walk recurses into every sub-parser. The rules, checked on every command and option:

Commands (the root, every command and every sub-command):
  * a description: one paragraph of plain text (no blank line, no reST: no backtick, so no
    literal and no role such as :mod:, no ``::`` literal-block marker, no bold; no ``%%``,
    which argparse prints doubled in a description);
  * every sub-command has a one-line help in its parent's command list (no backtick).

Options and positional arguments (``-h/--help`` and ``--version`` are argparse's own and
skipped; a sub-command selector is checked as a command list above):
  * a help string (not suppressed), plain text, no backtick;
  * the default is stated: the help contains the word "default", and when the default is a
    number or a string the help also shows its value (``1000.0`` may be written 1000).
    Exempt, because nothing needs saying:
      - a required option or a positional without ``nargs='?'``: the user always gives the
        value (argparse's usage line shows it as required);
      - a flag (store_true/store_false/store_const with nargs 0) whose effect is the
        opposite of its default: it is off unless given. A flag that stores what is already
        the default (``--realtime`` when realtime is the default) must say "default";
  * a unit: an option parsed as a float (a physical quantity) names its unit in its help or
    metavar (s, ms, Hz, bit/s, N, N m, deg, rad, m, kg, %) or says it is dimensionless
    (fraction, scale, ratio, gain). Integers are counts, ids or seeds and need none.

The test also checks that README.md's command table lists the commands in the order of
``exo-codmp --help``, and the sub-commands of a row (``can list | budget | decode``) in the
order of that command's own list.
"""

from __future__ import annotations

import argparse
import re
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from exo_codmp.cli import build_parser

README = Path(__file__).resolve().parents[1] / "README.md"

#: reST that must not appear in plain-text help: backticks (literals and roles such as
#: :mod:`x`), a ``::`` literal-block marker, ``**bold**``.
_REST = re.compile(r"`|::(\s|$)|\*\*")
#: a unit of a float option (help or metavar), or a word saying it has none
_UNIT = re.compile(
    r"((?<!')\bs\b|\bms\b|seconds?\b|\bHz\b|\bHZ\b|bit/s|\bN\b|\bN m\b|N·m|\bdeg\b|\bDEG|\brad\b|"
    r"\bm\b|\bM\b|\bkg\b|%|fraction|FRACTION|scale|SCALE|ratio|gain)")


@dataclass
class Walk:
    commands: list[str] = field(default_factory=list)
    options: list[str] = field(default_factory=list)
    problems: list[tuple[str, str, str]] = field(default_factory=list)


def _sub_actions(parser: argparse.ArgumentParser) -> list[argparse._SubParsersAction]:  # type: ignore[type-arg]
    # argparse has no public API to enumerate a parser's arguments: its _actions list is the
    # only way to walk the tree (the stdlib's own HelpFormatter reads it the same way)
    return [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]


def _expanded_help(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    """The help as ``--help`` prints it (``%(default)s`` expanded, ``%%`` as ``%``)."""
    formatter = parser._get_formatter()
    return " ".join(formatter._expand_help(action).split())


def _default_shown(default: object, text: str) -> bool:
    if isinstance(default, bool) or default is None:
        return True
    if isinstance(default, float):
        return any(s in text for s in (f"{default:g}", repr(default), str(default)))
    if isinstance(default, (int, str)):
        return str(default) in text
    return True  # a list or other object: the word "default" must do


def _check_action(path: str, parser: argparse.ArgumentParser, action: argparse.Action,
                  walk: Walk) -> None:
    name = "/".join(action.option_strings) or action.dest
    walk.options.append(f"{path} {name}")

    def bad(rule: str) -> None:
        walk.problems.append((path, name, rule))

    if action.help is None or action.help == argparse.SUPPRESS or not action.help.strip():
        bad("no help")
        return
    text = _expanded_help(parser, action)
    if _REST.search(text):
        bad("reST or backtick in help")
    positional = not action.option_strings
    is_flag = action.nargs == 0
    if is_flag:
        # a flag stores action.const; if that is already the default, giving it changes
        # nothing, and its help must say it is the default
        if action.const == action.default and "default" not in text.lower():
            bad("flag that stores its default does not say '(default)'")
    elif action.required or (positional and action.nargs != "?"):
        pass  # the user always gives it
    else:
        if "default" not in text.lower():
            bad("help does not state the default")
        elif not _default_shown(action.default, text):
            bad(f"help does not show the default value {action.default!r}")
    if action.type is float and not _UNIT.search(f"{text} {action.metavar or ''}"):
        bad("float option without a unit")


def _walk(path: str, parser: argparse.ArgumentParser, walk: Walk) -> None:
    walk.commands.append(path)
    desc = parser.description
    if not desc or not desc.strip():
        walk.problems.append((path, "", "no description"))
    else:
        if _REST.search(desc):
            walk.problems.append((path, "", "reST or backtick in description"))
        if re.search(r"\n\s*\n", desc):
            walk.problems.append((path, "", "description is more than one paragraph"))
        if "%%" in desc and "%(prog)" not in desc:  # argparse prints a description as is
            walk.problems.append((path, "", "%% in description (printed doubled)"))
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
            continue
        if isinstance(action, argparse._SubParsersAction):
            continue
        _check_action(path, parser, action, walk)
    for sub in _sub_actions(parser):
        helps = {a.dest: a.help for a in sub._choices_actions}
        for name, child in sub.choices.items():
            h = helps.get(name)
            if not h or not h.strip():
                walk.problems.append((f"{path} {name}", "", "no help in the command list"))
            elif _REST.search(h):
                walk.problems.append((f"{path} {name}", "", "reST or backtick in command help"))
            _walk(f"{path} {name}", child, walk)


@pytest.fixture(scope="module")
def walk() -> Walk:
    w = Walk()
    _walk("exo-codmp", build_parser(), w)
    return w


def test_every_command_and_option_explains_itself(walk: Walk) -> None:
    # the tree is the real one: the built-in commands and the bench's entry point are there
    assert {"exo-codmp fit", "exo-codmp can decode", "exo-codmp sim leg",
            "exo-codmp bench", "exo-codmp demo", "exo-codmp import moore2015",
            "exo-codmp phase"} <= set(walk.commands)
    assert "exo-codmp phase --period-s" in walk.options
    problems = walk.problems
    assert not problems, "\n".join(f"{c} {o}: {r}" for c, o, r in problems)
    print(f"\nchecked {len(walk.commands)} commands and {len(walk.options)} options")


def test_the_campaign_options_are_there(walk: Walk) -> None:
    """The campaign layer's options (docs/campaigns.md) on the commands that run campaigns."""
    for opt in ("exo-codmp sweep --jobs", "exo-codmp sweep --scheduler",
                "exo-codmp sweep --campaign", "exo-codmp fit --cohort", "exo-codmp fit --jobs",
                "exo-codmp fit --scheduler", "exo-codmp fit --quiet"):
        assert opt in walk.options, opt


def _checker_finds(parser: argparse.ArgumentParser) -> list[str]:
    w = Walk()
    _walk("x", parser, w)
    return [r for _, _, r in w.problems]


def test_the_rules_catch_what_they_claim() -> None:
    """The walk is an oracle only if it fails: each rule on a parser that breaks it."""
    p = argparse.ArgumentParser(prog="x", description="A tool at 70 %%.\n\nSecond one.")
    p.add_argument("--a", type=float, default=2.5, help="something (default 3)")
    p.add_argument("--b", type=int, default=None)
    p.add_argument("--c", help="uses ``rst``, default none")
    p.add_argument("--d", type=float, default=None, help="a length (default: none)")
    p.add_argument("--e", action="store_true", default=True, help="on")
    found = _checker_finds(p)
    assert "description is more than one paragraph" in found
    assert "%% in description (printed doubled)" in found
    assert "help does not show the default value 2.5" in found
    assert "no help" in found
    assert "reST or backtick in help" in found
    assert "float option without a unit" in found
    assert "flag that stores its default does not say '(default)'" in found
    sub = p.add_subparsers()
    sub.add_parser("quiet")
    found = _checker_finds(p)
    assert "no description" in found and "no help in the command list" in found

    ok = argparse.ArgumentParser(prog="x", description="A tool that works.")
    ok.add_argument("path", help="input file")
    ok.add_argument("--rate", type=float, default=1000.0, metavar="HZ",
                    help="tick rate (default 1000)")
    ok.add_argument("--out", required=True, help="output folder")
    ok.add_argument("--json", action="store_true", help="print JSON")
    ok.add_argument("--gap", type=float, default=None, help="stop after a gap in s "
                    "(default: never)")
    assert _checker_finds(ok) == []


def _readme_rows() -> list[list[str]]:
    """The README command table: per row, the words after ``exo-codmp`` up to the first
    option or argument, with ``a | b | c`` alternatives split."""
    text = README.read_text(encoding="utf-8")
    start = text.index("## Commands")
    rows = []
    for line in text[start:].splitlines()[1:]:
        if line.startswith("## "):
            break
        m = re.match(r"\|\s*`exo-codmp ([^`]*)`\s*\|", line)
        if m:
            words = m.group(1).replace("\\|", "|").split()
            cmd = [w for w in words if w == "|" or re.fullmatch(r"[a-z][a-z0-9-]*", w)]
            rows.append(cmd)
    return rows


def _subcommands(parser: argparse.ArgumentParser) -> list[str]:
    subs = _sub_actions(parser)
    return list(subs[0].choices) if subs else []


def test_readme_command_table_follows_help_order() -> None:
    root = build_parser()
    commands = _subcommands(root)
    rows = _readme_rows()
    assert [r[0] for r in rows] == commands, (
        "README.md's command table must list the commands of exo-codmp --help, in its order")
    choices = _sub_actions(root)[0].choices
    for row in rows:
        subs = _subcommands(choices[row[0]])
        if subs:
            listed = [w for w in row[1:] if w != "|"]
            assert listed[:len(subs)] == subs, (
                f"README row for {row[0]}: sub-commands {listed} (exo-codmp {row[0]} --help: "
                f"{subs})")


def test_bench_population_options_are_walked(walk: Walk) -> None:
    """``exo-codmp bench --population N --seed S [--jobs N]`` (issue 16): its options are in
    the walk, so the rules above hold for them (help, default, unit)."""
    assert {"exo-codmp bench --population", "exo-codmp bench --jobs",
            "exo-codmp bench --seed", "exo-codmp bench --duration"} <= set(walk.options)
    assert not [p for p in walk.problems if p[0] == "exo-codmp bench"]
