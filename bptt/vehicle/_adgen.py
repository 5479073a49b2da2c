"""Forward-mode source transformation of the vehicle models: writes :mod:`bptt.vehicle.jacobian`.

``python -m bptt.vehicle._adgen`` reads the numba sources of ``eval10`` /
``eval7`` and of every model function they call, and generates numba code for
the exact basic Jacobians ``X = d phi/dx``, ``U = d phi/du`` of eqs. (33)-(34),
"analytically" in the sense of eq. (36) (the discretisation is applied by the core).
The model is thus written once, in readable form; the tangent is derived from
it mechanically, and ``tests/test_vehicle_jacobian.py`` regenerates it and fails
if the committed module differs (the generated module also warns at import when
the model source it was made from has changed).

Technique (chosen for speed; sympy is not a runtime dependency and is not used
here either):

* *Sparse vector forward mode, scalarised.*  Every active scalar ``v`` carries
  one tangent scalar ``v_dk`` per input direction ``k`` it structurally depends
  on; directions it cannot depend on are never formed (the roll angle's sine has
  one, the tyre forces about eleven, of the 20 columns).  Values are computed by
  the same operations in the same order as the model, so they are bitwise those
  of ``rhs10``.
* *Preaccumulated local Jacobians.*  A model function taking only scalars (the
  tyre, a corner, the differential, the wheel spin) becomes one numba function
  that returns its values and their partial derivatives with respect to its own
  active arguments; the caller chains them (3 directions inside the tyre instead
  of 20).  Functions reading or writing the state arrays are inlined.
* Passive code (parameters, time, branch conditions) is copied unchanged;
  branches stay branches, and a final dead-code pass drops unused tangents.

Supported language: assignments (also tuple unpacking), ``if``/``else``,
``return``, ``+ - * /``, unary minus, comparisons, ``and``/``or``, calls of
``np.sin cos sqrt arctan exp tanh``, ``abs`` and of other ``@njit`` model
functions with positional arguments (as a statement: a function that only writes
into ``xd``), loops ``for k in range(n)`` with ``n`` a module constant (unrolled;
the actuator channels of :mod:`bptt.vehicle.actuators`) and items of module-level
tuples of numbers at constant indices (the channel tables).  Anything else raises ``NotImplementedError``
naming the construct, so a model edit the generator cannot follow fails loudly.
"""

from __future__ import annotations

import ast
import builtins
import hashlib
import inspect
import os
import re
import textwrap

import numpy as np

_ATOM = re.compile(r"^-?[A-Za-z_][A-Za-z0-9_]*$|^-?[0-9.]+(e[-+]?[0-9]+)?$")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_INTRINSICS = ("sin", "cos", "sqrt", "arctan", "exp", "tanh")


# ----------------------------------------------------------------- values
class Val:
    """A scalar: value code ``v`` and tangents ``t`` (direction -> code); passive if empty."""
    __slots__ = ("t", "v")

    def __init__(self, v, t=None):
        self.v = v
        self.t = {} if t is None else t


class Const:
    """A value known at generation time (layout index, literal, flag); ``code`` is kept
    symbolic in the output."""
    __slots__ = ("code", "value")

    def __init__(self, value, code):
        self.value = value
        self.code = code


class Tup:
    __slots__ = ("items",)

    def __init__(self, items):
        self.items = list(items)


class ArrIn:
    """An input array (x or u) whose elements are independent variables, or with
    ``active=False`` passive ones (the parameter Jacobian: functions taking it are
    still inlined, so that the code is the same as for ``[X U]``)."""

    def __init__(self, name, offset, offset_code, active=True):
        self.name, self.offset, self.offset_code = name, offset, offset_code
        self.active = active


class ArrOut:
    """The output array xd: writes become Jacobian rows."""


class ParIn:
    """The parameter array ``p`` when parameters are independent variables: a read
    ``p[c]`` at a constant index ``c`` in ``cols`` is active (direction ``cols[c]``),
    every other read is passive."""

    def __init__(self, name, cols):
        self.name, self.cols = name, dict(cols)


class Glob:
    def __init__(self, code, obj):
        self.code, self.obj = code, obj


def _val(o):
    if isinstance(o, Val):
        return o
    if isinstance(o, Const):
        return Val(o.code)
    raise NotImplementedError(f"expected a scalar, got {type(o).__name__}")


def _is_one(s):
    return s == "1.0"


def _mul(c, t):
    """code of c * t (c a value code, t a tangent code)."""
    if _is_one(t):
        return c
    return f"{c} * {t}" if _ATOM.match(t) else f"{c} * ({t})"


# ----------------------------------------------------------------- code blocks
class Block(list):
    """Statements: ('a', targets, code), ('j', code), ('if', cond, Block, Block), ('r', id)."""


