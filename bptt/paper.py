"""Entry point of the reproduction of Sec. V: ``python -m bptt.paper --out results/``
(the code: :mod:`bptt.study.paper.runner`)."""
from .study.paper.runner import main

if __name__ == "__main__":
    main()
