"""A check's outputs: JUnit XML for CI, the Markdown job summary, and the HTML that leads
its report. Each names, for every quantity that moved, the baseline, the new value, the
difference and the tolerance."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any

from ..render.html import Html, bullets, html_table
from ..render.numbers import number, shown
from ..render.summary import table
from ..render.text import md_text, xml_text
from .check import Case

CELL_HEADER = ["run", "quantity", "baseline", "now", "difference", "tolerance", "difference / tolerance"]


def junit_xml(cases: list[Case], suite: str) -> str:
    """One testcase per run x metric and run x history; a failure's message says what moved."""
    failures = sum(not c.ok for c in cases)
    root = ET.Element("testsuites", name="crashval", tests=str(len(cases)), failures=str(failures))
    node = ET.SubElement(root, "testsuite", name=xml_text(suite), tests=str(len(cases)), failures=str(failures),
                         errors="0")
    for c in sorted(cases, key=lambda c: (c.run, c.kind, c.quantity)):
        case = ET.SubElement(node, "testcase", classname=xml_text(f"crashval.{c.run}"), name=xml_text(c.quantity),
                             time="0")
        message = xml_text(c.message)
        if not c.ok:
            ET.SubElement(case, "failure", message=message, type="regression").text = message
        else:
            ET.SubElement(case, "system-out").text = message
    ET.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def cells(c: Case) -> list[str]:
    """A case as a row of CELL_HEADER."""
    if c.kind == "metric" and c.diff is not None:
        rel = f" ({100 * c.diff / abs(c.baseline):+.3g} % relative)" if c.baseline else ""
        return [c.run, c.quantity, f"{c.baseline:.6g} {c.unit}", f"{c.value:.6g} {c.unit}",
                f"{c.diff:+.3g} {c.unit}{rel}", f"{c.tolerance:.3g} {c.unit}", f"{c.ratio:.3g}"]
    if c.kind == "metric":  # not defined in the baseline or now (an optional metric)
        def show(v: float | None) -> str:
            return "not defined" if v is None else f"{number(v)} {c.unit}"
        return [c.run, c.quantity, show(c.baseline), show(c.value), c.message, "-", "-" if c.ok else "inf"]
    if c.kind == "history" and c.rating is not None:
        r = c.rating
        return [c.run, c.quantity, "-", f"ISO 18571 {shown(r.overall)} ({r.grade})",
                f"max {r.max_error:.2e}, RMS {r.rms_error:.2e}", "see message", f"{c.ratio:.3g}"]
    if c.kind == "verdict":
        return [c.run, c.quantity, "-", c.message.split(";")[0], c.message.partition("; ")[2] or "-",
                "residual <= bound", f"{c.ratio:.3g}"]
    if c.kind == "new":
        return [c.run, c.quantity, "not in the baseline", "-", c.message, "-", "-"]
    return [c.run, c.quantity, "-", "-", c.message, "-", "inf"]


def markdown(cases: list[Case], baseline_path: str, doc: dict[str, Any], versions: list[str],
             scenario: list[str]) -> str:
    """A CI job summary: the verdict, what changed around the model, what moved (worst
    first), then everything that held."""
    moved = [c for c in cases if not c.ok]
    held = [c for c in cases if c.ok]
    # Every string of the baseline's is the sender's: one line each, no markup (render.text).
    head = (f"# crashval check: {md_text(doc['scenario'].get('name', '?'))}: "
            + (f"FAIL, {len(moved)} of {len(cases)} moved" if moved else f"PASS, all {len(cases)} held"))
    out = [head, "", f"Baseline {md_text(baseline_path)} (crashval {md_text(doc.get('crashval_version'))}, "
                     f"{md_text(doc.get('created'))}).", ""]
    out += ["Engine and crashval versions against the baseline:", ""]
    out += [f"- {md_text(line)}" for line in versions] or ["- unchanged"]
    out += ["", "Scenario against the baseline's:", ""] + ([f"- {md_text(line)}" for line in scenario]
                                                            or ["- unchanged"])
    if moved:
        out += ["", "## What moved (worst first)", "", table(CELL_HEADER, [cells(c) for c in moved])]
        out += ["", "Messages:", ""] + [f"- {md_text(f'{c.run} {c.quantity}: {c.message}')}" for c in moved]
    out += ["", "## Everything that held", "", table(CELL_HEADER, [cells(c) for c in held]) if held else "nothing", ""]
    return "\n".join(out)


def check_html(cases: list[Case], baseline_path: str, versions: list[str], scenario: list[str]) -> Html:
    """The check's verdict, changes and moved quantities, for the top of the HTML report."""
    moved = [c for c in cases if not c.ok]
    parts = [Html("<h2 id='check'>Check against the baseline</h2><p class='verdict {}'>{} (baseline <code>{}</code>; "
                  "grey dotted lines in figures 1, 2 and 4)</p>").format(
        "fail" if moved else "pass",
        f"FAIL: {len(moved)} of {len(cases)} moved" if moved else f"PASS: all {len(cases)} held", baseline_path)]
    parts.append(bullets(versions + scenario) if versions or scenario
                 else Html("<p>Versions and scenario as in the baseline.</p>"))
    if moved:
        parts.append(html_table(CELL_HEADER, [cells(c) for c in moved], numeric_from=len(CELL_HEADER)))
    return Html("\n").join(parts)
