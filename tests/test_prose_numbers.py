"""The numbers written in the prose of the chapters that read results/ agree with results/.

Chapters 6 and 7 discuss the stored runs of ``python -m bptt.paper`` and its companions
(results/*.json). Their numbers should be computed in the cell that prints the sentence;
this test catches the ones that are typed in. It reads every Markdown cell of those
chapters, and every string constant of their code cells (the text that Markdown(...)
and print(...) put on the page around the computed values), finds each number followed
by the unit of a stored figure of merit (g, m, m/s, s, deg, deg/s), and requires it to be

* an input of the stored runs (a value of a ``setting`` or ``manoeuvre`` record), or
* one of the few numbers quoted from elsewhere, listed in ``QUOTED`` with where they come
  from (the paper's text or figures, or a chapter that asserts them), or
* a stored figure of merit with a matching unit, at the precision it is printed
  (within 5 % when the text says "about").

A number that matches nothing fails the test with its chapter, cell and sentence: a
rerun that changes results/ then cannot leave a stale sentence behind.  The test needs
nothing but the standard library and the files, so it runs without executing a notebook.
"""

import ast
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CHAPTERS = ("06_tracking", "07_roll")

#: unit as written -> suffixes of the stored keys that carry that unit
UNITS = {"g": ("_g",), "m": ("_m", "final_X", "_offset", "sigma"), "m/s": ("final_U", "_ms", "U0"),
         "s": ("_s", "tf"), "deg": ("_deg",), "°": ("_deg",), "deg/s": ("_deg_s",), "°/s": ("_deg_s",)}

#: numbers quoted from outside results/: (value, unit) -> where they come from
QUOTED = {
    (1.0, "g"): "the paper: |a_y| saturating near 1 g in its Fig. 1",
    (20.0, "m/s"): "the paper: the lower end of the speed axes of its Figs. 1-5",
    (0.85, "g"): "chapter 5: the car's steady-state limit on mu = 1 (asserted there, 0.85-1.05 g)",
    (1.9, "g"): "chapter 6, Sec. 6.1: the peak demand of eq. (42), computed and asserted there",
    (1.1, "g"): "chapter 6, Sec. 6.1: the demand at sigma = 26 m, computed and asserted there",
    (0.6, "g"): "the wet road: about 0.6 of the dry road's grip (chapter 5 asserts the ratio)",
    (2.0, "s"): "the paper: the instant of maximum lateral acceleration in its Fig. 7 (t = 2 s)",
    (1.0, "s"): "an example duration in Sec. 6.2 (40 deg/s held for 1 s)",
    (40.0, "°/s"): "Sec. 6.2's example rate, also the measured rate (asserted 35-45 deg/s)",
    (70.0, "°/s"): "chapter 6: a bound on the lag-only run's steering rate, asserted in its checks",
    (100.0, "°/s"): "chapter 6: a bound on the converged Fig. 1 steering rate, asserted in its checks",
    (1.05, "g"): "chapter 5: the upper end of the asserted range of the car's limit",
    (0.25, "s"): "the merge gap of the contact count (corridor_metrics(merge_gap=0.25)); the "
                 "half-width of chapter 7's averaging window",
}

NUMBER = re.compile(r"(?<![\w.^{])(~|about |roughly |some )?(\d+(?:\.\d+)?)\s?"
                    r"(deg/s|°/s|m/s|deg|°|g|m|s)(?![\w/²])")


def _leaves(obj, path=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, path + (str(k),))
    elif isinstance(obj, list):
        if len(obj) <= 64:                       # figures of merit, not histories
            for i, v in enumerate(obj):
                yield from _leaves(v, path)
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        yield path, float(obj)


def _stored():
    files = sorted((ROOT / "results").glob("*.json"))
    if not files:
        pytest.skip("results/ holds no JSON files")
    inputs, merit = set(), []
    for f in files:
        for path, v in _leaves(json.loads(f.read_text())):
            if "setting" in path or "manoeuvre" in path:
                inputs.add(round(v, 9))
            merit.append((path, v))
    return inputs, merit


def _texts(nb):
    """(cell id, text) of the Markdown cells and of the string constants of code cells"""
    for cell in nb["cells"]:
        src = "".join(cell["source"])
        if cell["cell_type"] == "markdown":
            yield cell["id"], re.sub(r"\$\$.*?\$\$", " ", src, flags=re.S)
        elif cell["cell_type"] == "code":
            try:
                tree = ast.parse(src)
            except SyntaxError:                  # IPython magics: nothing to read
                continue
            for node in ast.walk(tree):
                if isinstance(node, ast.Constant) and isinstance(node.value, str):
                    yield cell["id"], node.value


def _matches(value, decimals, about, unit, inputs, merit):
    if round(value, 9) in inputs or (value, unit) in QUOTED:
        return True
    tol = 0.05 * value if about else 0.5 * 10.0 ** -decimals + 1e-12
    return any(abs(abs(v) - value) <= tol for path, v in merit
               if any(p.endswith(UNITS[unit]) for p in path))


def _unmatched(chapter):
    inputs, merit = _stored()
    nb = json.loads((ROOT / "notebooks" / f"{chapter}.ipynb").read_text(encoding="utf-8"))
    bad = []
    for cid, text in _texts(nb):
        for m in NUMBER.finditer(text):
            about, num, unit = m.group(1), m.group(2), m.group(3)
            decimals = len(num.split(".")[1]) if "." in num else 0
            if not _matches(float(num), decimals, bool(about), unit, inputs, merit):
                bad.append(f"cell {cid}: '{text[max(0, m.start() - 60):m.end() + 20]}'")
    return bad


@pytest.mark.parametrize("chapter", CHAPTERS)
def test_prose_numbers_agree_with_results(chapter):
    bad = _unmatched(chapter)
    assert not bad, (f"{chapter}: numbers in the prose that match no stored figure of merit, no input "
                     "of the stored runs and no QUOTED entry (compute them in the cell that prints "
                     "them):\n" + "\n".join(bad))


def test_a_stale_number_is_caught():
    """The check is not vacuous: a figure of merit changed by 10 % in a sentence fails it."""
    inputs, merit = _stored()
    v = next(v for path, v in merit if path[-1] == "final_U")
    assert _matches(round(v, 2), 2, False, "m/s", inputs, merit)
    assert not _matches(round(1.5 * v, 2), 2, False, "m/s", inputs, merit)
    assert not _matches(round(1.5 * v, 2), 2, True, "m/s", inputs, merit)