class Gen:
    """Generator state shared by all functions of one output module."""

    def __init__(self):
        self.count = 0
        self.specs = {}          # (func, mask) -> spec dict
        self.spec_order = []
        self.imports = {}        # function name -> module name
        self.sources = {}        # qualified name -> source text read

    def fresh(self, base):
        self.count += 1
        base = base.lstrip("_") or "t"
        return f"{base}_{self.count}"

    def source(self, fn):
        py = fn.py_func
        src = textwrap.dedent(inspect.getsource(py))
        self.sources[f"{py.__module__}.{py.__name__}"] = src
        tree = ast.parse(src).body[0]
        return tree, py.__globals__


class Func:
    """Translation of one function body (a spec or the top level)."""

    def __init__(self, gen, tree, globs, mode):
        self.gen = gen
        self.tree = tree
        self.globs = globs
        self.mode = mode              # "top", "spec" or "inline"
        self.returns = []             # spec mode: (id, result object)
        self.result = None            # inline mode

    # ---------- emission helpers
    def emit(self, blk, targets, code):
        blk.append(("a", list(targets), code))

    def atom(self, blk, val, base="t"):
        """Value as an atom (name or literal), tangents unchanged."""
        val = _val(val)
        if _ATOM.match(val.v):
            return val
        n = self.gen.fresh(base)
        self.emit(blk, [n], val.v)
        return Val(n, val.t)

    def mat(self, blk, val, base="t"):
        """Value and every tangent as atoms (for values used more than once)."""
        val = self.atom(blk, val, base)
        t = {}
        for k in sorted(val.t):
            c = val.t[k]
            if _ATOM.match(c):
                t[k] = c
            else:
                t[k] = f"{val.v}_d{k}"
                self.emit(blk, [t[k]], c)
        return Val(val.v, t)

    def chain(self, blk, val, deriv, base):
        """f(val) given its derivative code ``deriv`` (an atom)."""
        return {k: _mul(deriv, c) for k, c in val.t.items()}

    # ---------- expressions
    def ev(self, node, scope, blk):
        if isinstance(node, ast.Constant):
            return Const(node.value, repr(node.value))
        if isinstance(node, ast.Name):
            if node.id in scope:
                return scope[node.id]
            if node.id in self.globs:
                return Glob(node.id, self.globs[node.id])
            if node.id in ("abs", "int", "float"):
                return Glob(node.id, getattr(builtins, node.id))
            raise NotImplementedError(f"unknown name {node.id!r}")
        if isinstance(node, ast.Attribute):
            base = self.ev(node.value, scope, blk)
            if not isinstance(base, Glob):
                raise NotImplementedError(f"attribute of a non-module: {ast.unparse(node)}")
            obj = getattr(base.obj, node.attr)
            code = f"{base.code}.{node.attr}"
            if isinstance(obj, (int, float)) and not isinstance(obj, bool):
                return Const(obj, code)
            return Glob(code, obj)
        if isinstance(node, ast.Tuple):
            return Tup(self.ev(e, scope, blk) for e in node.elts)
        if isinstance(node, ast.Subscript):
            return self.subscript(node, scope, blk)
        if isinstance(node, ast.UnaryOp):
            a = self.ev(node.operand, scope, blk)
            if isinstance(node.op, ast.USub):
                if isinstance(a, Const):
                    return Const(-a.value, f"(-{a.code})")
                a = _val(a)
                return Val(f"(-{a.v})", {k: f"(-{c})" for k, c in a.t.items()})
            if isinstance(node.op, ast.Not):
                return self.passive(f"(not {_val(a).v})", a)
            raise NotImplementedError(f"unary operator {ast.unparse(node)}")
        if isinstance(node, ast.BinOp):
            return self.binop(node, scope, blk)
        if isinstance(node, ast.Compare):
            if len(node.ops) != 1:
                raise NotImplementedError(f"chained comparison {ast.unparse(node)}")
            a = self.ev(node.left, scope, blk)
            b = self.ev(node.comparators[0], scope, blk)
            op = {ast.Gt: ">", ast.Lt: "<", ast.GtE: ">=", ast.LtE: "<=", ast.Eq: "==",
                  ast.NotEq: "!="}[type(node.ops[0])]
            if isinstance(a, Const) and isinstance(b, Const):
                res = eval(f"a {op} b", {"a": a.value, "b": b.value})
                return Const(res, repr(res))
            return Val(f"({_val(a).v} {op} {_val(b).v})")
        if isinstance(node, ast.BoolOp):
            vals = [self.ev(v, scope, blk) for v in node.values]
            op = "and" if isinstance(node.op, ast.And) else "or"
            if all(isinstance(v, Const) for v in vals):
                res = all(v.value for v in vals) if op == "and" else any(v.value for v in vals)
                return Const(res, repr(res))
            return Val("(" + f" {op} ".join(_val(v).v for v in vals) + ")")
        if isinstance(node, ast.Call):
            return self.call(node, scope, blk)
        raise NotImplementedError(f"expression {ast.unparse(node)}")

    def passive(self, code, *args):
        for a in args:
            if isinstance(a, Val) and a.t:
                raise NotImplementedError(f"active operand in {code}")
        return Val(code)

    def subscript(self, node, scope, blk):
        base = self.ev(node.value, scope, blk)
        idx = self.ev(node.slice, scope, blk)
        if isinstance(base, ArrIn):
            if not isinstance(idx, Const):
                raise NotImplementedError(f"non-constant state index {ast.unparse(node)}")
            if not base.active:
                return Val(f"{base.name}[{idx.code}]")
            k = base.offset + int(idx.value)
            self.top.colcode.setdefault(
                k, idx.code if base.offset == 0 else f"{base.offset_code} + {idx.code}")
            return Val(f"{base.name}[{idx.code}]", {k: "1.0"})
        if isinstance(base, ParIn):
            if not isinstance(idx, Const):
                raise NotImplementedError(f"non-constant parameter index {ast.unparse(node)} "
                                          "where p is active")
            k = base.cols.get(int(idx.value))
            if k is None:
                return Val(f"{base.name}[{idx.code}]")
            self.top.colcode.setdefault(k, repr(k))
            return Val(f"{base.name}[{idx.code}]", {k: "1.0"})
        if isinstance(base, Tup):
            if not isinstance(idx, Const):
                raise NotImplementedError(f"non-constant tuple index {ast.unparse(node)}")
            return base.items[int(idx.value)]
        if isinstance(base, Glob) and isinstance(base.obj, tuple) and isinstance(idx, Const):
            item = base.obj[int(idx.value)]      # a declaration table of ints
            if isinstance(item, (int, float)) and not isinstance(item, bool):
                return Const(item, f"{base.code}[{idx.code}]")
        if isinstance(base, Val) and not base.t:
            return Val(f"{base.v}[{_val(idx).v}]")
        raise NotImplementedError(f"subscript {ast.unparse(node)}")

    def binop(self, node, scope, blk):
        a = self.ev(node.left, scope, blk)
        b = self.ev(node.right, scope, blk)
        op = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/"}.get(type(node.op))
        if op is None:
            raise NotImplementedError(f"operator {ast.unparse(node)}")
        if isinstance(a, Const) and isinstance(b, Const):
            try:
                value = eval(f"a {op} b", {"a": a.value, "b": b.value})
            except ZeroDivisionError:
                value = None
            return Const(value, f"({a.code} {op} {b.code})")
        a, b = _val(a), _val(b)
        if not a.t and not b.t:
            return Val(f"({a.v} {op} {b.v})")
        if op in "+-":
            t = {}
            for k in sorted(set(a.t) | set(b.t)):
                ca, cb = a.t.get(k), b.t.get(k)
                if cb is None:
                    t[k] = ca
                elif ca is None:
                    t[k] = cb if op == "+" else f"(-({cb}))"
                else:
                    t[k] = f"({ca} {op} {cb})"
            return Val(f"({a.v} {op} {b.v})", t)
        if op == "*":
            if a.t and b.t:
                a = self.atom(blk, a)
                b = self.atom(blk, b)
            elif len(a.t) + len(b.t) > 1:    # a passive factor reused per direction
                a = a if a.t else self.atom(blk, a)
                b = b if b.t else self.atom(blk, b)
            t = {}
            for k in sorted(set(a.t) | set(b.t)):
                terms = []
                if k in a.t:
                    terms.append(_mul(b.v, a.t[k]))
                if k in b.t:
                    terms.append(_mul(a.v, b.t[k]))
                t[k] = terms[0] if len(terms) == 1 else f"({terms[0]} + {terms[1]})"
            return Val(f"({a.v} * {b.v})", t)
        # division: c = a / b, dc = (da - c db) / b
        b = self.atom(blk, b)
        c = self.atom(blk, Val(f"({a.v} / {b.v})"), "q")
        many = len(set(a.t) | set(b.t)) > 1
        if many:
            r = self.atom(blk, Val(f"(1.0 / {b.v})"), "rcp")
        t = {}
        for k in sorted(set(a.t) | set(b.t)):
            num = a.t.get(k)
            if k in b.t:
                cb = b.t[k]
                d = _mul(c.v, cb)
                num = f"(-({d}))" if num is None else f"(({num}) - {d})"
            t[k] = f"({num}) * {r.v}" if many else f"({num}) / {b.v}"
        return Val(c.v, t)

    def call(self, node, scope, blk):
        if node.keywords:
            raise NotImplementedError(f"keyword arguments in {ast.unparse(node)}")
        fn = self.ev(node.func, scope, blk)
        if not isinstance(fn, Glob):
            raise NotImplementedError(f"call of {ast.unparse(node.func)}")
        args = [self.ev(a, scope, blk) for a in node.args]
        if fn.obj is np.empty or fn.obj is np.zeros:
            raise NotImplementedError("array allocation inside the model")
        if fn.code.startswith("np.") and fn.code[3:] in _INTRINSICS:
            return self.intrinsic(fn.code[3:], _val(args[0]), blk)
        if fn.code == "abs":
            a = _val(args[0])
            if not a.t:
                return Val(f"abs({a.v})")
            a = self.atom(blk, a)
            s = self.atom(blk, Val(f"(1.0 if {a.v} >= 0.0 else -1.0)"), "sgn")
            return Val(f"abs({a.v})", self.chain(blk, a, s.v, "abs"))
        if fn.code in ("int", "float") or fn.code.startswith("np."):
            return self.passive(f"{fn.code}({', '.join(_val(a).v for a in args)})", *args)
        if not hasattr(fn.obj, "py_func"):
            raise NotImplementedError(f"call of {fn.code}, not an @njit model function")
        return self.user_call(fn, args, blk)

    def intrinsic(self, name, a, blk):
        if not a.t:
            return Val(f"np.{name}({a.v})")
        a = self.atom(blk, a)
        v = self.atom(blk, Val(f"np.{name}({a.v})"), name)
        if name == "sin":
            d = self.atom(blk, Val(f"np.cos({a.v})"), "dsin")
        elif name == "cos":
            d = self.atom(blk, Val(f"(-np.sin({a.v}))"), "dcos")
        elif name == "sqrt":
            d = self.atom(blk, Val(f"(0.5 / {v.v})"), "dsqrt")
        elif name == "arctan":
            d = self.atom(blk, Val(f"(1.0 / (1.0 + {a.v} * {a.v}))"), "datan")
        elif name == "exp":
            d = v
        else:  # tanh
            d = self.atom(blk, Val(f"(1.0 - {v.v} * {v.v})"), "dtanh")
        return Val(v.v, self.chain(blk, a, d.v, name))

    def user_call(self, fn, args, blk):
        py = fn.obj.py_func
        name = py.__name__
        if any(isinstance(a, (ArrIn, ArrOut, Tup)) for a in args):
            return self.inline(fn, args, blk)
        for j, a in enumerate(args):
            if isinstance(a, ParIn):
                read = _reads_params(fn.obj, j, a.cols)
                if read is not None:
                    raise NotImplementedError(
                        f"{name} reads the active parameter p[{read}] but is called as a "
                        "whole (only the top-level model and the functions it inlines may "
                        "read active parameters)")
                args[j] = Val(a.name)      # no active read inside: p is passive there
        active = [isinstance(a, Val) and bool(a.t) for a in args]
        codes = [_val(a).v for a in args]
        spec = self.gen.spec(fn.obj, tuple(active)) if any(active) else None
        if spec is None:               # passive, or no partials: call the model function
            if name.startswith("_"):   # (a value-only copy of a private one)
                name = self.gen.spec(fn.obj, (False,) * len(args), copy=True)["name"]
            else:
                self.gen.imports[name] = py.__module__
            return Val(f"{name}({', '.join(codes)})")
        args = [self.mat(blk, a) if act else _val(a) for a, act in zip(args, active)]
        codes = [a.v for a in args]
        leaves, partials = spec["leaves"], spec["partials"]
        outs = [self.gen.fresh(f"{name}_o") for _ in leaves]
        pnames = [[f"{o}_p{j}" for j in partials[i]] for i, o in enumerate(outs)]
        self.emit(blk, outs + [n for ps in pnames for n in ps],
                  f"{spec['name']}({', '.join(codes)})")
        vals = []
        for i, o in enumerate(outs):
            t = {}
            for k in sorted({k for j in partials[i] for k in args[j].t}):
                terms = [_mul(pn, args[j].t[k]) for j, pn in zip(partials[i], pnames[i])
                         if k in args[j].t]
                t[k] = " + ".join(terms)
            vals.append(self.mat(blk, Val(o, t)))
        return _unflatten(spec["shape"], iter(vals))

    def inline(self, fn, args, blk):
        tree, globs = self.gen.source(fn.obj)
        sub = Func(self.gen, tree, globs, "inline")
        sub.top = self.top
        params = [a.arg for a in tree.args.args]
        if len(params) != len(args):
            raise NotImplementedError(f"call of {tree.name} with {len(args)} arguments")
        scope = dict(zip(params, args))
        body = [s for s in tree.body if not _is_docstring(s)]
        if not isinstance(body[-1], ast.Return) or any(
                isinstance(n, ast.Return) for s in body[:-1] for n in ast.walk(s)):
            raise NotImplementedError(f"inlined {tree.name} must end in its only return")
        sub.block(body[:-1], scope, blk)
        return sub.ev(body[-1].value, scope, blk)

    def statement_call(self, node, scope, blk):
        """A call as a statement: a model function that only writes into ``xd``
        (no return value), inlined."""
        if node.keywords:
            raise NotImplementedError(f"keyword arguments in {ast.unparse(node)}")
        fn = self.ev(node.func, scope, blk)
        if not (isinstance(fn, Glob) and hasattr(fn.obj, "py_func")):
            raise NotImplementedError(f"call statement {ast.unparse(node)}")
        args = [self.ev(a, scope, blk) for a in node.args]
        tree, globs = self.gen.source(fn.obj)
        sub = Func(self.gen, tree, globs, "inline")
        sub.top = self.top
        params = [a.arg for a in tree.args.args]
        if len(params) != len(args):
            raise NotImplementedError(f"call of {tree.name} with {len(args)} arguments")
        body = [s for s in tree.body if not _is_docstring(s)]
        if any(isinstance(n, ast.Return) for s in body for n in ast.walk(s)):
            raise NotImplementedError(f"{tree.name} called as a statement must not return")
        sub.block(body, dict(zip(params, args)), blk)

    # ---------- statements
    def block(self, stmts, scope, blk):
        """Translate statements into blk; returns True if the block always returns."""
        for s in stmts:
            if _is_docstring(s):
                continue
            if isinstance(s, ast.Assign):
                if len(s.targets) != 1:
                    raise NotImplementedError(f"chained assignment {ast.unparse(s)}")
                self.assign(s.targets[0], self.ev(s.value, scope, blk), scope, blk)
            elif isinstance(s, ast.AugAssign):
                node = ast.BinOp(left=ast.Name(id=s.target.id, ctx=ast.Load()), op=s.op,
                                 right=s.value)
                self.assign(s.target, self.ev(node, scope, blk), scope, blk)
            elif isinstance(s, ast.If):
                cond = self.ev(s.test, scope, blk)
                if isinstance(cond, Const):
                    if self.block(s.body if cond.value else s.orelse, scope, blk):
                        return True
                    continue
                cond = self.passive(_val(cond).v, cond)
                b1, b2 = Block(), Block()
                s1, s2 = dict(scope), dict(scope)
                r1 = self.block(s.body, s1, b1)
                r2 = self.block(s.orelse, s2, b2)
                blk.append(("if", cond.v, b1, b2))
                if r1 and r2:
                    return True
                if r1 or r2:
                    scope.clear()
                    scope.update(s2 if r1 else s1)
                else:
                    self.merge(scope, s1, s2, b1, b2)
            elif isinstance(s, ast.Return):
                if self.mode != "spec":
                    raise NotImplementedError(f"return inside {self.tree.name}")
                res = self.ev(s.value, scope, blk)
                rid = len(self.returns)
                self.returns.append(res)
                blk.append(("r", rid))
                return True
            elif isinstance(s, ast.For):
                # unrolled: a loop over range(n) with n known at generation time
                it = s.iter
                if not (isinstance(it, ast.Call) and isinstance(it.func, ast.Name)
                        and it.func.id == "range" and len(it.args) == 1 and not s.orelse
                        and isinstance(s.target, ast.Name)):
                    raise NotImplementedError(f"loop {ast.unparse(s.iter)}: only "
                                              "range(n), n a module constant")
                n = self.ev(it.args[0], scope, blk)
                if not isinstance(n, Const):
                    raise NotImplementedError(f"loop bound {ast.unparse(it.args[0])} is not "
                                              "a constant")
                for k in range(int(n.value)):
                    scope[s.target.id] = Const(k, repr(k))
                    if self.block(s.body, scope, blk):
                        raise NotImplementedError("return inside a loop")
                scope.pop(s.target.id, None)
            elif isinstance(s, ast.Expr):
                if isinstance(s.value, ast.Call) and self.mode != "spec":
                    self.statement_call(s.value, scope, blk)
                    continue
                raise NotImplementedError(f"expression statement {ast.unparse(s)}")
            else:
                raise NotImplementedError(f"statement {type(s).__name__}: {ast.unparse(s)}")
        return False

    def assign(self, target, val, scope, blk):
        if isinstance(target, ast.Name):
            scope[target.id] = self.bind(target.id, val, blk)
        elif isinstance(target, ast.Tuple):
            if isinstance(val, Val) and not val.t:       # passive tuple-valued call
                names = [self.gen.fresh(e.id) for e in target.elts]
                self.emit(blk, names, val.v)
                val = Tup(Val(n) for n in names)
            if not isinstance(val, Tup) or len(val.items) != len(target.elts):
                raise NotImplementedError(f"tuple unpacking of {type(val).__name__}")
            for e, v in zip(target.elts, val.items):
                self.assign(e, v, scope, blk)
        elif isinstance(target, ast.Subscript):
            arr = self.ev(target.value, scope, blk)
            if not isinstance(arr, ArrOut):
                raise NotImplementedError(f"store into {ast.unparse(target.value)}")
            idx = self.ev(target.slice, scope, blk)
            if not isinstance(idx, Const):
                raise NotImplementedError(f"non-constant output index {ast.unparse(target)}")
            val = _val(val)
            for k in sorted(val.t):
                blk.append(("j", f"J[{idx.code}, {self.top.colcode[k]}] = {val.t[k]}"))
        else:
            raise NotImplementedError(f"assignment target {ast.unparse(target)}")

    def bind(self, name, val, blk):
        if isinstance(val, (Const, Tup, Glob, ArrIn, ArrOut, ParIn)):
            return val
        if _ATOM.match(val.v) and all(_ATOM.match(c) for c in val.t.values()):
            return val
        n = self.gen.fresh(name)
        self.emit(blk, [n], val.v)
        t = {}
        for k in sorted(val.t):
            c = val.t[k]
            t[k] = c if _ATOM.match(c) else f"{n}_d{k}"
            if t[k] != c:
                self.emit(blk, [t[k]], c)
        return Val(n, t)

    def merge(self, scope, s1, s2, b1, b2):
        for name in list(s1):
            if name not in s2:
                scope.pop(name, None)
                continue
            v1, v2 = s1[name], s2[name]
            if v1 is v2:
                scope[name] = v1
                continue
            if isinstance(v1, Const) and isinstance(v2, Const) and v1.code == v2.code:
                scope[name] = v1
                continue
            v1, v2 = _val(v1), _val(v2)
            n = self.gen.fresh(name)
            dirs = sorted(set(v1.t) | set(v2.t))
            for v, b in ((v1, b1), (v2, b2)):
                self.emit(b, [n], v.v)
                for k in dirs:
                    self.emit(b, [f"{n}_d{k}"], v.t.get(k, "0.0"))
            scope[name] = Val(n, {k: f"{n}_d{k}" for k in dirs})
        for name in list(scope):
            if name not in s1:
                scope.pop(name)


