#!/usr/bin/env python3
"""Check the built book as a reader sees it (run after `bash book/build.sh`).

Fails (exit 1) when
  * a chapter page listed in book/_toc.yml is missing from book/_build/html;
  * a chapter page shows a raw Markdown pipe table (`| a | b |` / `|---|---|`
    as text instead of an HTML <table>; code blocks and text outputs are not
    looked at);
  * chapter 7's claims table (header: claim | ... | verdict) is not one
    HTML table with one row per claim of the package's `claims(results)`,
    in the same order, each with a known verdict;
  * a page with a widget does not tell the reader that it needs a kernel.
Prints the number of HTML tables per chapter page.

    python3 .ci/check_book_html.py [book/_build/html]

Standard library plus the package (for the claim count).
"""
import importlib
import inspect
import json
import re
import sys
from html.parser import HTMLParser
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BOOK = ROOT / "book"
CLAIMS_PAGE = "notebooks/07_roll"
CLAIMS_HEADER = ("claim", "verdict")   # first header cell, and a column the verdict is in
VERDICTS = {"holds", "partly", "does not", "not tested"}
WIDGET_MIME = "application/vnd.jupyter.widget-view+json"
STATE_MIME = "application/vnd.jupyter.widget-state+json"
# Widgets a reader would try to move (a tqdm progress bar is not one).
CONTROL = re.compile(r"(Slider|Dropdown|Select|SelectMultiple|Button|ToggleButtons|Checkbox|RadioButtons"
                     r"|Text|FloatText|IntText|Combobox|Play)Model$")
WIDGET_NOTE = "running kernel"          # in the note next to every widget (see the chapters)

# A GFM delimiter row (|---|:--:|; smart quotes turn --- into an em dash) or two
# consecutive lines that start and end with a pipe.
DELIMITER_ROW = re.compile(r"\|\s*:?(-{3,}|[\u2013\u2014]+-*):?\s*\|")
PIPE_LINE = re.compile(r"^\s*\|.*\|\s*$")
SKIP = {"pre", "code", "script", "style", "textarea", "svg"}   # text there is not prose
BLOCK = {"p", "div", "li", "td", "th", "blockquote", "dd", "dt", "section", "article",
         "h1", "h2", "h3", "h4", "h5", "h6", "tr", "table", "ul", "ol", "br", "hr"}
VOID = {"br", "hr", "img", "input", "meta", "link", "area", "base", "col", "embed", "source", "wbr"}


