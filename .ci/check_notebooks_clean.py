#!/usr/bin/env python3
"""Fail if a committed notebook in notebooks/ carries outputs, execution counts
or saved widget state.

Notebooks are committed cleared: the book (book/build.sh) and the tests (nbval)
execute them from scratch, and outputs in git only make diffs unreadable.

    python3 .ci/check_notebooks_clean.py          # check, exit 1 on a dirty notebook
    python3 .ci/check_notebooks_clean.py --fix    # clear outputs and counts in place

Standard library only, so that it runs before the venv exists.
"""
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def committed_notebooks():
    try:
        out = subprocess.run(["git", "ls-files", "-z", "--", "notebooks/*.ipynb"], cwd=ROOT,
                             check=True, capture_output=True, text=True).stdout
        return [ROOT / p for p in out.split("\0") if p]
    except (OSError, subprocess.CalledProcessError):  # not a git checkout
        return sorted((ROOT / "notebooks").glob("*.ipynb"))


def problems(nb):
    if "widgets" in nb.get("metadata", {}):
        yield "saved widget state in the notebook metadata"
    for i, cell in enumerate(nb.get("cells", [])):
        if cell.get("cell_type") != "code":
            continue
        if cell.get("outputs"):
            yield f"cell {i}: {len(cell['outputs'])} output(s)"
        if cell.get("execution_count") is not None:
            yield f"cell {i}: execution_count {cell['execution_count']}"


def main(argv):
    fix = "--fix" in argv
    paths = committed_notebooks()
    dirty = 0
    for path in paths:
        rel = path.relative_to(ROOT)
        try:
            nb = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            print(f"{rel}: cannot read: {exc}")
            dirty += 1
            continue
        found = list(problems(nb))
        if not found:
            continue
        if fix:
            nb.get("metadata", {}).pop("widgets", None)
            for cell in nb["cells"]:
                if cell.get("cell_type") == "code":
                    cell["outputs"], cell["execution_count"] = [], None
            path.write_text(json.dumps(nb, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
            print(f"{rel}: cleared ({len(found)} item(s))")
        else:
            dirty += 1
            print(f"{rel}: not cleared: " + "; ".join(found[:5]) + (" ..." if len(found) > 5 else ""))
    if dirty:
        print(f"{dirty} notebook(s) not clean; run: python3 .ci/check_notebooks_clean.py --fix")
        return 1
    print(f"notebooks clean: {len(paths)} checked")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