def _is_docstring(s):
    return isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant) \
        and isinstance(s.value.value, str)


def _flatten(o, out):
    if isinstance(o, Tup):
        return tuple(_flatten(i, out) for i in o.items)
    out.append(_val(o))
    return None


def _unflatten(shape, it):
    if shape is None:
        return next(it)
    return Tup(_unflatten(s, it) for s in shape)


def _const_index(node, globs):
    """Value of an index expression made of module constants (``L.P_KF``, ``3``), or
    None."""
    if isinstance(node, ast.Constant) and isinstance(node.value, int):
        return node.value
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
        v = getattr(globs.get(node.value.id), node.attr, None)
        return v if isinstance(v, int) and not isinstance(v, bool) else None
    if isinstance(node, ast.Name):
        v = globs.get(node.id)
        return v if isinstance(v, int) and not isinstance(v, bool) else None
    return None


def _reads_params(fn, pos, cols, seen=None):
    """The first active parameter index that ``fn`` (argument ``pos`` being ``p``), or a
    model function it passes ``p`` on to, reads at a constant index; 0 if none. (Reads at
    computed indices, e.g. the steering samples ``p[P_DF0 + k]``, are not seen: the
    generated module's tests compare every column with central differences.)"""
    seen = set() if seen is None else seen
    key = (fn.py_func.__module__, fn.py_func.__name__, pos)
    if key in seen:
        return None
    seen.add(key)
    py = fn.py_func
    tree = ast.parse(textwrap.dedent(inspect.getsource(py))).body[0]
    pname = tree.args.args[pos].arg
    globs = py.__globals__
    for node in ast.walk(tree):
        if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name) \
                and node.value.id == pname:
            c = _const_index(node.slice, globs)
            if c is not None and c in cols:
                return c
        if isinstance(node, ast.Call):
            callee = None
            if isinstance(node.func, ast.Name):
                callee = globs.get(node.func.id)
            for j, a in enumerate(node.args):
                if isinstance(a, ast.Name) and a.id == pname and hasattr(callee, "py_func"):
                    r = _reads_params(callee, j, cols, seen)
                    if r is not None:
                        return r
    return None


