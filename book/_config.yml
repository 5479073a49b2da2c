# Jupyter Book 1 configuration (jupyter-book==1.0.4.post1; 2.x cannot build offline).
# Build with `bash book/build.sh`, which first vendors the JavaScript below.
title: "Conjugate-gradient BPTT optimal control, rebuilt"
author: "The bptt project"
copyright: "2026"
logo: ""

# The chapters live in ../notebooks and reach the book through the relative
# symlink book/notebooks -> ../notebooks.  Only files listed in _toc.yml are
# built; the patterns below make sure nothing else is ever scanned.
only_build_toc_files: true
exclude_patterns:
  - _build
  - _widgets
  - _css
  - _ext
  - "**.ipynb_checkpoints"
  - "**/__pycache__"
  - .venv
  - "**/.venv"
  - tests
  - results
  - "**/results"
  - README.md

execute:
  execute_notebooks: force   # re-run every chapter on every build (cache mode misses changes in bptt/)
  timeout: 600               # seconds per cell (nbval: --nbval-cell-timeout=600): 3x the slowest cell measured (chapter 8 IPOPT study, ~200 s on a busy 2-core machine)
  # chapters 1-3 and 5-7 (cells of seconds) set 180 s in their metadata (execution.timeout). nbclient
  # waits for a cell's reply with one poll as long as this timeout; when pyzmq misses the socket's
  # wake-up, that poll returns only at the timeout, with the reply that was waiting (two of four full
  # builds: chapter 6 took 610 s, 10 s alone, kernel idle, every output present). The local extension
  # kernel_wakeups (_ext/) cuts the wait into polls of 1 s: a missed wake-up costs at most 1 s, and
  # each one is logged (build.sh prints the count)
  allow_errors: false        # stop a notebook at its first failing cell ...
  raise_on_error: true       # ... and make the whole build exit non-zero
  show_tb: true              # print the traceback of the failing cell
  run_in_temp: false         # cwd = the notebook's folder (notebooks/), so ../results/ is the repo's results/
  stderr_output: show

parse:
  myst_enable_extensions:
    - amsmath
    - colon_fence
    - dollarmath
    - substitution

bibtex_bibfiles:
  - references.bib
bibtex_reference_style: author_year

html:
  use_repository_button: false
  use_issues_button: false
  use_edit_page_button: false
  home_page_in_navbar: true

launch_buttons:
  thebe: false

sphinx:
  local_extensions:
    kernel_wakeups: _ext     # book/_ext/kernel_wakeups.py, see execute: above
  config:
    # $$...$$ inside a sentence is display math (JB1 does not pass this key on from parse:).
    myst_dmath_double_inline: true
    # Everything the pages load is served from _static/ (no CDN): build.sh
    # unpacks npm packages into book/_widgets/ (gitignored), which Sphinx
    # copies to _build/html/_static/.  Do not use book/_static/: JB1 would
    # inject every .js file in it into every page.
    html_static_path: ["_widgets", "_css"]
    html_css_files: ["bptt.css"]   # book/_css/bptt.css: wrap long text outputs
    # text/markdown cell outputs (display(Markdown(...)): the chapters' tables) are
    # parsed as MyST, like the book's own pages: pipe tables become HTML tables and
    # $...$ is math.  The default, "commonmark", has no tables (they came out as one
    # paragraph of pipes); "gfm" has tables but no math.  A literal '|' inside a
    # table cell must be written '\|' (JupyterLab's renderer reads it the same way).
    nb_render_markdown_format: myst
    # One text block per cell, not one per burst of prints (e.g. "k = 1 done" lines).
    nb_merge_streams: true
    mathjax_path: mathjax/es5/tex-mml-chtml.js
    nb_ipywidgets_js:
      require.js: {}
      embed-amd.js:
        data-jupyter-widgets-cdn: "_static/"
