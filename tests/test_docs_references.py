"""Every file, link and command that the docs and the `--help` texts name exists.

Sources: README.md, docs/**/*.md and the `--help` text of `derot`, of every subcommand and of
every sub-subcommand (`derot rl train`, `derot config show`), built in-process with
`jaxsim.cli.build_parser(complete=True)` and formatted without line wrapping.

What is checked, and the rule that keeps examples out:

- **File paths** (anywhere: prose, code spans, code blocks, help text): a word with a slash
  whose first component is one of the repository's source directories (`SOURCE_DIRS`: jaxsim/,
  docs/, campaigns/, tests/, benchmarks/, envs/, .ci/) must exist relative to the repository
  root; one starting with `shared/` or `../shared/` must exist in the shared data tree
  (tests/shared_data.py). Anything else is not a repository path and is not checked: outputs
  and files a user writes (out/..., runs/*.csv, RUN.csv, fitted.toml, ./my_stand.toml, DIR/...),
  units (rad/s). A path with a placeholder component (a word in capitals such as NAME, or
  `<name>`) is an example and is not checked either; `*` is a glob that must match something.
- **Commands** (code spans and code blocks in Markdown; the whole help text): in
  `derot SUBCOMMAND [SUBSUB] ... --option`, the subcommand (and sub-subcommand) must exist and
  each `--option` must be an option of that (sub-)subcommand's parser. A command ends at the
  next `derot`, a shell operator (`|`, `&&`, `;`, `>`) or a `#` comment; a subcommand written
  as a placeholder in capitals (`derot COMMAND`) is not checked. An option alone in code
  (`--resume DIR`, `--workers K`; words and hyphens, so not XLA's `--xla_...` flags) must be an
  option of some derot (sub-)subcommand.
- **Modules run as scripts** (`python -m campaigns.zenith_study`, in code): a module in a source
  directory must exist as a .py file or a package.
- **Markdown links** `[text](target)` and images `![alt](target)`, outside code: a relative
  target must exist relative to the document's folder (`#anchor`s and URLs are ignored).

A failure names the document (or `derot X --help`), the line and what is missing.
"""

from __future__ import annotations

import argparse
import functools
import re
import shlex
from pathlib import Path

import pytest
from shared_data import shared_dir

REPO = Path(__file__).resolve().parents[1]
SOURCE_DIRS = ("jaxsim", "docs", "campaigns", "tests", "benchmarks", "envs", ".ci")
DOCUMENTS = sorted(["README.md"] + [p.relative_to(REPO).as_posix() for p in (REPO / "docs").rglob("*.md")])

PATH_RE = re.compile(r"(?<![\w./~:@$-])((?:\.{1,2}/)?[\w.-]+/[\w.*/-]*)")
PLACEHOLDER_RE = re.compile(r"^[A-Z][A-Z0-9_]*(\.\w+)*$")
REAL_CAPITAL_NAMES = {"README", "STYLE", "LICENSE", "CHANGELOG", "CONTRIBUTING"}
LINK_RE = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]*)>?(?:\s+\"[^\"]*\")?\s*\)")
DEROT_RE = re.compile(r"(?<![\w./-])derot(?=\s)")
FENCE_RE = re.compile(r"^\s*(```|~~~)")
SPAN_RE = re.compile(r"(`+)(.+?)\1", re.S)
MODULE_RE = re.compile(r"\bpython3?\s+-m\s+([\w.]+)")


# --- the checker -------------------------------------------------------------------------------


def check_paths(text: str, source: str) -> list[str]:
    """Problems with the repository and shared paths named in `text` (see the module docstring)."""
    problems = []
    for lineno, line in enumerate(text.splitlines(), 1):
        for m in PATH_RE.finditer(line):
            path = m.group(1).rstrip(".,")
            if path.startswith("./"):
                path = path[2:]
            if path.startswith("../shared/"):
                path = path[3:]
            parts = [p for p in path.split("/") if p]
            if not parts or parts[0] not in (*SOURCE_DIRS, "shared"):
                continue
            if any(PLACEHOLDER_RE.match(p) and p.split(".")[0] not in REAL_CAPITAL_NAMES for p in parts[1:]):
                continue
            base, rest = (shared_dir(), parts[1:]) if parts[0] == "shared" else (REPO, parts)
            where = "the shared data tree" if parts[0] == "shared" else "the repository"
            rel = "/".join(rest)
            if not rel:
                continue
            found = any(base.glob(rel)) if "*" in rel else (base / rel).exists()
            if not found:
                problems.append(f"{source}:{lineno}: {m.group(1).rstrip('.,')} does not exist in {where}")
    return problems


def check_modules(code: str, lineno: int, source: str) -> list[str]:
    """Problems with the `python -m MODULE` of the source directories in one line of code."""
    problems = []
    for m in MODULE_RE.finditer(code):
        module = m.group(1).rstrip(".")
        if module.split(".")[0] not in SOURCE_DIRS:
            continue
        path = REPO / module.replace(".", "/")
        if not (path.with_suffix(".py").exists() or (path / "__init__.py").exists()):
            problems.append(f"{source}:{lineno}: python -m {module}: no module {module} in the repository")
    return problems