class Page(HTMLParser):
    """Collects the page's prose text blocks and its tables (rows of cell texts)."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.skip = 0            # depth inside SKIP elements
        self.blocks, self.text = [], []
        self.tables = []         # each: {"head": [[cells]], "body": [[cells]]}
        self.stack = []          # open tables: [table, section, row, cell_text or None]
        self.views, self.state = [], {}   # widget views shown, embedded widget models

    def flush(self):
        t = "".join(self.text)
        if t.strip():
            self.blocks.append(t)
        self.text = []

    def handle_starttag(self, tag, attrs):
        if tag in SKIP:
            self.skip += 1
        if tag == "script" and dict(attrs).get("type") in (WIDGET_MIME, STATE_MIME):
            self.script = dict(attrs)["type"]
        if self.skip:
            return
        if tag in BLOCK:
            self.flush()
        if tag == "table":
            self.stack.append([{"head": [], "body": []}, "body", None, None])
        elif self.stack:
            top = self.stack[-1]
            if tag == "thead":
                top[1] = "head"
            elif tag == "tbody":
                top[1] = "body"
            elif tag == "tr":
                top[2] = []
            elif tag in ("td", "th") and top[2] is not None:
                top[3] = []

    def handle_endtag(self, tag):
        if tag in SKIP:
            self.skip = max(0, self.skip - 1)
            return
        if self.skip:
            return
        if tag in BLOCK:
            self.flush()
        if not self.stack:
            return
        top = self.stack[-1]
        if tag in ("td", "th") and top[3] is not None:
            top[2].append(" ".join("".join(top[3]).split()))
            top[3] = None
        elif tag == "tr" and top[2] is not None:
            top[0][top[1]].append(top[2])
            top[2] = None
        elif tag in ("thead", "tbody"):
            top[1] = "body"
        elif tag == "table":
            self.tables.append(self.stack.pop()[0])

    def handle_startendtag(self, tag, attrs):
        self.handle_starttag(tag, attrs)
        if tag not in VOID:
            self.handle_endtag(tag)

    def handle_data(self, data):
        script = getattr(self, "script", None)
        if script:
            self.script = None
            if script == WIDGET_MIME:
                self.views.append(json.loads(data)["model_id"])
            else:
                self.state.update(json.loads(data).get("state", {}))
        if self.skip:
            return
        self.text.append(data)
        if self.stack and self.stack[-1][3] is not None:
            self.stack[-1][3].append(data)


def parse(path):
    p = Page()
    p.feed(path.read_text(encoding="utf-8"))
    p.close()
    p.flush()
    return p


def interactive_widgets(page):
    """Number of widget views on the page with a control in them (slider, dropdown, ...)."""
    def has_control(mid, seen):
        if mid in seen or mid not in page.state:
            return False
        seen.add(mid)
        m = page.state[mid]
        kids = [c[len("IPY_MODEL_"):] for c in m["state"].get("children", []) if isinstance(c, str)]
        return bool(CONTROL.search(m["model_name"])) or any(has_control(k, seen) for k in kids)
    return sum(has_control(v, set()) for v in page.views)


def raw_pipe_tables(page):
    """Text blocks that look like a Markdown table that was not rendered."""
    bad = []
    for block in page.blocks:
        lines = [ln for ln in block.splitlines() if ln.strip()]
        pipe_run = any(PIPE_LINE.match(a) and PIPE_LINE.match(b) for a, b in zip(lines, lines[1:]))
        if DELIMITER_ROW.search(block) or pipe_run:
            bad.append(" ".join(block.split())[:160])
    return bad


def chapters():
    toc = (BOOK / "_toc.yml").read_text(encoding="utf-8")
    return re.findall(r"^\s*-\s*file:\s*(\S+)", toc, flags=re.M)


def package_claims():
    """The package's judgement of the claims on results/results.json (bptt.study.paper
    since the package split, bptt.paper before it)."""
    for name, attr in (("bptt.study.paper", "judge_claims"), ("bptt.study.paper.claims", "claims"),
                       ("bptt.paper", "claims")):
        try:
            fn = getattr(importlib.import_module(name), attr, None)
        except ImportError:
            continue
        if callable(fn):
            load = getattr(importlib.import_module(name.rsplit(".claims", 1)[0]), "load", None)
            if load is not None:             # the trajectories too, as chapter 7 passes them
                results, records = load(ROOT / "results")
                runs = ROOT / "results" / "claims.json"     # the runs behind claims 8-11
                if runs.exists() and "claim_runs" in inspect.signature(fn).parameters:
                    return (fn(results, records, json.loads(runs.read_text(encoding="utf-8"))),
                            f"{name}.{attr}")
                return fn(results, records), f"{name}.{attr}"
            results = json.loads((ROOT / "results" / "results.json").read_text(encoding="utf-8"))
            return fn(results), f"{name}.{attr}"
    raise SystemExit("check_book_html: no judge_claims()/claims() in bptt.study.paper or bptt.paper")


def check_claims(page):
    """Problems with chapter 7's claims table, and its number of rows."""
    expected, source = package_claims()
    def is_claims(t):
        head = [c.lower() for c in t["head"][0]] if t["head"] else []
        return bool(head) and head[0] == CLAIMS_HEADER[0] and CLAIMS_HEADER[1] in head
    found = [t for t in page.tables if is_claims(t)]
    if len(found) != 1:
        return [f"{len(found)} HTML tables with a header 'claim | ... | verdict' (want 1)"], 0, len(expected), source
    head = [c.lower() for c in found[0]["head"][0]]
    col = head.index(CLAIMS_HEADER[1])
    rows = found[0]["body"]
    errs = []
    if len(rows) != len(expected):
        errs.append(f"{len(rows)} rows, but {source} gives {len(expected)} claims")
    for i, (row, claim) in enumerate(zip(rows, expected)):
        if len(row) != len(head):
            errs.append(f"row {i + 1}: {len(row)} cells, header has {len(head)} (a '|' in the text split a cell?)")
            continue
        want_id = claim.get("id", claim["claim"].split(" ")[0].rstrip("."))
        if not row[0].startswith(want_id):
            errs.append(f"row {i + 1}: claim {row[0][:40]!r}, expected {want_id!r}")
        if row[col] not in VERDICTS or row[col] != claim["verdict"]:
            errs.append(f"row {i + 1}: verdict {row[col]!r}, expected {claim['verdict']!r}")
    return errs, len(rows), len(expected), source


def main(argv):
    html = Path(argv[0]) if argv else BOOK / "_build" / "html"
    failures = []
    print(f"{'page':34} {'tables':>6} {'raw pipe':>8} {'widgets':>7}")
    for ch in chapters():
        path = html / f"{ch}.html"
        if not path.is_file():
            failures.append(f"{ch}: no page {path}")
            continue
        page = parse(path)
        raw = raw_pipe_tables(page)
        widgets = interactive_widgets(page)
        print(f"{ch:34} {len(page.tables):6d} {len(raw):8d} {widgets:7d}")
        failures += [f"{ch}: raw pipe table: {b}" for b in raw]
        if widgets and WIDGET_NOTE not in " ".join(" ".join(page.blocks).split()):
            failures.append(f"{ch}: {widgets} widget(s) but no note that they need a {WIDGET_NOTE}")
        if ch == CLAIMS_PAGE:
            errs, n_rows, n_claims, source = check_claims(page)
            print(f"  claims table: {n_rows} rows, {n_claims} claims from {source}")
            failures += [f"{ch}: claims table: {e}" for e in errs]
    if CLAIMS_PAGE not in chapters():
        failures.append(f"{CLAIMS_PAGE} is not in book/_toc.yml")
    for f in failures:
        print("FAIL", f)
    print("book HTML check: " + (f"{len(failures)} problem(s)" if failures else "passed"))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
