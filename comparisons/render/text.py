"""Strings from received files made inert for where they go.

A scenario's name, a baseline's `created`, a version line or a run's reason may come from
anyone (docs/explanation/files-from-others.md). In Markdown a line break would start a
heading of its own (a forged "PASS"), `<img onerror=...>` is raw HTML, `[x](url)` a link;
in XML 1.0 a control character makes the document invalid. Each function keeps the text
readable and takes away what it could do.
"""

from __future__ import annotations

import re

# C0 and C1 controls (line breaks and tabs included), and Unicode's line and paragraph
# separators: each would end the line or the cell the text was put in.
_BREAKS = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029]+")
# CommonMark's inline syntax, escaped with a backslash (any ASCII punctuation may be): a
# backslash escape, code, emphasis, strikethrough, a table's cell separator; a link or an
# image only where its ] meets ( (a reference link needs a definition, which no line of ours
# is); < only where it opens a tag or an autolink (a letter, / ! ?); _ only at a word's edge
# (CommonMark: intraword _ is literal). Received strings are put mid-line, so line-start
# syntax (# - + > 1.) is inert. The terminal prints the same text (pip install
# 'crashval[drake]' must read as itself): escape no more than this.
_INLINE = re.compile(r"([\\`*~|]|\](?=\()|<(?=[A-Za-z/!?])|(?<![A-Za-z0-9])_|_(?![A-Za-z0-9]))")
# XML 1.0's Char production excludes these (and lone surrogates).
_NOT_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ufffe\uffff\ud800-\udfff]")


def md_text(value: object) -> str:
    """`value` as one line of Markdown, prose or a table's cell, that shows as written and
    makes no markup (nor a | of its own)."""
    return _INLINE.sub(r"\\\1", _BREAKS.sub(" ", str(value)))


def md_code(value: object) -> str:
    """`value` inside a `code span`: one line, without the backticks that would end it."""
    return _BREAKS.sub(" ", str(value)).replace("`", "'")


def xml_text(value: object) -> str:
    """`value` with the characters XML 1.0 cannot hold replaced by U+FFFD (ElementTree
    escapes & < > and quotes itself, but writes a control character as it is)."""
    return _NOT_XML.sub("\ufffd", str(value))
