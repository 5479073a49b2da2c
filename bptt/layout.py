"""Named fields of a flat float64 parameter array, declared once.

The compiled kernels pass the user's parameters as one ``float64[::1]``
array ``p`` (so that numba's on-disk cache can serve every problem). A
:class:`ParamLayout` declares the fields of such an array in order, once:
each :meth:`~ParamLayout.add` returns the field's index (a plain ``int``,
which numba folds into compiled code as a literal when it is a module
global), and :meth:`~ParamLayout.pack` builds the array from the same list.

>>> lay = ParamLayout("demo")
>>> I_MASS = lay.add("mass", "kg")
>>> I_GAINS = lay.add("gains", "two gains", size=2)
>>> lay.pack({"mass": 2.0, "gains": [0.1, 0.2]})
array([2. , 0.1, 0.2])
"""

from __future__ import annotations

import numpy as np

__all__ = ["ParamLayout"]


class ParamLayout:
    """An ordered list of named blocks (``size`` floats each) of a parameter array."""

    def __init__(self, name: str):
        self.name = name
        self.fields = []          # (key, index, size, doc)
        self._by_key = {}

    def add(self, key: str, doc: str = "", size: int = 1) -> int:
        """Append a block of ``size`` entries; returns its first index."""
        if key in self._by_key:
            raise ValueError(f"{self.name} layout: field {key!r} declared twice")
        if size < 1:
            raise ValueError(f"{self.name} layout: size of {key!r} must be >= 1, got {size}")
        index = self.size
        self.fields.append((key, index, int(size), doc))
        self._by_key[key] = (index, int(size))
        return index

    @property
    def size(self) -> int:
        return sum(f[2] for f in self.fields)

    @property
    def keys(self) -> tuple:
        return tuple(f[0] for f in self.fields)

    def index(self, key: str) -> int:
        return self._by_key[key][0]

    def pack(self, values, source=None, out=None) -> np.ndarray:
        """The array ``p`` (length :attr:`size`, or written into ``out[:size]``).

        Each field's value is ``values[key]`` if present, else
        ``getattr(source, key)``; a missing value is an error naming the field.
        """
        p = np.zeros(self.size) if out is None else out
        for key, i, size, _ in self.fields:
            if key in values:
                v = values[key]
            elif source is not None and hasattr(source, key):
                v = getattr(source, key)
            else:
                raise KeyError(f"{self.name} layout: no value for field {key!r}")
            arr = np.asarray(v, dtype=np.float64).ravel()
            if arr.size != size:
                raise ValueError(f"{self.name} layout: field {key!r} needs {size} value(s), "
                                 f"got {arr.size}")
            p[i:i + size] = arr
        return p

    def table(self) -> str:
        """A Markdown table of the layout (index, field, meaning)."""
        rows = ["| index | field | meaning |", "|---|---|---|"]
        for key, i, size, doc in self.fields:
            idx = str(i) if size == 1 else f"{i}..{i + size - 1}"
            rows.append(f"| {idx} | `{key}` | {doc} |")
        return "\n".join(rows)

    def __repr__(self):
        return f"ParamLayout({self.name!r}, {len(self.fields)} fields, size {self.size})"
