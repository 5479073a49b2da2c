"""Entry point of the speed benchmarks: ``python -m bptt.bench core|compile|vehicle|paper|all``
(the code: :mod:`bptt.study.bench`)."""
from .study.bench import main

if __name__ == "__main__":
    main()
