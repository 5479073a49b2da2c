#!/usr/bin/env bash
# Build the rendered book offline with Jupyter Book 1; every chapter is executed.
#   bash book/build.sh [extra jupyter-book build options, e.g. -W --keep-going]
# Needs the venv of README.md (jupyter-book==1.0.4.post1) and npm (first run only).
# Exits non-zero if any notebook cell fails (execute.raise_on_error in _config.yml).
set -euo pipefail

book=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(dirname "$book")
vendor=$book/_widgets   # gitignored; copied to _build/html/_static/ (html_static_path)
html_manager=1.0.15 requirejs=2.3.8 mathjax=3.2.2   # npm versions

# 1. JavaScript the pages load, unpacked from npm so nothing comes from a CDN:
#    the ipywidgets renderer (embed-amd.js), require.js and MathJax 3.
vendor_js() {
    if [ -f "$vendor/embed-amd.js" ] && [ -f "$vendor/require.js" ] &&
       [ -f "$vendor/mathjax/es5/tex-mml-chtml.js" ]; then
        echo "build.sh: vendored JavaScript present in $vendor"
        return 0
    fi
    echo "build.sh: vendoring JavaScript from npm into $vendor"
    local tmp
    tmp=$(mktemp -d)
    (cd "$tmp" && npm pack --silent "@jupyter-widgets/html-manager@$html_manager" "requirejs@$requirejs" "mathjax@$mathjax" >/dev/null)
    local t
    for t in "$tmp"/*.tgz; do
        mkdir "${t%.tgz}" && tar xzf "$t" -C "${t%.tgz}"
    done
    local out=$tmp/out mj=$tmp/mathjax-$mathjax/package/es5
    mkdir -p "$out/mathjax/es5/output"
    cp -r "$tmp/jupyter-widgets-html-manager-$html_manager/package/dist/." "$out/"
    rm -f "$out"/*.map
    cp "$tmp/requirejs-$requirejs/package/require.js" "$out/"
    # MathJax: the combined TeX+CHTML component plus what it loads on demand.
    cp -r "$mj/tex-mml-chtml.js" "$mj/input" "$mj/a11y" "$mj/ui" "$mj/sre" "$out/mathjax/es5/"
    cp -r "$mj/output/chtml" "$mj/output/chtml.js" "$out/mathjax/es5/output/"
    rm -rf "$vendor"
    mv "$out" "$vendor"
    rm -rf "$tmp"
}
vendor_js

# 2. Every page in _toc.yml must exist: Sphinx only warns about missing ones.
missing=0
for f in $(sed -n 's/^[[:space:]]*-[[:space:]]*file:[[:space:]]*//p' "$book/_toc.yml"); do
    if [ ! -e "$book/$f.ipynb" ] && [ ! -e "$book/$f.md" ]; then
        echo "build.sh: ERROR: $f (in book/_toc.yml) has no .ipynb or .md file" >&2
        missing=1
    fi
done
[ "$missing" = 0 ] || exit 1

# 3. Environment of the executing kernels.
export NUMBA_CACHE_DIR=${NUMBA_CACHE_DIR:-$root/.numba_cache}
# Inline backend, whatever the caller set: with MPLBACKEND=Agg (as for the
# tests) the kernels would render no figure and the pages would have no plots.
export MPLBACKEND=module://matplotlib_inline.backend_inline

# Missed kernel-socket wake-ups, each bounded to 1 s by _ext/kernel_wakeups.py.
export BPTT_WAKEUP_LOG=${BPTT_WAKEUP_LOG:-$book/_build/kernel_wakeups.log}
mkdir -p "$(dirname "$BPTT_WAKEUP_LOG")"
: > "$BPTT_WAKEUP_LOG"

# 4. Build.  --all makes Sphinx re-read, and so re-execute (execute_notebooks:
# force), every page, also those whose source did not change since the last
# build, e.g. after a change in bptt/.  Kernels run with notebooks/ as cwd.
SECONDS=0
jupyter-book build --all "$book" "$@"
echo "build.sh: $(wc -l < "$BPTT_WAKEUP_LOG") missed kernel wake-ups (listed in $BPTT_WAKEUP_LOG)"
echo "build.sh: built in ${SECONDS} s; open $book/_build/html/index.html"
