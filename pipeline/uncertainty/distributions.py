"""The distributions of a sweep as independent unit factors, and their values per run.

Every distribution is driven by factors uniform on [0, 1) (what SALib samples):

- a stated ``uniform``: ``nominal (1 + rel (2 u - 1))`` or ``low + (high - low) u``;
- a stated ``normal``: ``nominal + sd Phi^-1(u)``, truncated to ``[low, high]`` when given
  (``scipy.stats.truncnorm``);
- ``fit``: the thrust fit's (K_L, K_Q) ``mean + L z``, ``z = Phi^-1(u1, u2)``, ``L L^T`` its
  covariance (the fit document's ``covariance``): one group of two factors per fit
  *document*, so modules whose thrusters use one fit share one draw;
- ``identified``: the identification's multivariate normal over the parameters marked
  ``identified`` (one group).

A group is one input of the sensitivity analysis (SALib ``groups``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import ndtri
from scipy.stats import truncnorm

import model
from model.errors import ParameterError
from model.parameters import nominal_value, split_name
from pipeline.core.errors import ManifestError, PipelineError
from pipeline.core.settings_uncertainty import Shared, Stated, UncertaintyConfig

U_EPS = 1e-12  # factors are clipped to [U_EPS, 1 - U_EPS] before Phi^-1


@dataclass(frozen=True)
class RunContext:
    """What the distributions need of one motion run.

    Attributes:
        name: run name. scenario: its scenario (thrust fits applied).
        fits: ``MODULE.THRUSTER`` -> thrust run whose fit it uses.
    """

    name: str
    scenario: model.Scenario
    fits: Mapping[str, str]


@dataclass(frozen=True)
class Group:
    """One input of the analysis: its factor columns and how they become values.

    Attributes:
        label: shown in the report. kind: ``uniform``, ``normal``, ``fit``, ``identified``.
        columns: indices of its factors in a design row.
        names: ``VEHICLE.PATH`` set (stated / identified), or the thrusters
            (``VEHICLE.thrusters.T``) that a fit drives.
        mean, chol: the multivariate normal (fit, identified); for stated: nominal in mean.
        spec: the stated distribution (None otherwise). document: the fit's thrust run.
    """

    label: str
    kind: str
    columns: tuple[int, ...]
    names: tuple[str, ...]
    mean: np.ndarray
    chol: np.ndarray | None = None
    spec: Stated | None = None
    document: str | None = None


@dataclass(frozen=True)
class Design:
    """All groups of a sweep; ``factors``: the factor names (design columns)."""

    groups: tuple[Group, ...]
    factors: tuple[str, ...]

    def problem(self) -> dict[str, Any]:
        """The SALib problem over the unit factors (with groups when any has two)."""
        d = len(self.factors)
        groups = [""] * d
        for g in self.groups:
            for c in g.columns:
                groups[c] = g.label
        prob: dict[str, Any] = {"num_vars": d, "names": list(self.factors),
                                "bounds": [[0.0, 1.0]] * d}
        if len(self.groups) != d:
            prob["groups"] = groups
        return prob

    @property
    def labels(self) -> list[str]:
        return [g.label for g in self.groups]


def _key(name: str) -> str:
    return f'uncertainty.parameters."{name}"'


def _nominal(name: str, runs: Sequence[RunContext], manifest: Any) -> float:
    """The nominal value of ``VEHICLE.PATH`` in the first run's scenario that has it."""
    vehicle, path = split_name(name)
    last: ParameterError | None = None
    for r in runs:
        for params in r.scenario.modules.values():
            if params.name == vehicle:
                try:
                    return nominal_value(params, path)
                except ParameterError as err:
                    last = err
    if last is not None:
        raise ManifestError(manifest, f"{_key(name)}: unknown parameter: {last.message}")
    vehicles = sorted({p.name for r in runs for p in r.scenario.modules.values()})
    raise ManifestError(manifest, f"{_key(name)}: unknown parameter: no module of vehicle "
                        f"{vehicle!r} in the swept runs (vehicles: {', '.join(vehicles)})")