# ----------------------------------------------------------------- specs
def _spec(self, fn, active, copy=False):
    """Translation of ``fn`` for the activity pattern ``active`` of its arguments
    (None if no output depends on an active one); ``copy``: a value-only copy."""
    key = (fn.py_func.__module__, fn.py_func.__name__, active)
    if key in self.specs:
        return self.specs[key]
    tree, globs = self.source(fn)
    f = Func(self, tree, globs, "spec")
    f.top = None
    params = [a.arg for a in tree.args.args]
    scope = {}
    for j, (pname, act) in enumerate(zip(params, active)):
        scope[pname] = Val(pname, {j: "1.0"}) if act else Val(pname)
    blk = Block()
    if not f.block(tree.body, scope, blk):
        raise NotImplementedError(f"{tree.name} may end without return")
    shape = None
    leaves = []
    for r in f.returns:
        lv = []
        sh = _flatten(r, lv)
        if leaves and (sh != shape or len(lv) != len(leaves[0])):
            raise NotImplementedError(f"{tree.name}: returns of different shapes")
        shape = sh
        leaves.append(lv)
    n_out = len(leaves[0])
    partials = [sorted({k for lv in leaves for k in lv[i].t}) for i in range(n_out)]
    if not any(partials) and not copy:
        self.specs[key] = None
        return None
    if copy:
        name = f"_v_{tree.name.lstrip('_')}"
    else:
        name = f"_d_{tree.name.lstrip('_')}_" + "".join("a" if a else "p" for a in active)
    for rid, lv in enumerate(leaves):
        codes = [v.v for v in lv] + [v.t.get(j, "0.0") for i, v in enumerate(lv)
                                     for j in partials[i]]
        _replace_return(blk, rid, "return " + ", ".join(codes))
    wrt = ", ".join(p for p, a in zip(params, active) if a)
    doc = (f"Copy of {tree.name} (values only)." if copy else
           f"{tree.name} and its partial derivatives with respect to {wrt}.")
    spec = {"name": name, "params": params, "block": blk, "shape": shape,
            "leaves": leaves[0], "partials": partials, "doc": doc}
    self.specs[key] = spec
    self.spec_order.append(key)
    return spec


