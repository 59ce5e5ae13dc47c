"""The study file: which parameters of a base design vary, how they are sampled, at what
fidelity, and which metrics are kept; its variants as whole design files.

A parameter is a dotted path into the design file. Integer parts index lists: a length given
once for all legs (``geometry.d1``) is addressed per leg as ``geometry.d1.1`` (leg 2; the
others keep the value), a [min, max] range as ``limits.r.1`` (its max, for every leg) or
``limits.r.2.0`` (leg 3's min).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from wscli.config import parse_design, read_model
from wscli.errors import ConfigError, WscliError, cut
from wscli.study.metrics import METRICS, metric_names

SAMPLERS = ("grid", "random", "sobol", "lhs")


class Parameter(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    min: float
    max: float
    points: Annotated[int, Field(ge=1, le=1000)] = 3

    @model_validator(mode="after")
    def _ordered(self) -> Parameter:
        if not (math.isfinite(self.min) and math.isfinite(self.max)):
            raise ValueError("min and max must be finite numbers")
        if not self.min < self.max:
            raise ValueError(f"min must be less than max, got [{self.min}, {self.max}]")
        return self


class StudyFile(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$")]
    base: Annotated[str, Field(min_length=1)]
    sampler: Literal["grid", "random", "sobol", "lhs"] = "grid"
    seed: Annotated[int, Field(ge=0)] = 0
    samples: Annotated[int, Field(ge=1, le=1_000_000)] | None = None
    parameters: Annotated[dict[str, Parameter], Field(min_length=1, max_length=32)]
    fidelity: dict[str, Any] = {}
    metrics: Annotated[list[str], Field(min_length=1)] = ["volume"]
    pareto: Annotated[list[str], Field(min_length=2, max_length=2)] | None = None


@dataclass(frozen=True)
class Variant:
    """One design of the study: its index, parameter values, the whole design (plain data)
    and its hash."""

    index: int
    values: dict[str, float]
    design: dict
    hash: str


@dataclass(frozen=True)
class Study:
    name: str
    source: str
    base_path: str
    base: dict
    sampler: str
    seed: int
    samples: int | None
    parameters: dict[str, Parameter]
    fidelity: dict[str, Any]
    metrics: list[str]
    pareto: list[str] | None

    def variants(self) -> list[Variant]:
        """Every variant in sampling order."""
        names = list(self.parameters)
        lo = np.array([self.parameters[n].min for n in names])
        hi = np.array([self.parameters[n].max for n in names])
        if self.sampler == "grid":
            axes = [np.linspace(self.parameters[n].min, self.parameters[n].max,
                                self.parameters[n].points) for n in names]
            unit = None
            points = np.array(list(itertools.product(*axes)), float)
        else:
            unit = _unit_samples(self.sampler, len(names), self.samples, self.seed)
            points = lo + unit * (hi - lo)
        out = []
        for i, row in enumerate(points):
            values = {n: float(v) for n, v in zip(names, row, strict=True)}
            design = variant_design(self.base, values, self.fidelity)
            out.append(Variant(i, values, design, design_hash(design)))
        return out

    def as_dict(self) -> dict:
        return {"name": self.name, "source": self.source, "base": self.base_path,
                "sampler": self.sampler,
                "seed": self.seed, "samples": self.samples,
                "parameters": {k: v.model_dump() for k, v in self.parameters.items()},
                "fidelity": self.fidelity, "metrics": self.metrics, "pareto": self.pareto}


def _unit_samples(sampler: str, d: int, n: int, seed: int) -> np.ndarray:
    """n points in the unit cube [0, 1)^d (scipy.stats.qmc for sobol and lhs)."""
    if sampler == "random":
        return np.random.default_rng(seed).uniform(size=(n, d))
    import warnings

    from scipy.stats import qmc

    if sampler == "sobol":
        with warnings.catch_warnings():  # n not a power of 2: balance is lost, not validity
            warnings.simplefilter("ignore")
            return qmc.Sobol(d, scramble=True, seed=seed).random(n)
    return qmc.LatinHypercube(d, seed=seed).random(n)


def design_hash(design: dict) -> str:
    """A hash of the whole design (canonical JSON): equal designs, equal hashes."""
    text = json.dumps(design, sort_keys=True, separators=(",", ":"), default=float)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _set(data: dict, path: str, value: float) -> None:
    """Set a dotted path in a design's plain data (see the module docstring)."""
    parts = path.split(".")
    node = data
    keys = [p for p in parts if not p.lstrip("-").isdigit()]
    idx = [int(p) for p in parts if p.lstrip("-").isdigit()]
    if [p for p in parts if not p.lstrip("-").isdigit()] != parts[:len(keys)]:
        raise KeyError(path)
    for k in keys[:-1]:
        if not isinstance(node, dict) or k not in node or node[k] is None:
            raise KeyError(path)
        node = node[k]
    last = keys[-1]
    if not isinstance(node, dict) or last not in node:
        raise KeyError(path)
    current = node[last]
    if not idx:
        if isinstance(current, (dict, list)) or current is None:
            raise KeyError(path)
        node[last] = value
        return
    if isinstance(current, (int, float)) and len(idx) == 1 and 0 <= idx[0] < 3:
        legs = [current] * 3  # a value given once for all legs, now per leg
        legs[idx[0]] = value
        node[last] = legs
        return
    if isinstance(current, list) and len(current) == 2 and all(
            isinstance(v, (int, float)) for v in current):
        if len(idx) == 1 and idx[0] in (0, 1):  # [min, max] of every leg
            current[idx[0]] = value
            return
        if len(idx) == 2 and 0 <= idx[0] < 3 and idx[1] in (0, 1):  # one leg's min or max
            legs = [list(current) for _ in range(3)]
            legs[idx[0]][idx[1]] = value
            node[last] = legs
            return
    if isinstance(current, list) and len(current) == 3:
        item = current[idx[0]] if 0 <= idx[0] < 3 else None
        if isinstance(item, (int, float)) and len(idx) == 1:
            current[idx[0]] = value
            return
        if isinstance(item, list) and len(idx) == 2 and idx[1] in (0, 1):
            item[idx[1]] = value
            return
    raise KeyError(path)


