"""Comparisons with other tools: :mod:`~bptt.study.compare.casadi` (chapter 8, CasADi + IPOPT)."""