Gen.spec = _spec


def _replace_return(blk, rid, code):
    for i, s in enumerate(blk):
        if s[0] == "r" and s[1] == rid:
            blk[i] = ("ret", code)
            return True
        if s[0] == "if" and (_replace_return(s[2], rid, code) or _replace_return(s[3], rid, code)):
            return True
    return False


# ----------------------------------------------------------------- dead code and output
def _uses(code):
    return set(_NAME.findall(code))


def _collect(blk, used):
    for s in blk:
        if s[0] == "a":
            used.update(_uses(s[2]))
        elif s[0] in ("j", "ret"):
            used.update(_uses(s[1]))
        elif s[0] == "if":
            used.update(_uses(s[1]))
            _collect(s[2], used)
            _collect(s[3], used)
    return used


def _prune(blk, used):
    """blk without the assignments to unused names; returns (block, changed)."""
    out, changed = Block(), False
    for s in blk:
        if s[0] == "a" and not any(t in used for t in s[1]):
            changed = True
            continue
        if s[0] == "if":
            (t, c1), (e, c2) = _prune(s[2], used), _prune(s[3], used)
            changed = changed or c1 or c2
            if not t and not e:
                changed = True
                continue
            s = ("if", s[1], t, e)
        out.append(s)
    return out, changed


