"""Distributions of drawn scenario values in a Monte Carlo file (one key each).

``uniform: [low, high]``; ``normal: {mean, sd}``; ``lognormal: {mean, sd}`` (of the log);
``fixed: [v0, v1, ...]`` (sample i takes ``v[i % len]``); ``choice: {values: [...], p:
[...]}`` (``p`` optional, uniform).
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...support.errors import ScenarioError

__all__ = ["Distribution", "KINDS"]

KINDS = ("uniform", "normal", "lognormal", "fixed", "choice")


def _number(value, source, key, what="a number") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(source, key, what, value)
    return float(value)


@dataclass(frozen=True)
class Distribution:
    """One drawn scenario value.

    kind : 'uniform' (args (low, high)), 'normal' / 'lognormal' (args (mean, sd); for
    lognormal of the log), 'fixed' (args: the values, cycled by sample index), 'choice'
    (args (values, p)).
    """

    kind: str
    args: tuple

    @classmethod
    def parse(cls, spec: Any, source: str, key: str) -> "Distribution":
        expected = "a mapping with one of " + ", ".join(KINDS)
        if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in KINDS:
            raise ScenarioError(source, key, expected + " (a constant belongs in set)", spec)
        kind, arg = next(iter(spec.items()))
        k = f"{key}.{kind}"
        if kind == "uniform":
            what = "a list [low, high] of two numbers with low < high"
            if not isinstance(arg, list) or len(arg) != 2:
                raise ScenarioError(source, k, what, arg)
            low, high = (_number(a, source, k, what) for a in arg)
            if not low < high:
                raise ScenarioError(source, k, what, arg)
            return cls(kind, (low, high))
        if kind in ("normal", "lognormal"):
            if not isinstance(arg, dict):
                raise ScenarioError(source, k, "a mapping {mean, sd}", arg)
            for name in arg:
                if name not in ("mean", "sd"):
                    raise ScenarioError(source, f"{k}.{name}", "one of the keys mean, sd (unknown key)")
            for name in ("mean", "sd"):
                if name not in arg:
                    raise ScenarioError(source, f"{k}.{name}", "a number (missing)")
            mean = _number(arg["mean"], source, f"{k}.mean")
            sd = _number(arg["sd"], source, f"{k}.sd", "a number >= 0")
            if sd < 0:
                raise ScenarioError(source, f"{k}.sd", "a number >= 0", arg["sd"])
            return cls(kind, (mean, sd))
        if kind == "fixed":
            if not isinstance(arg, list) or not arg:
                raise ScenarioError(source, k, "a non-empty list of values", arg)
            return cls(kind, tuple(arg))
        # choice
        if not isinstance(arg, dict):
            raise ScenarioError(source, k, "a mapping {values, p}", arg)
        for name in arg:
            if name not in ("values", "p"):
                raise ScenarioError(source, f"{k}.{name}", "one of the keys values, p (unknown key)")
        values = arg.get("values")
        if not isinstance(values, list) or not values:
            raise ScenarioError(source, f"{k}.values", "a non-empty list of values", values)
        p = arg.get("p")
        if p is None:
            p = [1.0 / len(values)] * len(values)
        else:
            what = f"a list of {len(values)} probabilities >= 0 summing to 1"
            if not isinstance(p, list) or len(p) != len(values):
                raise ScenarioError(source, f"{k}.p", what, p)
            p = [_number(q, source, f"{k}.p", what) for q in p]
            if min(p) < 0 or abs(sum(p) - 1.0) > 1e-9:
                raise ScenarioError(source, f"{k}.p", what, arg["p"])
        return cls(kind, (tuple(values), tuple(p)))

    @property
    def continuous(self) -> bool:
        return self.kind in ("uniform", "normal", "lognormal")

    def candidates(self) -> list:
        """Values checked against the schema at load time: end points, centre, the list."""
        if self.kind == "uniform":
            return list(self.args)
        if self.kind == "normal":
            return [self.args[0]]
        if self.kind == "lognormal":
            return [math.exp(self.args[0])]
        values = self.args if self.kind == "fixed" else self.args[0]
        unique: list = []
        for v in values:
            if v not in unique:
                unique.append(v)
        return unique

    def draw(self, rng: np.random.Generator, index: int) -> Any:
        """One value for sample `index` (fixed: no draw from `rng`)."""
        if self.kind == "uniform":
            return float(rng.uniform(*self.args))
        if self.kind == "normal":
            return float(rng.normal(*self.args))
        if self.kind == "lognormal":
            return float(rng.lognormal(*self.args))
        if self.kind == "fixed":
            return copy.deepcopy(self.args[index % len(self.args)])
        values, p = self.args
        return copy.deepcopy(values[int(rng.choice(len(values), p=np.asarray(p)))])

    def spec(self) -> dict:
        if self.kind == "choice":
            return {"choice": {"values": list(self.args[0]), "p": list(self.args[1])}}
        if self.kind in ("normal", "lognormal"):
            return {self.kind: {"mean": self.args[0], "sd": self.args[1]}}
        return {self.kind: list(self.args)}