def _chol(cov: np.ndarray, where: str, manifest: Any) -> np.ndarray:
    cov = 0.5 * (cov + cov.T)
    w, v = np.linalg.eigh(cov)
    if not np.all(np.isfinite(w)) or w.min() < -1e-12 * max(w.max(), 1e-300):
        raise ManifestError(manifest, f"{where}: the covariance is not positive semi-definite")
    factor: np.ndarray = v * np.sqrt(np.clip(w, 0.0, None))  # L L^T = cov (semi-definite)
    return factor


def fit_documents(name: str, runs: Sequence[RunContext]) -> dict[str, list[tuple[str, str]]]:
    """Thrust run -> [(run, MODULE.THRUSTER)] driven by ``VEHICLE.thrusters.T`` = "fit"."""
    vehicle, path = split_name(name)
    thruster = path.split(".", 1)[1]
    out: dict[str, list[tuple[str, str]]] = {}
    for r in runs:
        for module, params in r.scenario.modules.items():
            key = f"{module}.{thruster}"
            if params.name == vehicle and key in r.fits:
                out.setdefault(r.fits[key], []).append((r.name, key))
    return out


def _fit_mean_cov(doc: Mapping[str, Any], where: str, manifest: Any
                  ) -> tuple[np.ndarray, np.ndarray]:
    try:
        mean = np.array([float(doc["K_L"]), float(doc["K_Q"])])
        cov_doc = doc["covariance"]
        names = list(cov_doc["params"])
        full = np.array(cov_doc["matrix"], dtype=float)
        idx = [names.index("K_L"), names.index("K_Q")]
    except (KeyError, TypeError, ValueError) as err:
        raise ManifestError(manifest, f"{where}: the thrust-fit document has no K_L, K_Q "
                            f"covariance ({err}); rebuild the fit") from None
    return mean, full[np.ix_(idx, idx)]


def build_design(config: UncertaintyConfig, runs: Sequence[RunContext],
                 fit_docs: Mapping[str, Mapping[str, Any]],
                 identification: Mapping[str, Any] | None, manifest: Any,
                 identification_path: Any = None) -> Design:
    """The groups and factors of ``config`` over the swept runs.

    Args:
        fit_docs: thrust run -> its thrust-fit document.
        identification: ``identify/identification.json`` (None: it does not exist).

    Raises:
        ManifestError: an unknown parameter, "fit" on a thruster without a fit,
            "identified" without an identification or for a parameter it did not identify.
    """
    groups: list[Group] = []
    factors: list[str] = []

    def add(label: str, kind: str, n: int, names: tuple[str, ...], mean: np.ndarray,
            **kw: Any) -> None:
        cols = tuple(range(len(factors), len(factors) + n))
        factors.extend([label] if n == 1 else [f"{label}[{k}]" for k in range(n)])
        groups.append(Group(label, kind, cols, names, mean, **kw))

    identified = [p.name for p in config.parameters
                  if isinstance(p, Shared) and p.source == "identified"]
    seen_docs: dict[str, int] = {}
    for p in config.parameters:
        if isinstance(p, Stated):
            nominal = _nominal(p.name, runs, manifest)
            add(p.name, p.dist, 1, (p.name,), np.array([nominal]), spec=p)
        elif p.source == "fit":
            docs = fit_documents(p.name, runs)
            if not docs:
                raise ManifestError(manifest, f"{_key(p.name)}: \"fit\" on a thruster without "
                                    "a thrust fit: no swept run names a fit for it "
                                    "(runs.NAME.thrust_fits)")
            for doc_name in sorted(docs):
                if doc_name in seen_docs:
                    g = groups[seen_docs[doc_name]]
                    groups[seen_docs[doc_name]] = Group(
                        g.label, g.kind, g.columns, (*g.names, p.name), g.mean, g.chol,
                        document=g.document)
                    continue
                if doc_name not in fit_docs:
                    raise ManifestError(manifest, f"{_key(p.name)}: the fit of {doc_name!r} "
                                        "is not built yet; run make first")
                mean, cov = _fit_mean_cov(fit_docs[doc_name], _key(p.name), manifest)
                seen_docs[doc_name] = len(groups)
                add(f"fit {doc_name}", "fit", 2, (p.name,), mean,
                    chol=_chol(cov, _key(p.name), manifest), document=doc_name)
    if identified:
        where = _key(identified[0])
        if identification is None:
            raise ManifestError(manifest, f"{where}: \"identified\" needs the identification, "
                                f"but {identification_path} does not exist; run reconflab "
                                "identify first")
        try:
            names = list(identification["names"])
            est = {q["name"]: float(q["estimate"]) for q in identification["parameters"]} \
                if all("name" in q for q in identification["parameters"]) else dict(
                    zip(names, (float(q["estimate"]) for q in identification["parameters"]),
                        strict=True))
            cov = np.array(identification["covariance"], dtype=float)
        except (KeyError, TypeError, ValueError) as err:
            raise PipelineError(identification_path, f"not an identification document "
                                f"(names, parameters[].estimate, covariance): {err}") from None
        for n in identified:
            if n not in names:
                raise ManifestError(manifest, f"{_key(n)}: \"identified\", but the "
                                    f"identification did not identify it (it has "
                                    f"{', '.join(names)})")
            _nominal(n, runs, manifest)
        idx = [names.index(n) for n in identified]
        mean = np.array([est[n] for n in identified])
        add("identified", "identified", len(idx), tuple(identified), mean,
            chol=_chol(cov[np.ix_(idx, idx)], where, manifest))
    return Design(tuple(groups), tuple(factors))


