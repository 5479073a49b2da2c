"""bptt.study.compare.trajax without jax/trajax: a clear exit, no import at module load."""
import sys

import pytest

from bptt.study.compare import trajax as T


def test_without_jax_the_runner_says_what_is_missing(monkeypatch):
    monkeypatch.setitem(sys.modules, "jax", None)          # import jax -> ImportError
    assert not T.have_trajax()
    with pytest.raises(SystemExit, match="needs jax and google/trajax"):
        T.main(["--N", "10"])
