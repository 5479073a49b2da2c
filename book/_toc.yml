# Table of contents.  Chapter paths go through the symlink book/notebooks -> ../notebooks.
format: jb-book
root: intro
chapters:
  - file: notebooks/01_formulation
  - file: notebooks/02_adams
  - file: notebooks/03_gradient
  - file: notebooks/04_conjugate_gradients
  - file: notebooks/05_vehicle
  - file: notebooks/06_tracking
  - file: notebooks/07_roll
  - file: notebooks/08_against_tools
  - file: notebooks/09_future_work
  - file: notebooks/10_map
  - file: notation
  - file: references
