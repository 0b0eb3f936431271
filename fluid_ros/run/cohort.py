"""Virtual-patient cohorts: distributions → one scenario per patient (no ROS here).

A cohort file (``config/cohorts/*.yaml``) names a base scenario, fixed overrides, and
distributions for the virtual patient, an unknown bleed and the sensor seed::

    cohort:
      name: trauma
      base_scenario: paper
      overrides: {sensor.noise: uniform}
      patient:
        patient.K_per_min: {dist: lognormal, median: 0.05, sigma: 0.5, lo: 0.005, hi: 0.5,
                            provenance: ...}
      bleed:
        probability: 0.5
        onset_min: {dist: uniform, lo: 0, hi: 40, provenance: ...}
        rate_ml_min: {...}
        duration_min: {...}

Distributions: ``fixed`` (value), ``normal`` (mean, sd), ``lognormal`` (median, sigma of
log), ``uniform`` (lo, hi); ``lo``/``hi`` truncate (resampling, so the shape inside the
bounds is kept). Every distribution carries its provenance.

Patient *i* of a trial with seed *S* draws from ``SeedSequence(S, spawn_key=(i,))``: the
same patient on any machine, executor or number of jobs. The controllers keep the
nominal ``model.*`` of the base scenario: cohort files cannot set ``model.*``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from fluid_ros.errors import ParameterError
from fluid_ros.run import scenarios, schema

DISTS = {'fixed': ('value',), 'normal': ('mean', 'sd'), 'lognormal': ('median', 'sigma'),
         'uniform': ('lo', 'hi')}
BLEED_FIELDS = ('onset_min', 'rate_ml_min', 'duration_min')
# What a cohort may vary: the virtual patient, the session's start and the sensor — never
# the controllers' belief (model.*), their tuning, or the graph.
SAMPLED_GROUPS = ('patient', 'scenario', 'sensor', 'hemorrhage')


@dataclass(frozen=True)
class Dist:
    """One scalar distribution, optionally truncated to [lo, hi] by resampling."""

    kind: str
    args: tuple[float, ...]
    lo: float | None = None
    hi: float | None = None
    provenance: str = ''

    def sample(self, rng: np.random.Generator) -> float:
        """One draw (≤ 1000 resamples into [lo, hi], then a clear error)."""
        for _ in range(1000):
            if self.kind == 'fixed':
                x = self.args[0]
            elif self.kind == 'normal':
                x = rng.normal(self.args[0], self.args[1])
            elif self.kind == 'lognormal':
                x = self.args[0] * math.exp(rng.normal(0.0, self.args[1]))
            else:
                x = rng.uniform(self.args[0], self.args[1])
            if (self.lo is None or x >= self.lo) and (self.hi is None or x <= self.hi):
                return float(x)
        raise ParameterError(f'{self.kind}{self.args}: almost no mass in [{self.lo}, {self.hi}]')


@dataclass(frozen=True)
class Cohort:
    """A validated cohort specification."""

    name: str
    base: dict[str, Any]                      # the base scenario with overrides, validated
    patient: dict[str, Dist] = field(default_factory=dict)
    bleed_probability: float = 0.0
    bleed: dict[str, Dist] = field(default_factory=dict)
    source: str = ''

    def sample(self, seed: int, index: int) -> dict[str, Any]:
        """The scenario parameters of patient ``index`` of a trial with ``seed``."""
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))
        values = dict(self.base)
        for name in sorted(self.patient):           # sorted: order is part of the contract
            values[name] = self.patient[name].sample(rng)
        if self.bleed_probability > 0.0 and rng.uniform() < self.bleed_probability:
            onset, rate, dur = (self.bleed[f].sample(rng) for f in BLEED_FIELDS)
            values['hemorrhage.breakpoints_min'] = [onset, onset + dur]
            values['hemorrhage.rates_ml_min'] = [rate, 0.0]
        else:
            values['hemorrhage.breakpoints_min'], values['hemorrhage.rates_ml_min'] = [], []
        values['sensor.seed'] = int(rng.integers(0, 2**31 - 1))
        values['scenario.name'] = f'{self.name}#{index}'
        if 'patient.V_B0_ml' not in self.patient:    # V_B0 only normalises eq. 7
            values['patient.V_B0_ml'] = values['scenario.initial_bv_ml']
        try:
            return schema.validate(values)
        except ParameterError as exc:
            raise ParameterError(f'{self.source}: patient {index}: {exc}') from None


def _dist(where: str, spec: Any) -> Dist:
    if not isinstance(spec, Mapping):
        raise ParameterError(f'{where}: expected a mapping with dist and its arguments')
    kind = spec.get('dist')
    if kind not in DISTS:
        raise ParameterError(f'{where}.dist: {kind!r} is not one of {sorted(DISTS)}')
    allowed = set(DISTS[kind]) | {'dist', 'lo', 'hi', 'provenance'}
    extra = set(spec) - allowed
    if extra:
        raise ParameterError(f'{where}: unknown field(s) {sorted(extra)} for {kind}')
    if not str(spec.get('provenance', '')).strip():
        raise ParameterError(f'{where}.provenance: every distribution needs its source')
    args = []
    for a in DISTS[kind]:
        if a not in spec:
            raise ParameterError(f'{where}.{a}: missing ({kind} needs {DISTS[kind]})')
        args.append(_finite(f'{where}.{a}', spec[a]))
    lo = None if spec.get('lo') is None else _finite(f'{where}.lo', spec['lo'])
    hi = None if spec.get('hi') is None else _finite(f'{where}.hi', spec['hi'])
    if kind in ('normal', 'lognormal') and args[1] <= 0:
        raise ParameterError(f'{where}: the spread must be > 0, got {args[1]}')
    if kind == 'lognormal' and args[0] <= 0:
        raise ParameterError(f'{where}.median: must be > 0, got {args[0]}')
    if kind == 'uniform' and not args[0] < args[1]:
        raise ParameterError(f'{where}: uniform needs lo < hi, got {args}')
    if lo is not None and hi is not None and lo >= hi:
        raise ParameterError(f'{where}: truncation needs lo < hi, got [{lo}, {hi}]')
    return Dist(kind, tuple(args), lo, hi, str(spec['provenance']))


def _finite(where: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ParameterError(f'{where}: expected a finite number, got {v!r}')
    return float(v)


def parse(tree: Any, source: str = '<cohort>') -> Cohort:
    """Validate a loaded cohort file; every error names the field."""
    # Long (50 lines) on purpose: one pass over a cohort file, each key checked where it is read.
    if not isinstance(tree, Mapping) or set(tree) != {'cohort'} or \
            not isinstance(tree['cohort'], Mapping):
        raise ParameterError(f'{source}: expected one top-level mapping "cohort"')
    c = tree['cohort']
    known = {'name', 'description', 'base_scenario', 'overrides', 'patient', 'bleed'}
    if set(c) - known:
        raise ParameterError(f'{source}: cohort: unknown field(s) {sorted(set(c) - known)}')
    name = c.get('name')
    if not isinstance(name, str) or not name:
        raise ParameterError(f'{source}: cohort.name: a non-empty string is required')
    overrides = c.get('overrides') or {}
    if not isinstance(overrides, Mapping):
        raise ParameterError(f'{source}: cohort.overrides: expected a mapping')
    for k in list(overrides) + list(c.get('patient') or {}):
        if k.split('.')[0] not in SAMPLED_GROUPS:
            raise ParameterError(f'{source}: cohort: {k}: a cohort varies the patient, the '
                                 f'scenario and the sensor ({", ".join(SAMPLED_GROUPS)}), '
                                 "never the controllers' model or tuning")
    try:
        base = schema.validate({**scenarios.load(str(c.get('base_scenario', 'paper'))),
                                   **overrides})
    except ParameterError as exc:
        raise ParameterError(f'{source}: cohort.base_scenario/overrides: {exc}') from None
    patient = {}
    for k, spec in (c.get('patient') or {}).items():
        if k not in schema.SPEC_BY_NAME or schema.SPEC_BY_NAME[k].kind is not float:
            raise ParameterError(f'{source}: cohort.patient.{k}: not a numeric scenario '
                                 'parameter')
        patient[k] = _dist(f'{source}: cohort.patient.{k}', spec)
    bleed_spec = c.get('bleed') or {}
    prob = 0.0
    bleed = {}
    if bleed_spec:
        if not isinstance(bleed_spec, Mapping):
            raise ParameterError(f'{source}: cohort.bleed: expected a mapping')
        extra = set(bleed_spec) - {'probability', *BLEED_FIELDS}
        if extra:
            raise ParameterError(f'{source}: cohort.bleed: unknown field(s) {sorted(extra)}')
        prob = _finite(f'{source}: cohort.bleed.probability', bleed_spec.get('probability'))
        if not 0.0 <= prob <= 1.0:
            raise ParameterError(f'{source}: cohort.bleed.probability: must be in [0, 1]')
        for f in BLEED_FIELDS:
            if f not in bleed_spec:
                raise ParameterError(f'{source}: cohort.bleed.{f}: missing')
            bleed[f] = _dist(f'{source}: cohort.bleed.{f}', bleed_spec[f])
    cohort = Cohort(name, base, patient, prob, bleed, source)
    cohort.sample(0, 0)        # a cohort whose first patient is invalid fails here, not later
    return cohort


def load(name_or_path: str) -> Cohort:
    """A shipped cohort by name (config/cohorts/NAME.yaml) or a cohort file by path."""
    p = Path(name_or_path)
    if p.suffix not in ('.yaml', '.yml') and not p.exists():
        folder = scenarios.config_dir() / 'cohorts'
        p = folder / f'{name_or_path}.yaml'
        if not p.exists():
            shipped = sorted(f.stem for f in folder.glob('*.yaml'))
            raise ParameterError(f'unknown cohort {name_or_path!r}; shipped: {shipped}')
    text = scenarios.read_text_file(p, 'cohort file')
    try:
        tree = scenarios.strict_load(text)
    except yaml.YAMLError as exc:
        raise ParameterError(f'{p}: not valid YAML ({scenarios.one_line(exc)})') from None
    return parse(tree, str(p))