def _dce(blk):
    """Drop assignments whose targets are never used (the code is in SSA form)."""
    changed = True
    while changed:
        new, changed = _prune(blk, _collect(blk, set()))
        blk[:] = new
    return blk


def _render(blk, indent):
    pad = "    " * indent
    lines = []
    for s in blk:
        if s[0] == "a":
            lines.append(f"{pad}{', '.join(s[1])} = {s[2]}")
        elif s[0] in ("j", "ret"):
            lines.append(pad + s[1])
        elif s[0] == "if":
            lines.append(f"{pad}if {s[1]}:")
            lines += _render(s[2], indent + 1) or [pad + "    pass"]
            if s[3]:
                lines.append(f"{pad}else:")
                lines += _render(s[3], indent + 1)
        else:
            raise AssertionError(s)
    return lines


def _counts(blk):
    n = 0
    for s in blk:
        n += 1
        if s[0] == "if":
            n += _counts(s[2]) + _counts(s[3])
    return n


def _top(gen, fn, name, nx_code, ncols_code, bindings, doc):
    tree, globs = gen.source(fn)
    f = Func(gen, tree, globs, "top")
    f.top = f
    f.colcode = {}
    params = [a.arg for a in tree.args.args]
    scope = {p: bindings[p] for p in params}
    blk = Block()
    f.block(tree.body, scope, blk)
    _dce(blk)
    head = ["@njit(cache=True, fastmath=False)", f"def {name}(x, u, t, p):",
            f'    """{doc}"""',
            f"    J = np.zeros(({nx_code}, {ncols_code}))"]
    return head + _render(blk, 1) + ["    return J"], _counts(blk)