def _stated_value(g: Group, u: float) -> float:
    p, nominal = g.spec, float(g.mean[0])
    assert p is not None
    if p.dist == "uniform":
        if p.rel is not None:
            return nominal * (1.0 + p.rel * (2.0 * u - 1.0))
        assert p.low is not None and p.high is not None  # parse_parameter's uniform forms
        return p.low + (p.high - p.low) * u
    assert p.sd is not None  # a normal has its sd (parse_parameter)
    if p.low is None or p.high is None:
        return nominal + p.sd * float(ndtri(u))
    a, b = (p.low - nominal) / p.sd, (p.high - nominal) / p.sd
    return float(truncnorm.ppf(u, a, b, loc=nominal, scale=p.sd))


def group_values(design: Design, row: np.ndarray) -> dict[str, np.ndarray]:
    """Group label -> the values it draws for one design row (unit factors)."""
    u = np.clip(np.asarray(row, dtype=float), U_EPS, 1.0 - U_EPS)
    out = {}
    for g in design.groups:
        cols = list(g.columns)
        if g.spec is not None:
            out[g.label] = np.array([_stated_value(g, float(u[cols[0]]))])
        else:
            assert g.chol is not None
            out[g.label] = g.mean + g.chol @ ndtri(u[cols])
    return out


def run_values(design: Design, run: RunContext, row: np.ndarray
               ) -> tuple[dict[str, float], dict[str, dict[str, float]]]:
    """(vehicle values, module values) of one design row for one run (scenario_with)."""
    drawn = group_values(design, row)
    vehicles = {p.name for p in run.scenario.modules.values()}
    vehicle_values: dict[str, float] = {}
    module_values: dict[str, dict[str, float]] = {}
    for g in design.groups:
        v = drawn[g.label]
        if g.kind == "fit":
            for name in g.names:
                vehicle, path = split_name(name)
                thruster = path.split(".", 1)[1]
                for module, params in run.scenario.modules.items():
                    key = f"{module}.{thruster}"
                    if params.name == vehicle and run.fits.get(key) == g.document:
                        module_values.setdefault(module, {}).update(
                            {f"thrusters.{thruster}.K_L": float(v[0]),
                             f"thrusters.{thruster}.K_Q": float(v[1])})
        else:
            for name, value in zip(g.names, v, strict=True):
                if split_name(name)[0] in vehicles:
                    vehicle_values[name] = float(value)
    return vehicle_values, module_values