def _tokens(command: str) -> list[str]:
    """The words of one command line, up to a shell operator or a comment."""
    command = re.split(r"\s(?:\||&&|>|<|#)|;|\$\(|\)\s*$", " " + command)[0]
    try:
        words = shlex.split(command)
    except ValueError:
        words = command.split()
    return words


def _options(parser: argparse.ArgumentParser) -> set[str]:
    return {o for action in parser._actions for o in action.option_strings}


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def check_command(words: list[str], parser: argparse.ArgumentParser, prose: bool = False) -> str | None:
    """What is wrong with `derot WORDS...` (None: nothing): an unknown (sub-)subcommand or option.
    `prose`: the words may be a sentence ("derot sets XLA_FLAGS"): a first word that is no
    subcommand ends the command instead of being reported."""
    prog = "derot"
    choices = _subparsers(parser)
    for word in words:
        word = word.strip("[](){}`'\"").rstrip(".,;:")
        if not word:
            continue
        if word.startswith("-"):
            for option in word.split("|"):
                option = option.strip("[](){}").split("=")[0]
                if option.startswith("--") and option not in _options(parser):
                    return f"`{prog}` has no option {option}"
            continue
        if choices:
            if PLACEHOLDER_RE.match(word.split("|")[0]) or word in ("...", "\u2026") or word.startswith("<"):
                return None
            if word not in choices:
                return None if prose and prog == "derot" else f"`{prog}` has no subcommand {word!r}"
            prog, parser = f"{prog} {word}", choices[word]
            complete = getattr(parser, "complete", None)
            if complete:
                complete()
            choices = _subparsers(parser)
    return None


def check_commands(code: str, lineno: int, source: str, parser: argparse.ArgumentParser,
                   prose: bool = False) -> list[str]:
    """Problems with the `derot ...` commands in one line of code (`prose`: of help text, where
    only a command that begins the line is surely one; see `check_command`)."""
    problems = []
    for m in DEROT_RE.finditer(code):
        end = DEROT_RE.search(code, m.end())
        command = code[m.end():end.start() if end else len(code)]
        at_start = not code[:m.start()].strip() or code[:m.start()].strip() == "usage:"
        problem = check_command(_tokens(command), parser, prose=prose and not at_start)
        if problem:
            problems.append(f"{source}:{lineno}: derot{command.rstrip()}: {problem}")
    return problems


def all_options(parser: argparse.ArgumentParser) -> set[str]:
    """The options of derot and of all its (sub-)subcommands."""
    options = _options(parser)
    for sub in _subparsers(parser).values():
        complete = getattr(sub, "complete", None)
        if complete:
            complete()
        options |= all_options(sub)
    return options


def check_bare_option(code: str, lineno: int, source: str, parser: argparse.ArgumentParser) -> list[str]:
    """A piece of code that starts with an option (`--resume DIR`): one of some derot command."""
    m = re.match(r"\s*(--[a-z][a-z0-9-]*)(?=[\s=]|$)", code)
    if m and m.group(1) not in all_options(parser):
        return [f"{source}:{lineno}: {m.group(1)} is an option of no derot command"]
    return []


def joined(lines: list[tuple[int, str]]) -> list[tuple[int, str]]:
    """Lines continued with a trailing backslash joined to the next (the first one's number)."""
    out: list[tuple[int, str]] = []
    continued = False
    for lineno, line in lines:
        if continued:
            out[-1] = (out[-1][0], out[-1][1][:-1] + " " + line)
        else:
            out.append((lineno, line))
        continued = out[-1][1].rstrip().endswith("\\")
        if continued:
            out[-1] = (out[-1][0], out[-1][1].rstrip())
    return out


def code_lines(text: str) -> tuple[list[tuple[int, str]], str]:
    """The code in a Markdown text as (line number, code) pairs, and the text without its code
    (same lines, the code blanked). Code: fenced blocks, indented blocks (4 spaces after a
    blank line), inline code spans (which may span lines within a paragraph)."""
    lines = text.splitlines()
    code, prose = [], []
    fenced, indented = False, False
    for lineno, line in enumerate(lines, 1):
        if FENCE_RE.match(line):
            fenced = not fenced
            prose.append("")
            continue
        previous = lines[lineno - 2] if lineno > 1 else ""
        indented = line.startswith("    ") and (indented or not previous.strip()) and not line.lstrip().startswith(("- ", "* "))
        if fenced or indented:
            code.append((lineno, line))
            prose.append("")
        else:
            prose.append(line)
    prose_text = "\n".join(prose)

    def blank(m: re.Match) -> str:
        if "\n\n" in m.group(0):  # not a span: a lone backtick in a paragraph
            return m.group(0)
        code.append((prose_text.count("\n", 0, m.start()) + 1, m.group(2).replace("\n", " ")))
        return re.sub(r"[^\n]", " ", m.group(0))

    prose_text = SPAN_RE.sub(blank, prose_text)
    return sorted(code), prose_text


