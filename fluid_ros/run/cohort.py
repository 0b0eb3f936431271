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

A mixed cohort names its families, each with a weight and its own distributions
(``families: {hahn-volume-kinetics: {weight: 1, patient: {...}}, ...}``, or ``from: COHORT``
for that cohort's ``patient.*`` distributions; the family is drawn first). A bleed may
instead be one of several published protocols (``bleed.profiles: [{scenario: NAME, weight}]``
or ``[{name, weight, breakpoints_min, rates_ml_min, provenance}]``), with an optional
``onset_min`` shift, its rates scaled by V_B(0) / ``bleed.reference_bv_ml``.

Distributions: ``fixed`` (value), ``normal`` (mean, sd), ``lognormal`` (median, sigma of
log), ``uniform`` (lo, hi); ``lo``/``hi`` truncate (resampling, so the shape inside the
bounds is kept). Every distribution carries its provenance.

Patient *i* of a trial with seed *S* draws from ``SeedSequence(S, spawn_key=(i,))``: the
same patient on any machine, executor or number of jobs. The controllers keep the
nominal ``model.*`` of the base scenario: cohort files cannot set ``model.*``.
"""
# Over 300 lines: cohort files, their validation and patient sampling share one schema.

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from fluid_ros.errors import ParameterError
from fluid_ros.patient import registry
from fluid_ros.patient.physiology import HemorrhageProfile
from fluid_ros.run import scenarios, schema

DISTS = {'fixed': ('value',), 'normal': ('mean', 'sd'), 'lognormal': ('median', 'sigma'),
         'uniform': ('lo', 'hi')}
BLEED_FIELDS = ('onset_min', 'rate_ml_min', 'duration_min')
# What a cohort may vary: the virtual patient, the session's start and the sensor — never
# the controllers' belief (model.*), their tuning, or the graph.
SAMPLED_GROUPS = ('patient', 'scenario', 'sensor', 'hemorrhage', 'infusion')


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
    families: tuple[Family, ...] = ()
    profiles: tuple[BleedProfile, ...] = ()
    reference_bv_ml: float | None = None

    def sample(self, seed: int, index: int) -> dict[str, Any]:
        """The scenario parameters of patient ``index`` of a trial with ``seed``.

        A draw that is no patient (:func:`unphysiological`) is drawn again, from its own
        stream (``spawn_key`` (index, attempt)), in the family the first draw picked (the
        cohort's family weights hold); the first draw's stream is (index,), so a cohort
        whose every draw is physiological draws what it always did.
        """
        why, family = '', None
        for attempt in range(SCREEN_ATTEMPTS):
            key = (index,) if attempt == 0 else (index, attempt)
            values = self._draw(np.random.default_rng(
                np.random.SeedSequence(seed, spawn_key=key)), index, family)
            family = values['patient.model']
            why = unphysiological(values)
            if not why:
                return values
        raise ParameterError(f'{self.source}: patient {index}: no physiological draw in '
                             f'{SCREEN_ATTEMPTS} (the last: {why})')

    def _draw(self, rng: np.random.Generator, index: int,
              family: str | None = None) -> dict[str, Any]:
        """One draw of patient ``index``'s parameters from ``rng``, validated.

        ``family``: of a mixed cohort, this family (its pick still drawn, then ignored).
        """
        values = dict(self.base)
        if self.families:                            # the family first, then its own spread
            fam = self.families[_pick(rng, [f.weight for f in self.families])]
            if family is not None:
                fam = next(f for f in self.families if f.name == family)
            values['patient.model'] = fam.name
            for name in sorted(fam.patient):
                values[name] = fam.patient[name].sample(rng)
        for name in sorted(self.patient):           # sorted: order is part of the contract
            values[name] = self.patient[name].sample(rng)
        bleeds = self.bleed_probability > 0.0 and rng.uniform() < self.bleed_probability
        if bleeds and self.profiles:
            self._sample_profile(rng, values)
        elif bleeds:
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

    def _sample_profile(self, rng: np.random.Generator, values: dict[str, Any]) -> None:
        """A published bleed: one profile by weight, shifted by the onset draw.

        Its rates are scaled by V_B(0) / ``reference_bv_ml`` (the same fraction of blood
        volume as in the protocol).
        """
        prof = self.profiles[_pick(rng, [p.weight for p in self.profiles])]
        shift = self.bleed['onset_min'].sample(rng) if 'onset_min' in self.bleed else 0.0
        scale = (values['scenario.initial_bv_ml'] / self.reference_bv_ml
                 if self.reference_bv_ml else 1.0)
        values['hemorrhage.breakpoints_min'] = [t + shift for t in prof.breakpoints_min]
        values['hemorrhage.rates_ml_min'] = [r * scale for r in prof.rates_ml_min]

    def sampled_names(self) -> list[str]:
        """Every parameter a patient of this cohort may draw (sorted)."""
        names = set(self.patient)
        for fam in self.families:
            names |= set(fam.patient)
        if self.families:
            names.add('patient.model')
        return sorted(names)


@dataclass(frozen=True)
class Family:
    """One family of a mixed cohort: its name, its weight, its own distributions."""

    name: str
    weight: float
    patient: dict[str, Dist] = field(default_factory=dict)


@dataclass(frozen=True)
class BleedProfile:
    """A published hemorrhage protocol: piecewise-constant rates [mL/min] from t [min]."""

    name: str
    weight: float
    breakpoints_min: tuple[float, ...]
    rates_ml_min: tuple[float, ...]
    provenance: str


SCREEN_ATTEMPTS = 100      # draws of one patient before the cohort is called unusable


def unphysiological(p: Mapping[str, Any]) -> str:
    """Why the patient of ``p`` is no patient; '' if it is one.

    FDA's check of a virtual patient (Cohort_Generation.m: a "physiological simulation"
    stays within the family's limits, e.g. fda_cvs.LIMITS), here over the session under
    two constant infusions: none, and the session's own resuscitation (its deficit
    V* − V_B(0) plus its bleed, spread evenly over the session, at most u_max; assumed: the
    FDA screened under its one recorded protocol). Families without limits pass at once.

    Parameters
    ----------
    p : Mapping[str, Any]
        Validated scenario parameters of one patient.

    Returns
    -------
    str
        The family's limits that were crossed and when (t [min], and the two rates
        [mL/min] if during the session); '' if none is crossed.
    """
    from fluid_ros.patient.family import PatientFamily
    from fluid_ros.run import factory
    body = factory.patient(p)
    if type(body.family).unphysiological is PatientFamily.unphysiological:
        return ''
    h = p['scenario.control_period_min']
    n = round(p['scenario.duration_min'] / h)
    lost_ml = h * sum(body.bleed.rate_ml_min(k * h) for k in range(n))
    rate = min(p['pump.u_max_ml_min'], max(0.0, (p['scenario.target_bv_ml']
               - p['scenario.initial_bv_ml'] + lost_ml) / (n * h)))
    body.x = np.stack([body.x, body.x])
    rates = np.array([0.0, rate])
    for _ in range(n):
        bad = body.family.unphysiological(body.x)
        if bad:
            return (f"{', '.join(bad)} at t = {body.t_min:g} min (infusing 0 and "
                    f'{rate:.4g} mL/min)')
        body.advance(rates, h)
    bad = body.family.unphysiological(body.x)
    return f"{', '.join(bad)} at t = {body.t_min:g} min" if bad else ''


def _pick(rng: np.random.Generator, weights: list[float]) -> int:
    """An index drawn with probability ∝ weight (one uniform draw)."""
    cum = np.cumsum(weights) / float(np.sum(weights))
    return int(min(np.searchsorted(cum, rng.uniform(), side='right'), len(weights) - 1))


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


def parse(tree: Any, source: str = '<cohort>',
          extra: Mapping[str, Any] | None = None) -> Cohort:
    """Validate a loaded cohort file; every error names the field.

    Parameters
    ----------
    tree : Any
        The loaded YAML of a cohort file: one mapping ``cohort``.
    source : str, optional
        Where the tree came from, for the error messages; default ``'<cohort>'``.
    extra : Mapping[str, Any] or None, optional
        Parameter values set on top of the cohort's base (``fluid-ros trial --set``: a
        design sweep may set any parameter the cohort does not draw); None (the default):
        none.

    Returns
    -------
    Cohort
        The validated cohort; its first patient has been drawn once as a check.

    Raises
    ------
    ParameterError
        If the tree is not one mapping ``cohort``, a field is unknown, missing or invalid
        (name, overrides, distributions, families, bleed), an override or a distribution
        is outside ``SAMPLED_GROUPS``, the base scenario with the overrides and ``extra`` does
        not validate, ``extra`` sets a parameter the cohort draws, or its first patient
        cannot be drawn.
    """
    # Long (34 lines) on purpose: one pass over a cohort file, each key checked where it is read.
    if not isinstance(tree, Mapping) or set(tree) != {'cohort'} or \
            not isinstance(tree['cohort'], Mapping):
        raise ParameterError(f'{source}: expected one top-level mapping "cohort"')
    c = tree['cohort']
    known = {'name', 'description', 'base_scenario', 'overrides', 'patient', 'bleed',
             'families'}
    if set(c) - known:
        raise ParameterError(f'{source}: cohort: unknown field(s) {sorted(set(c) - known)}')
    name = c.get('name')
    if not isinstance(name, str) or not name:
        raise ParameterError(f'{source}: cohort.name: a non-empty string is required')
    overrides = c.get('overrides') or {}
    if not isinstance(overrides, Mapping):
        raise ParameterError(f'{source}: cohort.overrides: expected a mapping')
    for k in overrides:
        _check_group(f'{source}: cohort: {k}', k)
    try:
        base = schema.validate({**scenarios.load(str(c.get('base_scenario', 'paper'))),
                                **overrides, **(extra or {})})
    except ParameterError as exc:
        raise ParameterError(f'{source}: cohort.base_scenario/overrides: {exc}') from None
    patient = _dists(f'{source}: cohort.patient', c.get('patient'))
    families = _families(source, c.get('families'))
    prob, bleed, profiles, ref = _bleed(source, c.get('bleed'))
    cohort = Cohort(name, base, patient, prob, bleed, source, families, profiles, ref)
    drawn = set(cohort.sampled_names()) | ({'hemorrhage.breakpoints_min',
                                            'hemorrhage.rates_ml_min'} if prob else set())
    if set(extra or {}) & drawn:
        raise ParameterError(f'--set: {sorted(set(extra or {}) & drawn)}: the cohort draws '
                             'these per patient')
    cohort.sample(0, 0)        # a cohort whose first patient is invalid fails here, not later
    return cohort


def _dists(where: str, spec: Any) -> dict[str, Dist]:
    """``{numeric parameter: distribution}`` of a ``patient`` mapping."""
    if spec is not None and not isinstance(spec, Mapping):
        raise ParameterError(f'{where}: expected a mapping of parameter: distribution')
    out = {}
    for k, d in (spec or {}).items():
        if k not in schema.SPEC_BY_NAME or schema.SPEC_BY_NAME[k].kind is not float:
            raise ParameterError(f'{where}.{k}: not a numeric scenario parameter')
        _check_group(f'{where}.{k}', k)
        out[k] = _dist(f'{where}.{k}', d)
    return out


def _check_group(where: str, name: str) -> None:
    """A cohort may set or draw ``name`` only if it is of ``SAMPLED_GROUPS``."""
    if name.split('.')[0] not in SAMPLED_GROUPS:
        raise ParameterError(f'{where}: a cohort varies the patient, the scenario and the '
                             f'sensor ({", ".join(SAMPLED_GROUPS)}), never the controllers\' '
                             'model or tuning')


def _families(source: str, spec: Any) -> tuple[Family, ...]:
    """``families: {name: {weight, patient}}``: a mixed cohort (empty: none)."""
    if not spec:
        return ()
    if not isinstance(spec, Mapping):
        raise ParameterError(f'{source}: cohort.families: expected a mapping of family: spec')
    out = []
    for fam, body in spec.items():
        where = f'{source}: cohort.families.{fam}'
        if fam not in registry.FAMILIES:
            raise ParameterError(f'{where}: not a family ({sorted(registry.FAMILIES)})')
        if not isinstance(body, Mapping) or set(body) - {'weight', 'patient', 'from'}:
            raise ParameterError(f'{where}: expected weight and patient (or from: COHORT)')
        weight = _finite(f'{where}.weight', body.get('weight', 1.0))
        if weight <= 0:
            raise ParameterError(f'{where}.weight: must be > 0')
        dists = _dists(f'{where}.patient', body.get('patient'))
        if body.get('from'):          # that cohort's patient.* distributions (one source)
            other = load(str(body['from']))
            if other.base['patient.model'] != fam:
                raise ParameterError(f'{where}.from: {body["from"]} is a cohort of '
                                     f'{other.base["patient.model"]}, not {fam}')
            dists = {**{k: d for k, d in other.patient.items() if k.startswith('patient.')},
                     **dists}
        out.append(Family(str(fam), weight, dists))
    return tuple(out)


def _bleed(source: str, spec: Any) -> tuple[float, dict[str, Dist], tuple[BleedProfile, ...],
                                             float | None]:
    """(probability, distributions, published profiles, their reference V_B [mL])."""
    if not spec:
        return 0.0, {}, (), None
    if not isinstance(spec, Mapping):
        raise ParameterError(f'{source}: cohort.bleed: expected a mapping')
    extra = set(spec) - {'probability', 'profiles', 'reference_bv_ml', *BLEED_FIELDS}
    if extra:
        raise ParameterError(f'{source}: cohort.bleed: unknown field(s) {sorted(extra)}')
    prob = _finite(f'{source}: cohort.bleed.probability', spec.get('probability'))
    if not 0.0 <= prob <= 1.0:
        raise ParameterError(f'{source}: cohort.bleed.probability: must be in [0, 1]')
    profiles = tuple(_profile(f'{source}: cohort.bleed.profiles[{i}]', p)
                     for i, p in enumerate(spec.get('profiles') or ()))
    needed = () if profiles else BLEED_FIELDS
    bleed = {}
    for f in BLEED_FIELDS:
        if f in spec:
            bleed[f] = _dist(f'{source}: cohort.bleed.{f}', spec[f])
        elif f in needed:
            raise ParameterError(f'{source}: cohort.bleed.{f}: missing')
    if profiles and set(bleed) - {'onset_min'}:
        raise ParameterError(f'{source}: cohort.bleed: with profiles only onset_min (a shift) '
                             'is drawn')
    ref = spec.get('reference_bv_ml')
    ref = None if ref is None else _finite(f'{source}: cohort.bleed.reference_bv_ml', ref)
    return prob, bleed, profiles, ref


def _profile(where: str, spec: Any) -> BleedProfile:
    """A published bleed of ``bleed.profiles``.

    ``{scenario: NAME, weight}`` (that scenario file's bleed, whose header holds its source)
    or ``{name, weight, breakpoints_min, rates_ml_min, provenance}``.
    """
    keys = {'name', 'weight', 'breakpoints_min', 'rates_ml_min', 'provenance', 'scenario'}
    if not isinstance(spec, Mapping) or set(spec) - keys:
        raise ParameterError(f'{where}: expected scenario and weight, or name, weight, '
                             'breakpoints_min, rates_ml_min and provenance')
    weight = _finite(f'{where}.weight', spec.get('weight', 1.0))
    if weight <= 0:
        raise ParameterError(f'{where}.weight: must be > 0')
    if spec.get('scenario'):
        try:
            p = scenarios.load(str(spec['scenario']))
        except ParameterError as exc:
            raise ParameterError(f'{where}.scenario: {exc}') from None
        return BleedProfile(str(spec['scenario']), weight,
                            tuple(p['hemorrhage.breakpoints_min']),
                            tuple(p['hemorrhage.rates_ml_min']),
                            f'config/{spec["scenario"]}.yaml (its header)')
    if not spec.get('name') or not str(spec.get('provenance', '')).strip():
        raise ParameterError(f'{where}: a profile needs a name and its provenance')
    bp = tuple(_finite(f'{where}.breakpoints_min', v) for v in spec.get('breakpoints_min', ()))
    rates = tuple(_finite(f'{where}.rates_ml_min', v) for v in spec.get('rates_ml_min', ()))
    HemorrhageProfile(bp, rates)                  # the same checks as a scenario's bleed
    return BleedProfile(str(spec['name']), weight, bp, rates, str(spec['provenance']))


def load(name_or_path: str, extra: Mapping[str, Any] | None = None) -> Cohort:
    """A shipped cohort by name (config/cohorts/NAME.yaml) or a cohort file by path.

    Parameters
    ----------
    name_or_path : str
        A path (taken as one if it ends in ``.yaml`` or ``.yml`` or exists), else the name of
        a cohort shipped in ``config/cohorts``.
    extra : Mapping[str, Any] or None, optional
        Parameters set on the cohort's base (:func:`parse`); None (the default): none.

    Returns
    -------
    Cohort
        The validated cohort (:func:`parse`).

    Raises
    ------
    ParameterError
        If no shipped cohort has that name, the file cannot be read
        (``scenarios.read_text_file``) or is not valid YAML, or as :func:`parse`.
    """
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
    return parse(tree, str(p), extra)