def generate():
    """Source text of :mod:`bptt.vehicle.jacobian`."""
    from . import layout as L
    from . import model7, model10
    gen = Gen()
    common = {"t": Val("t"), "p": Val("p"), "xd": ArrOut(), "out": ArrOut(),
              "want": Const(False, "False")}
    tops = []
    for fn, name, nx, nxc, what in (
            (model10.eval10, "jac10", 18, "L.N_STATES", "10-DOF model, :func:`rhs10`"),
            (model7.eval7, "jac7", 12, "L.N_STATES_7", "7-DOF model, :func:`rhs7`")):
        b = dict(common, x=ArrIn("x", 0, "0"), u=ArrIn("u", nx, nxc))
        doc = (f"Exact ``[X U] = [d phi/dx, d phi/du]`` (eqs. (33)-(34), (36)) of the {what}."
               f"\n\n    Same arguments as the right-hand side; returns a C-contiguous array of "
               f"shape\n    ({nxc}, {nxc} + 2).")
        lines, _ = _top(gen, fn, name, nxc, f"{nxc} + 2", b, doc)
        tops.append(lines)
    cols = {c: k for k, c in enumerate(L.DESIGN_PARAMS)}
    for fn, name, nxc, what in (
            (model10.eval10, "jac10_params", "L.N_STATES", "10-DOF model, :func:`rhs10`"),
            (model7.eval7, "jac7_params", "L.N_STATES_7", "7-DOF model, :func:`rhs7`")):
        b = dict(common, x=ArrIn("x", 0, "0", active=False), u=ArrIn("u", 0, "0", active=False),
                 p=ParIn("p", cols))
        doc = (f"Exact ``d phi/dp`` of the {what}, for the parameters\n    "
               f"``p[L.DESIGN_PARAMS[c]]`` (column c).\n\n    Same arguments as the "
               f"right-hand side; returns a C-contiguous array of shape\n    "
               f"({nxc}, L.N_DESIGN).")
        lines, _ = _top(gen, fn, name, nxc, "L.N_DESIGN", b, doc)
        tops.append(lines)
    digest = source_digest(gen.sources)
    imports = sorted(gen.imports.items())
    names = textwrap.fill(", ".join(sorted(gen.sources)) + ".", 88)
    out = [_HEADER.format(names=names)]
    by_mod = {}
    for fname, mod in imports:
        by_mod.setdefault(mod, []).append(fname)
    out.append("import numpy as np\nfrom numba import njit\n\nfrom . import actuators as A\n"
               "from . import layout as L")
    for mod in sorted(by_mod):
        out.append(f"from {'.' + mod.rsplit('.', 1)[1]} import {', '.join(sorted(by_mod[mod]))}")
    srcs = "".join(f"\n    {q!r}," for q in sorted(gen.sources))
    out.append(f'\n__all__ = ["jac10", "jac7", "jac10_params", "jac7_params"]\n\n#: model functions this module was generated from'
               f'\nSOURCES = ({srcs}\n)\nSOURCE_DIGEST = "{digest}"\n')
    out.append(_render_specs(gen))
    for lines in tops:
        out.append("\n")
        out.append("\n".join(lines))
    out.append(_FOOTER)
    return "\n".join(out) + "\n"