def check_links(prose: str, source: str, doc_dir: Path) -> list[str]:
    """Problems with the relative link targets in Markdown prose (code removed)."""
    problems = []
    for lineno, line in enumerate(prose.splitlines(), 1):
        for m in LINK_RE.finditer(line):
            target = m.group(1).split("#")[0]
            if not target or re.match(r"^[a-z][a-z0-9+.-]*:", target):
                continue
            if not (doc_dir / target).exists():
                problems.append(f"{source}:{lineno}: link target {target} does not exist (relative to the document's folder)")
    return problems


def check_markdown(text: str, source: str, doc_dir: Path, parser: argparse.ArgumentParser) -> list[str]:
    """Every problem in one Markdown document: paths, links, derot commands."""
    code, prose = code_lines(text)
    # link targets are checked as links (relative to the document), not as repository paths
    link_free = LINK_RE.sub(lambda m: m.group(0)[:m.start(1) - m.start()] + " " * (m.end() - m.start(1)), text)
    problems = check_paths(link_free, source) + check_links(prose, source, doc_dir)
    for lineno, line in joined(code):
        problems += (check_commands(line, lineno, source, parser) + check_modules(line, lineno, source)
                     + check_bare_option(line, lineno, source, parser))
    return problems


def check_help(text: str, source: str, parser: argparse.ArgumentParser) -> list[str]:
    """Every problem in one help text: paths, and the derot commands on any line."""
    problems = check_paths(text, source)
    for lineno, line in joined(list(enumerate(text.splitlines(), 1))):
        problems += check_commands(line, lineno, source, parser, prose=True) + check_modules(line, lineno, source)
    return problems


# --- the sources -------------------------------------------------------------------------------


@functools.cache
def derot_parser() -> argparse.ArgumentParser:
    from jaxsim.cli import build_parser

    return build_parser(complete=True)


def help_texts() -> dict[str, str]:
    """`derot ... --help` -> its text, for derot, each subcommand and each sub-subcommand."""
    texts = {}

    def walk(parser: argparse.ArgumentParser, prog: str) -> None:
        complete = getattr(parser, "complete", None)
        if complete:
            complete()
        formatter = parser.formatter_class
        parser.formatter_class = functools.partial(formatter, width=100_000)
        try:
            texts[f"{prog} --help"] = parser.format_help()
        finally:
            parser.formatter_class = formatter
        for name, sub in _subparsers(parser).items():
            walk(sub, f"{prog} {name}")

    walk(derot_parser(), "derot")
    return texts


@pytest.mark.parametrize("document", DOCUMENTS)
def test_document_references_exist(document):
    text = (REPO / document).read_text(encoding="utf-8")
    problems = check_markdown(text, document, (REPO / document).parent, derot_parser())
    assert not problems, "\n".join(problems)


def test_help_references_exist():
    texts = help_texts()
    assert {"derot --help", "derot campaign --help", "derot rl train --help", "derot config show --help"} <= set(texts)
    problems = [p for source, text in texts.items() for p in check_help(text, source, derot_parser())]
    assert not problems, "\n".join(problems)


def test_checker_reports_what_is_missing(tmp_path):
    """The checker fails on a wrong path, link, subcommand or option (a copy of README.md with a
    paragraph of mistakes appended), and names the document and the line."""
    copy = tmp_path / "README.md"
    original = (REPO / "README.md").read_text(encoding="utf-8")
    n = len(original.splitlines())
    copy.write_text(original.rstrip("\n") + "\n\nSee docs/nonexistent.md and shared/spec/no-such-spec.md,\n"
                    "[the model](docs/missing.md), `derot simulate --no-such-option 3`, `--substeps` and\n"
                    "`derot no-such-command --help`; not checked: out/x.csv, jaxsim/NAME.py, RUN.csv.\n\n"
                    "```bash\nderot config show micado --jsn   # a typo\npython -m campaigns.no_such_study\n```\n",
                    encoding="utf-8")
    problems = check_markdown(copy.read_text(encoding="utf-8"), "README.md (copy)", REPO, derot_parser())
    expected = [
        (n + 2, "docs/nonexistent.md does not exist in the repository"),
        (n + 2, "shared/spec/no-such-spec.md does not exist in the shared data tree"),
        (n + 3, "link target docs/missing.md does not exist"),
        (n + 3, "`derot simulate` has no option --no-such-option"),
        (n + 3, "--substeps is an option of no derot command"),
        (n + 4, "`derot` has no subcommand 'no-such-command'"),
        (n + 7, "`derot config show` has no option --jsn"),
        (n + 8, "no module campaigns.no_such_study"),
    ]
    assert len(problems) == len(expected), "\n".join(problems)
    for lineno, what in expected:
        assert any(p.startswith(f"README.md (copy):{lineno}: ") and what in p for p in problems), (what, problems)
    assert check_help("see docs/nonexistent.md\n  derot rl train --algo sac --nope\n", "derot x --help",
                      derot_parser()) == ["derot x --help:1: docs/nonexistent.md does not exist in the repository",
                                          "derot x --help:2: derot rl train --algo sac --nope: `derot rl train` has "
                                          "no option --nope"]