def variant_design(base: dict, values: dict[str, float], fidelity: dict) -> dict:
    """The base design (plain data, defaults filled) with the parameters and fidelity set."""
    data = copy.deepcopy(base)
    for path, v in values.items():
        _set(data, path, v)
    for k, v in fidelity.items():
        data["sweep"][k] = v
    return data


def load_study(path: str | Path) -> Study:
    """Read and check a study file; every error names the field (exit 2)."""
    source = str(path)
    spec = read_model(StudyFile, path, "a study file")
    base_path = Path(spec.base)
    if not base_path.is_absolute():
        base_path = Path(path).parent / base_path
    try:
        from wscli.config import load_design

        base = load_design(base_path)
    except WscliError as exc:
        raise ConfigError(source, "base", f"does not load: {cut(str(exc), 200)}") from None
    data = base.model_dump(mode="json")
    if spec.sampler != "grid" and spec.samples is None:
        raise ConfigError(source, "samples", f"the {spec.sampler} sampler needs a count")
    for k in spec.fidelity:
        if k not in data["sweep"]:
            raise ConfigError(source, f"fidelity.{cut(k)}", "not a field of the design's sweep "
                                                         f"section ({', '.join(data['sweep'])})")
    for name, p in spec.parameters.items():
        try:
            _set(copy.deepcopy(data), name, p.min)
        except KeyError:
            raise ConfigError(source, f"parameters.{cut(name)}", "no such value in the design "
                                                               "file") from None
    known = metric_names(data)
    for i, m in enumerate(spec.metrics):
        if m not in known:
            raise ConfigError(source, f"metrics.{i}", f"unknown metric {cut(m)!r} (known: "
                                                      f"{', '.join(known)})")
    for i, m in enumerate(spec.pareto or []):
        if m.lstrip("-") not in spec.metrics:
            raise ConfigError(source, f"pareto.{i}", f"{cut(m)!r} is not one of the study's "
                                                     f"metrics")
    # Both ends of every range give a valid design: a range that leaves the valid designs
    # would fill the study with invalid rows.
    for corner in ("min", "max"):
        values = {n: getattr(p, corner) for n, p in spec.parameters.items()}
        try:
            parse_design(variant_design(data, values, spec.fidelity), source)
        except ConfigError as exc:
            raise ConfigError(source, "parameters", f"at every {corner}: {exc.message}") \
                from None
    return Study(spec.name, source, str(base_path), data, spec.sampler, spec.seed, spec.samples,
                 dict(spec.parameters), dict(spec.fidelity), list(spec.metrics),
                 None if spec.pareto is None else list(spec.pareto))


__all__ = ["SAMPLERS", "METRICS", "Study", "Variant", "load_study", "design_hash"]
