"""STL requirements over episode signals: robustness by rtamt, or by numpy for the common fragment.

Semantics are rtamt's discrete-time offline semantics with one sample per tick (so time bounds
are in ticks); the robustness of a formula is its value at the first sample:

* ``x >= c``, ``x > c`` → ``x - c``; ``x <= c``, ``x < c`` → ``c - x``; ``x == c`` →
  ``-|x - c|``; ``x != c`` (rtamt's ``x !== c``) → ``|x - c|``; either side may be an
  arithmetic expression;
* ``not φ`` → ``-φ``; ``and`` → min; ``or`` → max; ``φ implies ψ`` → ``max(-φ, ψ)``;
* ``always[a:b] φ`` at ``t`` → min of ``φ`` over ticks ``t+a..t+b``, ticks past the end
  count as +inf; ``eventually[a:b] φ`` → max, ticks past the end count as -inf; without a
  bound, over ``t..end``.

:class:`Formula` parses the fragment above itself (with positions in error messages) and
evaluates it with running minima and maxima in numpy (O(n) per operator); any other rtamt
formula (``until``, ``since``, ``prev``, ``rise``, ...) is evaluated by rtamt. Both paths are
proven equal on random signals and formulas by ``tests/campaigns/test_stl.py``.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from mjtestbed.errors import ConfigError

ENGINES = ("auto", "numpy", "rtamt")

_TOKEN = re.compile(
    r"\s*(?:(?P<num>\d+\.\d*(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?|\d+(?:[eE][+-]?\d+)?)"
    r"|(?P<id>[A-Za-z_][A-Za-z_0-9]*)"
    r"|(?P<op>>=|<=|==|!==|!=|->|[-+*/()<>\[\]:!&|]))"
)
_KEYWORDS = {
    "always",
    "eventually",
    "and",
    "or",
    "not",
    "implies",
    "G",
    "F",
    "abs",
    "until",
    "since",
    "historically",
    "once",
    "prev",
    "next",
    "rise",
    "fall",
    "iff",
    "xor",
    "sqrt",
    "exp",
    "pow",
    "H",
    "O",
    "U",
    "S",
    "X",
    "inf",
    "true",
    "false",
}
_FRAGMENT = {"always", "eventually", "and", "or", "not", "implies", "G", "F", "abs"}
_REL = (">=", "<=", ">", "<", "==", "!==", "!=")
_ALWAYS = {"always", "G"}
_EVENTUALLY = {"eventually", "F"}


@dataclass(frozen=True)
class _Tok:
    kind: str  # "num", "id", "op", "end"
    text: str
    pos: int  # 1-based column in the formula


class _Outside(Exception):
    """The formula uses rtamt grammar beyond the numpy fragment."""


def _tokens(text: str) -> list[_Tok]:
    toks: list[_Tok] = []
    i = 0
    while i < len(text):
        if text[i:].strip() == "":
            break
        m = _TOKEN.match(text, i)
        if m is None or m.end() == i:
            j = i + len(text[i:]) - len(text[i:].lstrip())
            raise ConfigError(f"unexpected character {text[j]!r} at column {j + 1}")
        kind = m.lastgroup or "op"
        toks.append(_Tok(kind, m.group(kind), m.start(kind) + 1))
        i = m.end()
    toks.append(_Tok("end", "", len(text) + 1))
    return toks


def _check_names(toks: list[_Tok], signals: Iterable[str]) -> None:
    known = set(signals)
    for t in toks:
        if t.kind == "id" and t.text not in _KEYWORDS and t.text not in known:
            raise ConfigError(
                f"unknown signal {t.text!r} at column {t.pos}; signals are: "
                + ", ".join(sorted(known))
            )


def _check_intervals(toks: list[_Tok]) -> None:
    for i, t in enumerate(toks):
        if t.text != "[":
            continue
        parts = toks[i + 1 : i + 5]
        shape = [p.kind if p.kind != "op" else p.text for p in parts]
        if shape != ["num", ":", "num", "]"]:
            raise ConfigError(
                f"time bound at column {t.pos} must look like [a:b] with ticks a <= b"
            )
        a, b = float(parts[0].text), float(parts[2].text)
        if a != int(a) or b != int(b):
            raise ConfigError(
                f"time bound [{parts[0].text}:{parts[2].text}] at column "
                f"{t.pos} must be whole ticks"
            )
        if a > b:
            raise ConfigError(
                f"time bound [{parts[0].text}:{parts[2].text}] at column {t.pos} is empty (a > b)"
            )


# ---- numpy fragment: AST as nested tuples -------------------------------------------------


class _Parser:
    """Recursive descent over the fragment; raises _Outside for other rtamt grammar."""

    def __init__(self, toks: list[_Tok]) -> None:
        self.toks = toks
        self.i = 0

    def peek(self) -> _Tok:
        return self.toks[self.i]

    def take(self, text: str | None = None) -> _Tok:
        t = self.toks[self.i]
        if text is not None and t.text != text:
            raise ConfigError(f"expected {text!r} at column {t.pos}, got {t.text or 'the end'!r}")
        self.i += 1
        return t

    def formula(self) -> tuple:
        node = self.disj()
        while self.peek().text in ("implies", "->"):  # left-associative, as in rtamt
            self.take()
            node = ("implies", node, self.disj())
        return node

    def disj(self) -> tuple:
        node = self.conj()
        while self.peek().text in ("or", "|"):
            self.take()
            node = ("or", node, self.conj())
        return node

    def conj(self) -> tuple:
        node = self.unary()
        while self.peek().text in ("and", "&"):
            self.take()
            node = ("and", node, self.unary())
        return node

    def unary(self) -> tuple:
        t = self.peek()
        if t.text in ("not", "!"):
            self.take()
            return ("not", self.unary())
        if t.text in _ALWAYS or t.text in _EVENTUALLY:
            self.take()
            lo, hi = 0, None
            if self.peek().text == "[":
                self.take()
                lo = int(float(self.take().text))
                self.take(":")
                hi = int(float(self.take().text))
                self.take("]")
            op = "always" if t.text in _ALWAYS else "eventually"
            return (op, lo, hi, self.unary())
        if t.kind == "id" and t.text in _KEYWORDS and t.text != "abs":
            raise _Outside(t.text)
        if t.text == "(":
            start = self.i
            try:
                return self.comparison()
            except (ConfigError, _Outside):
                self.i = start
            self.take("(")
            node = self.formula()
            self.take(")")
            return node
        return self.comparison()

    def comparison(self) -> tuple:
        left = self.expr()
        t = self.peek()
        if t.text not in _REL:
            raise ConfigError(
                f"expected a comparison ({', '.join(_REL)}) at column {t.pos}, "
                f"got {t.text or 'the end'!r}"
            )
        self.take()
        return ("cmp", t.text, left, self.expr())

    def expr(self) -> tuple:
        node = self.term()
        while self.peek().text in ("+", "-"):
            op = self.take().text
            node = ("arith", op, node, self.term())
        return node

    def term(self) -> tuple:
        node = self.factor()
        while self.peek().text in ("*", "/"):
            op = self.take().text
            node = ("arith", op, node, self.factor())
        return node

    def factor(self) -> tuple:
        t = self.peek()
        if t.text == "-":
            self.take()
            return ("neg", self.factor())
        if t.kind == "num":
            self.take()
            return ("const", float(t.text))
        if t.text == "abs":
            self.take()
            self.take("(")
            node = self.expr()
            self.take(")")
            return ("abs", node)
        if t.kind == "id" and t.text not in _KEYWORDS:
            self.take()
            return ("var", t.text)
        if t.kind == "id":
            raise _Outside(t.text)
        if t.text == "(":
            self.take()
            node = self.expr()
            self.take(")")
            return node
        raise ConfigError(f"unexpected {t.text or 'end of formula'!r} at column {t.pos}")


def _window(x: np.ndarray, lo: int, hi: int | None, *, use_min: bool) -> np.ndarray:
    """``y[t] = min`` (or max) of ``x[t+lo .. t+hi]``, ticks past the end neutral (±inf)."""
    n = x.size
    fill = np.inf if use_min else -np.inf
    acc = np.minimum if use_min else np.maximum
    if hi is None:  # unbounded: suffix reduction from t + lo
        suffix = acc.accumulate(x[::-1])[::-1]
        out = np.full(n, fill)
        if lo < n:
            out[: n - lo] = suffix[lo:]
        return out
    w = hi - lo + 1
    # van Herk / Gil-Werman: running reductions inside blocks of w give every window in O(n).
    m = -(-(n + lo + w) // w) * w
    padded = np.full(m, fill)
    padded[:n] = x
    blocks = padded.reshape(-1, w)
    g = acc.accumulate(blocks, axis=1).ravel()  # prefix within block
    h = acc.accumulate(blocks[:, ::-1], axis=1)[:, ::-1].ravel()  # suffix within block
    start = np.arange(n) + lo
    return acc(h[start], g[start + w - 1])


def _eval(node: tuple, sig: Mapping[str, np.ndarray], n: int) -> np.ndarray:
    kind = node[0]
    if kind == "const":
        return np.full(n, node[1])
    if kind == "var":
        return np.asarray(sig[node[1]], dtype=np.float64)
    if kind == "neg":
        return -_eval(node[1], sig, n)
    if kind == "abs":
        return np.abs(_eval(node[1], sig, n))
    if kind == "arith":
        a, b = _eval(node[2], sig, n), _eval(node[3], sig, n)
        return {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide}[node[1]](a, b)
    if kind == "cmp":
        a, b = _eval(node[2], sig, n), _eval(node[3], sig, n)
        op = node[1]
        if op in (">=", ">"):
            return a - b
        if op in ("<=", "<"):
            return b - a
        return -np.abs(a - b) if op == "==" else np.abs(a - b)  # != and rtamt's !==
    if kind == "not":
        return -_eval(node[1], sig, n)
    if kind in ("and", "or"):
        a, b = _eval(node[1], sig, n), _eval(node[2], sig, n)
        return np.minimum(a, b) if kind == "and" else np.maximum(a, b)
    if kind == "implies":
        return np.maximum(-_eval(node[1], sig, n), _eval(node[2], sig, n))
    _, lo, hi, child = node
    return _window(_eval(child, sig, n), lo, hi, use_min=kind == "always")


def _rtamt():
    # antlr4 4.7 (rtamt's parser runtime) imports typing.io, deprecated on Python 3.11.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import rtamt
    return rtamt


def _rtamt_message(exc: Exception) -> str:
    msg = str(exc).replace("RTAMT Exception:", "").strip()
    m = re.match(r"(\d+):(\d+):\s*Syntax ERROR,?\s*(.*)", msg)
    if m:
        detail = re.sub(r"\s*expecting \{.*", "", m.group(3)).strip()
        return f"syntax error at column {int(m.group(2)) + 1}: {detail}"
    return msg


class Formula:
    """A parsed STL formula over named signals.

    Args:
        text: the formula, rtamt syntax, time bounds in ticks (``always[0:100] (fuel_pct >= 5)``).
        signals: the signal names it may use.
        engine: ``"auto"`` (numpy for the fragment, else rtamt), ``"numpy"`` or ``"rtamt"``.

    Raises:
        ConfigError: a syntax error, an unknown signal or a bad time bound, naming the column.
    """

    def __init__(self, text: str, signals: Iterable[str], *, engine: str = "auto") -> None:
        if engine not in ENGINES:
            raise ConfigError(f"engine={engine!r} is not one of {', '.join(ENGINES)}")
        self.text = text
        self.signals = tuple(signals)
        if not text.strip():
            raise ConfigError("formula is empty")
        toks = _tokens(text)
        _check_names(toks, self.signals)
        _check_intervals(toks)
        self._ast: tuple | None = None
        outside: str | None = None
        try:
            beyond = [t for t in toks if t.kind == "id" and t.text in _KEYWORDS - _FRAGMENT]
            if beyond:
                raise _Outside(beyond[0].text)
            parser = _Parser(toks)
            ast = parser.formula()
            if parser.peek().kind != "end":
                t = parser.peek()
                raise ConfigError(f"unexpected {t.text!r} at column {t.pos}")
            self._ast = ast
        except _Outside as exc:
            outside = str(exc)
        except ConfigError:
            # rtamt's grammar is the reference for what is valid: its message wins.
            self._rtamt_spec()
            raise
        self.variables = tuple(
            sorted({t.text for t in toks if t.kind == "id" and t.text in self.signals})
        )
        if engine == "numpy" and self._ast is None:
            raise ConfigError(f"operator {outside!r} is outside the numpy fragment; use rtamt")
        self.engine = "numpy" if (engine != "rtamt" and self._ast is not None) else "rtamt"
        self._spec = self._rtamt_spec() if self.engine == "rtamt" else None

    def _rtamt_spec(self) -> Any:
        rtamt = _rtamt()
        spec = rtamt.StlDiscreteTimeSpecification()
        for name in self.signals:
            spec.declare_var(name, "float")
        spec.spec = re.sub(r"!=(?!=)", "!==", self.text)  # rtamt spells not-equal !==
        try:
            spec.parse()
        except Exception as exc:  # rtamt raises RTAMTException and antlr errors
            raise ConfigError(_rtamt_message(exc)) from None
        return spec

    @property
    def conjuncts(self) -> list[str]:
        """The top-level ``and`` clauses as text (one entry when the root is not an ``and``)."""
        return _split_top(self.text, ("and", "&"))

    def trace(self, signals: Mapping[str, np.ndarray]) -> np.ndarray:
        """Robustness at every sample, ``(n,)`` float64 (``n`` = length of the signals)."""
        n = len(next(iter(signals.values()))) if signals else 0
        if n == 0:
            raise ConfigError("cannot evaluate a formula over an empty trace")
        if self.engine == "numpy":
            return np.asarray(_eval(self._ast, signals, n), dtype=np.float64)
        return self.rtamt_trace(signals)

    def rtamt_trace(self, signals: Mapping[str, np.ndarray]) -> np.ndarray:
        """Robustness at every sample by rtamt (the reference), ``(n,)`` float64."""
        spec = self._spec if self._spec is not None else self._rtamt_spec()
        self._spec = spec
        n = len(next(iter(signals.values())))
        if n < 2:  # rtamt 0.4.10's offline interpreter fails on a one-sample trace
            raise ConfigError("rtamt needs a trace of at least 2 samples")
        data: dict[str, list[float]] = {"time": list(range(n))}
        for name in self.signals:
            # fresh lists: rtamt pads bounded operators' inputs in place
            data[name] = [float(v) for v in signals[name]] if name in signals else [0.0] * n
        rob = spec.evaluate(data)
        return np.array([float(v) for _, v in rob], dtype=np.float64)

    def robustness(self, signals: Mapping[str, np.ndarray]) -> float:
        """Robustness at the first sample (below 0: the requirement is violated)."""
        return float(self.trace(signals)[0])


def _split_top(text: str, ops: tuple[str, ...]) -> list[str]:
    """Split at unparenthesised ``ops``; one part when a weaker operator (or, implies) is there."""
    toks = [t for t in _tokens(text) if t.kind != "end"]
    depth, cuts, weaker = 0, [], False
    for i, t in enumerate(toks):
        if t.text in ("(", "["):
            depth += 1
        elif t.text in (")", "]"):
            depth -= 1
        elif depth == 0 and t.text in ops:
            cuts.append(i)
        elif depth == 0 and t.text in ("or", "|", "implies", "->", "iff", "xor"):
            weaker = True
    if weaker or not cuts:
        return [text.strip()]
    parts, prev = [], 0
    for c in [*cuts, len(toks)]:
        seg = toks[prev:c]
        a, b = seg[0].pos - 1, seg[-1].pos - 1 + len(seg[-1].text)
        parts.append(text[a:b].strip())
        prev = c + 1
    return parts
