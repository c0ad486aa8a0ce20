"""Sphinx extension: render femchute's plain-text docstrings faithfully through autodoc.

femchute's docstrings are written to be read in a terminal and in ``help()``: mathematical
notation such as ``|D|``, ``|u|max`` or ``*_hat`` and aligned, indented tables directly under a
line of text.  reStructuredText reads ``|D|`` as a substitution, a lone ``*`` as the start of
emphasis, and an indented line right under a paragraph as an error.  This hook
(``autodoc-process-docstring``) changes only the markup, never the words:

* outside ``literal`` spans and ``::`` literal blocks, ``|`` is escaped, and ``*`` is escaped
  unless it is part of a well-formed ``*emphasis*``/``**strong**`` span;
* a blank line is put where the indentation changes between two non-blank lines (so an
  indented block becomes a block quote and the text after it a new paragraph), except for the
  continuation lines of list items and fields.

With it the build has no docutils warnings from docstrings; the same docstrings also render
without it once written as strict reST (see the report in docs/README.md).
"""
from __future__ import annotations

import re

_LITERAL = re.compile(r"(``.+?``)")
_ROLE = re.compile(r"(:[a-z:]+:`[^`]+`)")
_EMPH = re.compile(r"(?<![\w*\\])(\*\*?)(?=\S)(.+?)(?<=\S)\1(?![\w*])")
_BULLET = re.compile(r"^(\s*)([*+-]|\d+[.)]|#\.)\s+")
_FIELD = re.compile(r"^(\s*):[^:]+:(\s|$)")


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _escape_inline(text: str) -> str:
    out = []
    for part in re.split(r"(``.+?``|:[a-z:]+:`[^`]+`|`[^`]+`_?)", text):
        if not part:
            continue
        if part.startswith("`") or _ROLE.fullmatch(part):
            out.append(part)
            continue
        # keep well-formed emphasis, escape every other * and every |
        pieces, last = [], 0
        for m in _EMPH.finditer(part):
            pieces.append(_escape_plain(part[last:m.start()]))
            pieces.append(m.group(0))
            last = m.end()
        pieces.append(_escape_plain(part[last:]))
        out.append("".join(pieces))
    return "".join(out)


def _escape_plain(text: str) -> str:
    return re.sub(r"(?<!\\)([|*])", r"\\\1", text)


def normalise(lines: list[str]) -> list[str]:
    """The docstring lines with the markup fixes described in the module docstring."""
    out: list[str] = []
    literal_indent = None          # indentation of the paragraph that opened a :: block
    pending_literal = False
    item_indents: list[int] = []   # content indentation of open list items / fields
    prev = ""
    for line in lines:
        blank = not line.strip()
        ind = _indent(line)
        if literal_indent is not None:
            if blank or ind > literal_indent:
                out.append(line)
                prev = line if not blank else prev
                continue
            literal_indent = None
        if blank:
            out.append(line)
            prev = ""
            continue
        if pending_literal:
            pending_literal = False
        item_indents = [i for i in item_indents if i <= ind]
        m = _BULLET.match(line) or _FIELD.match(line)
        if prev and ind != _indent(prev) and ind not in item_indents and not m:
            out.append("")
        elif prev and m and ind > _indent(prev) and _indent(prev) not in item_indents:
            out.append("")
        if m:
            item_indents.append(m.end() if _BULLET.match(line) else ind + 4)
        text = line.rstrip()
        if text.endswith("::"):
            literal_indent = ind
        bullet = _BULLET.match(line)
        head = bullet.end() if bullet else ind
        out.append(line[:head] + _escape_inline(line[head:]))
        prev = line
    return out


def _process(app, what, name, obj, options, lines):
    lines[:] = normalise(list(lines))


def setup(app):
    app.connect("autodoc-process-docstring", _process)
    return {"version": "1.0", "parallel_read_safe": True, "parallel_write_safe": True}
