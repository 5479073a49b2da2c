"""Entry point of the reproduction of Sec. V (Figs. 1–8):

    python -m bptt.paper --out results/            # full runs (M = 400, as the paper)
    python -m bptt.paper --out /tmp/r --iterations 60 --gd-iterations 300   # quick look

The code lives in :mod:`bptt.reproduce` (runner: :mod:`bptt.reproduce.runner`).
"""

from .reproduce.runner import main

if __name__ == "__main__":
    main()
