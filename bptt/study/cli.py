"""Command-line helpers shared by the study's entry points: argument types whose errors are
one argparse line, and the check of ``--out`` before any work."""

from __future__ import annotations

import argparse
import os

import numpy as np

from . import store

__all__ = ["count", "nonnegative", "names", "output_dir"]


def count(lo):
    """argparse type: an integer >= ``lo``."""
    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lo}, got {text!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lo}, got {v}")
        return v
    return parse


def names(choices, what):
    """An argparse type: a comma-separated, non-empty list of some of ``choices``; an
    unknown entry is one line naming it and the choices (``what``: "case name", "part")."""
    def parse(text):
        got = [n.strip() for n in text.split(",") if n.strip()]
        bad = [n for n in got if n not in choices]
        if bad or not got:
            raise argparse.ArgumentTypeError(f"unknown {what}(s) {', '.join(bad) or repr(text)}; "
                                             f"expected some of {', '.join(choices)}")
        return got
    return parse


def nonnegative(text):
    """argparse type: a finite number >= 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}") from None
    if not (np.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return v


def output_dir(ap, out):
    """Check ``--out`` before any work: one argparse error line if it cannot be a store."""
    try:
        store.check_writable(out)
        if os.path.isdir(out) and os.listdir(out):
            store.open_store(out)
    except store.StoreError as exc:
        ap.error(f"argument --out: {exc}")