def _render_specs(gen):
    out = []
    for key in gen.spec_order:
        s = gen.specs[key]
        _dce(s["block"])
        out.append(f"\n@njit(cache=True, fastmath=False)\ndef {s['name']}"
                   f"({', '.join(s['params'])}):\n    \"\"\"{s['doc']}\"\"\"")
        out.append("\n".join(_render(s["block"], 1)))
    return "\n".join(out)


def translate(fn, active):
    """Tangent of one ``@njit`` function of scalars: ``(source, name)`` of the generated
    function returning its values and then the partial derivatives of each output with
    respect to the arguments flagged in ``active`` (for tests and inspection)."""
    gen = Gen()
    spec = gen.spec(fn, tuple(bool(a) for a in active))
    if spec is None:
        raise ValueError(f"no output of {fn.py_func.__name__} depends on the active arguments")
    return _render_specs(gen), spec["name"]


def source_digest(sources):
    """Digest of the model functions' syntax trees (docstrings, comments and layout
    excluded, so that only a change of the code makes jacobian.py stale)."""
    h = hashlib.sha256()
    for k in sorted(sources):
        tree = ast.parse(textwrap.dedent(sources[k]))
        for node in ast.walk(tree):
            body = getattr(node, "body", None)
            if isinstance(body, list) and body and _is_docstring(body[0]):
                node.body = body[1:] or [ast.Pass()]
        h.update(k.encode())
        h.update(ast.dump(tree).encode())
    return h.hexdigest()[:16]


_HEADER = '''"""Exact Jacobians of the vehicle models -- GENERATED, do not edit.

Written by ``python -m bptt.vehicle._adgen`` (forward-mode source transformation,
see that module) from

{names}

Regenerate after any change of these functions; tests/test_vehicle_jacobian.py
fails while this file is stale, and importing it warns.

Use: ``bptt.Problem(dynamics=rhs10, dynamics_jacobian=jac10, ...)`` with
``discretize(..., jacobian="analytic")``.
"""
# ruff: noqa
'''

_FOOTER = '''

def _check_current():
    import inspect
    import textwrap
    import warnings
    from importlib import import_module

    from ._adgen import source_digest
    try:
        src = {}
        for q in SOURCES:
            mod, name = q.rsplit(".", 1)
            fn = getattr(import_module(mod), name)
            src[q] = textwrap.dedent(inspect.getsource(fn.py_func))
        ok = source_digest(src) == SOURCE_DIGEST
    except (OSError, AttributeError):
        return
    if not ok:
        warnings.warn("bptt.vehicle.jacobian is stale: the model source changed since it "
                      "was generated; run `python -m bptt.vehicle._adgen`", RuntimeWarning,
                      stacklevel=2)


_check_current()'''


def main(argv=None):
    """``python -m bptt.vehicle._adgen [--check]``: (re)write jacobian.py, or with
    ``--check`` only report whether it is current (exit status 1 if not)."""
    import sys
    args = sys.argv[1:] if argv is None else argv
    path = os.path.join(os.path.dirname(__file__), "jacobian.py")
    text = generate()
    if "--check" in args:
        with open(path) as fh:
            ok = fh.read() == text
        print(f"{path}: {'current' if ok else 'STALE, regenerate'}")
        return 0 if ok else 1
    with open(path, "w") as fh:
        fh.write(text)
    print(f"wrote {path}: {text.count(chr(10))} lines")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
