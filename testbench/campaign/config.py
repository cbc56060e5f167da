"""Campaign configuration: a TOML file (or the built-in paper campaign), validated.

Schema (all keys; the built-in ``default.toml`` next to this file is the paper's campaign)::

    [campaign]
    name = "paper"                 # part of the run directory's name
    description = "..."
    identification = "dyno_ident"  # scenario of kind "identification" (manoeuvre 1)
    manoeuvres = ["dyno_valid", "jturn", "sine_steer"]   # validation scenarios
    cases = ["clean", "noise", "interference"]
    methods = ["cffsir", "csir", "aff", "rls", "riv", "pio_model", "pi_classic", "kalman"]
    seed = 2025                    # campaign seed, combined with each scenario's seed
    scenario_dirs = []             # extra scenario folders/files, relative to the config file
    optional = []                  # methods whose failure in a cell does not fail the run
    solver = "cs"                  # plant integrator (testbench.plant.SOLVERS)
    compare = [["aff", "csir"]]    # paired comparisons the report adds to CFF-SIR / C-SIR
    variants = ["nominal", "deviated"]   # plant variants (docs/runs.md, "Plant variants")
    repeats = 5                    # every cell this many times, seeds derived from the campaign's
    traces = "first"               # traces.parquet kept for: "all" cells, repeat 0 ("first"), "none"
    trace_precision = "float64"    # lossless; "float32": the estimates stored rounded

    [quick]                        # what --quick changes besides the scenarios' [quick] tables
    repeats = 2                    # at most this many repeats

    [variants.deviated]            # FMU parameter -> factor on its nominal value
    rWheel = 0.97 ...

    [disturbance]
    level = 0.05                   # 5 %
    [disturbance.interference]     # testbench.sim.disturbances.InterferenceParams
    spike_rate = 10.0 ...

    [tuning]                       # the fair-evaluation procedure (docs/runs.md)
    budget = 48                    # evaluations of the tuner per method (the same for all)
    metric = "rmse"                # score on the held-out identification run
    [tuning.space.<method>]        # knob = { low = ..., high = ..., scale = "log" }: the ranges
                                   # searched (testbench.campaign.search_space; without the
                                   # table, the method's default space)
    [tuning.fixed.<method>]        # hyperparameters held fixed (not tuned)

    [[criteria]]                   # acceptance criteria, evaluated by testbench.report

    [plants.<name>]                # fmu = "...", signals = "..." instead of a built-in plant
    [estimator_fmus.<id>]          # fmu = "...": an estimator FMU as a further method
                                   # (testbench.estimator_fmu.external, docs/fmu-exchange.md)
    [estimators.<id>]              # class = "module:attribute": a Python plug-in as a further
                                   # method (testbench.campaign.plugins, docs/runs.md)

A user's file is a layer over the built-in default (:func:`merge_over_default`): what it gives
replaces the default's, what it omits is taken from the default, so a campaign file needs only
the keys it changes. Every problem is reported at once with the file, the key and the valid keys
or values.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from estimators.registry import METHODS

from ..estimator_fmu.external import read_estimator_fmus
from ..rundir import TRACES_DEFAULT
from ..scenarios import Scenario, ScenarioError, available_scenarios, load_scenario
from ..schema import check, did_you_mean, existing_file
from ..sim.disturbances import DisturbanceCase, DisturbanceError, InterferenceParams
from ..tomlfile import read_toml
from .config_tables import VARIANTS, CampaignTable, ConfigFile, DisturbanceTable, PlantTable, TuningTable
from .plugins import plugin_search_space, read_plugins
from .search_space import SpaceError, check_space, default_space, hyperparameters

__all__ = ["ConfigError", "CampaignConfig", "DEFAULT_CONFIG", "VARIANTS", "load_config", "merge_over_default"]

#: the built-in campaign (the paper's evaluation)
DEFAULT_CONFIG = Path(__file__).resolve().parent / "default.toml"


class ConfigError(ValueError):
    """A campaign configuration is invalid."""


@dataclass(frozen=True)
class CampaignConfig:
    """A validated campaign configuration.

    Attributes
    ----------
    name, description : str
    identification : Scenario
        The identification scenario (already shortened when ``quick``).
    manoeuvres : tuple of Scenario
        The validation scenarios.
    cases : tuple of DisturbanceCase
    methods : tuple of str
        The built-in methods, then the plug-ins' ids (``[estimators.<id>]``).
    seed : int
    solver : str
    tuning_budget : int
        Evaluations of the tuner per method.
    tuning_metric : str
    spaces : dict method -> dict knob -> {"low", "high", "scale", "integer"}
        The search space of every method (``[tuning.space.<method>]`` or its default).
    fixed : dict method -> dict hyperparameter -> value
    quick : bool
    plants : dict plant -> {"fmu": str, "signals": str or None}
        FMUs replacing the built-in ones (``[plants.<name>]``: ``fmu``, ``signals``).
    estimator_fmus : dict id -> testbench.estimator_fmu.external.EstimatorFmuSpec
        Estimator FMUs run as further methods of the validation cells (``[estimator_fmus.<id>]``,
        ``docs/fmu-exchange.md``).
    plugins : dict id -> testbench.campaign.plugins.PluginSpec
        Python estimator plug-ins (``[estimators.<id>]``), methods of every cell like the
        built-in ones; their ``options`` are their one tuning point (``fixed``).
    variants : tuple of str
        Plant variants of the campaign, from :data:`VARIANTS` (``[campaign] variants``).
    variant_factors : dict variant -> dict FMU parameter -> factor
        What each variant changes on the plants: the parameter's nominal value times the
        factor (``[variants.<name>]``; empty for ``nominal``).
    repeats : int
        Every cell runs this many times (repeat 0 .. repeats - 1), each with its own seeds
        (``[campaign] repeats``; with ``quick``, ``[quick] repeats``).
    traces : str
        Which cells keep their ``traces.parquet``: ``"all"``, ``"first"`` (repeat 0, the
        default) or ``"none"`` (``[campaign] traces``, :data:`testbench.rundir.TRACES`).
    trace_precision : str
        ``"float64"`` (lossless, the default) or ``"float32"`` (the estimate columns stored
        rounded; ``[campaign] trace_precision``, :data:`testbench.rundir.TRACE_PRECISIONS`).
    raw : dict
        The configuration as parsed (written to the run directory as ``config.toml``).
    source : Path or None
    """

    name: str
    description: str
    identification: Scenario
    manoeuvres: tuple[Scenario, ...]
    cases: tuple[DisturbanceCase, ...]
    methods: tuple[str, ...]
    seed: int
    solver: str
    tuning_budget: int
    tuning_metric: str
    spaces: dict[str, dict[str, dict[str, Any]]]
    fixed: dict[str, dict[str, Any]]
    quick: bool
    plants: dict[str, dict[str, Any]]
    raw: dict[str, Any] = field(repr=False)
    variants: tuple[str, ...] = ("nominal",)
    variant_factors: dict[str, dict[str, float]] = field(default_factory=dict)
    repeats: int = 1
    source: Path | None = None
    estimator_fmus: dict[str, Any] = field(default_factory=dict)
    #: tracking scenarios (``[campaign] tracking``), run on the nominal plant after the
    #: identification cell of their case and repeat
    tracking: tuple[Scenario, ...] = ()
    plugins: dict[str, Any] = field(default_factory=dict)
    traces: str = TRACES_DEFAULT
    trace_precision: str = "float64"

    @property
    def all_methods(self) -> tuple[str, ...]:
        """The built-in methods, then the estimator FMUs' ids (the methods scored)."""
        return self.methods + tuple(self.estimator_fmus)

    def tuning_spec(self, method: str) -> dict[str, Any]:
        """``{"space": knob -> range, "fixed": keyword -> value}`` of ``method``: what the tuner
        searches (:func:`testbench.campaign.identification.tune_and_fit`)."""
        return {"space": copy.deepcopy(self.spaces.get(method, {})), "fixed": copy.deepcopy(self.fixed.get(method, {}))}

    def case(self, name: str) -> DisturbanceCase:
        """The disturbance case called ``name``."""
        for c in self.cases:
            if c.name == name:
                return c
        raise ConfigError(f"case {name!r} is not in this campaign; cases: {[c.name for c in self.cases]}")

    def scenario(self, name: str) -> Scenario:
        """The scenario (identification, validation or tracking) called ``name``."""
        for s in (self.identification, *self.manoeuvres, *self.tracking):
            if s.name == name:
                return s
        raise ConfigError(f"scenario {name!r} is not in this campaign")


def _read(path: Path) -> dict[str, Any]:
    return read_toml(path, ConfigError, "configuration file")


def merge_over_default(default: dict[str, Any], user: dict[str, Any]) -> dict[str, Any]:
    """The user's configuration laid over the default one (neither argument is modified).

    Rules (docs/runs.md, section 1):

    * ``[campaign]``, ``[disturbance]``, ``[disturbance.interference]``, ``[tuning]`` (its
      ``budget`` and ``metric``): key by key; a key the user gives replaces the default's value;
      lists (``methods``, ``manoeuvres``, ...) are replaced whole, never merged;
    * ``[campaign]`` ``name`` and ``description`` are not inherited: without them the name is the
      file stem and the description empty (the caller fills them in); nor are ``tracking`` and
      ``compare`` (a campaign has tracking runs and extra paired comparisons only when it names
      them: its methods may not be the default's);
    * ``[tuning.space.<method>]`` and ``[tuning.fixed.<method>]``: per method; a method named in
      either table of the user replaces both of the default's tables of that method (its
      space and fixed values form one tuning specification); other methods keep the default's;
    * ``[plants.<name>]``, ``[estimator_fmus.<id>]``, ``[estimators.<id>]``: per plant or
      estimator, replaced whole;
    * ``[variants.<name>]``: per variant, key by key (a factor the user gives replaces the
      default's, the others stay); ``[quick]``: key by key;
    * ``[[criteria]]``: the user's array replaces the default's whole;
    * a value that is not a table where one is expected replaces the default's as it is (the
      validation then reports it).

    Parameters
    ----------
    default, user : dict
        Parsed TOML of the default and the user's configuration.

    Returns
    -------
    dict
        The merged configuration.
    """
    out = copy.deepcopy(default)
    user = copy.deepcopy(user)
    camp = out.get("campaign")
    if isinstance(camp, dict):
        camp.pop("name", None)
        camp.pop("description", None)
        camp.pop("tracking", None)  # tracking runs and extra pairs only where the user's
        camp.pop("compare", None)  # campaign names them (its methods may be others)

    def keywise(base: Any, over: Any, nested: tuple[str, ...] = ()) -> Any:
        if not (isinstance(base, dict) and isinstance(over, dict)):
            return over
        merged = dict(base)
        for key, value in over.items():
            merged[key] = keywise(base.get(key), value) if key in nested else value
        return merged

    for key, value in user.items():
        if key == "disturbance":
            out[key] = keywise(out.get(key), value, ("interference",))
        elif key == "tuning" and isinstance(value, dict) and isinstance(out.get(key), dict):
            base = out[key]
            merged = keywise(base, {k: v for k, v in value.items() if k not in ("space", "fixed")})
            given = {m for t in ("space", "fixed") if isinstance(value.get(t), dict) for m in value[t]}
            for table in ("space", "fixed"):
                if table in value and not isinstance(value[table], dict):
                    merged[table] = value[table]
                    continue
                section = {m: p for m, p in dict(base.get(table) or {}).items() if m not in given}
                section.update(value.get(table, {}))
                merged[table] = section
            out[key] = merged
        elif key in ("campaign", "plants", "estimator_fmus", "quick", "estimators"):
            out[key] = keywise(out.get(key), value)
        elif key == "variants":
            out[key] = keywise(out.get(key), value, tuple(value) if isinstance(value, dict) else ())
        else:  # criteria and anything else (unknown tables are reported by the validation)
            out[key] = value
    return out


@dataclass
class _Reader:
    """What the checks share: the file (for messages and relative paths) and the list every
    problem is appended to."""

    src: Path
    problems: list[str] = field(default_factory=list)

    @property
    def where(self) -> str:
        return str(self.src)

    def add(self, message: str) -> None:
        self.problems.append(message)

    def raise_if_problems(self) -> None:
        if self.problems:
            raise ConfigError("invalid configuration:\n  " + "\n  ".join(self.problems))


def _check_tables(raw: dict[str, Any], rd: _Reader) -> ConfigFile:
    """The file against its declared tables (:mod:`testbench.campaign.config_tables`): raises
    with every problem, since the checks that follow read the tables' values."""
    tuning = raw.get("tuning")
    if isinstance(tuning, dict) and "grid" in tuning:
        rd.add(
            f"{rd.where} [tuning.grid.<method>]: grids are no longer read; give each tuned "
            "hyperparameter's range instead, [tuning.space.<method>] knob = { low = ..., "
            'high = ..., scale = "log" } (docs/runs.md, section 4), or one value in '
            "[tuning.fixed.<method>]"
        )
        raw = dict(raw, tuning={k: v for k, v in tuning.items() if k != "grid"})
    tables = check(ConfigFile, raw, rd.where, rd.problems)
    rd.raise_if_problems()
    assert tables is not None
    return tables


def _check_optional(optional: list[str], methods: list[str], estimator_fmus: dict[str, Any], rd: _Reader) -> None:
    """``[campaign].optional``: methods of this campaign (built-in, plug-in or estimator FMU ids) whose
    failure inside a cell is reported but does not make the run fail."""
    valid = list(methods) + list(estimator_fmus)
    for m in optional:
        if m not in valid:
            rd.add(f"{rd.where} [campaign].optional: {m!r} is not a method of this campaign; its methods: {valid}")


def _read_scenarios(
    camp: CampaignTable, quick: bool, rd: _Reader
) -> tuple[list[Path], Scenario | None, list[Scenario], list[Scenario]]:
    """``[campaign]`` ``scenario_dirs``, ``identification``, ``manoeuvres`` and ``tracking`` ->
    (folders, identification, validation and tracking scenarios), each the ``--quick`` version
    if asked."""
    where = rd.where
    dirs = []
    for d in camp.scenario_dirs:
        try:
            dirs.append((rd.src.parent / d).resolve())
        except (RuntimeError, OSError) as exc:  # a symlink loop (RuntimeError before 3.13)
            raise ConfigError(f"{where} [campaign].scenario_dirs: {d!r} cannot be resolved: {exc}") from None
    try:
        known = available_scenarios(dirs)
    except ScenarioError as exc:
        raise ConfigError(f"{where} [campaign].scenario_dirs: {exc}") from None

    def listed(key: str, names: list[str], kind: str = "", why: str = "") -> list[Scenario]:
        out = []
        for name in names:
            if name not in known:
                valid = sorted(known)
                close = did_you_mean(name, valid)
                rd.add(f"{where} [campaign].{key}: unknown scenario {name!r}; valid scenarios: {valid}{close}")
                continue
            try:
                s = load_scenario(name, dirs)
            except ScenarioError as exc:
                rd.add(str(exc))
                continue
            if kind and s.kind != kind:
                rd.add(f"{where} [campaign].{key}: {name!r} is an {s.kind} scenario; {why}")
                continue
            out.append(s.quick_version() if quick else s)
        if len({s.name for s in out}) != len(out):
            rd.add(f"{where} [campaign].{key}: a scenario is listed twice")
        return out

    ident = next(iter(listed("identification", [camp.identification])), None)
    if ident is not None and (ident.kind != "identification" or ident.plant != "ChassisDynamometer"):
        rd.add(
            f"{where} [campaign].identification: scenario {ident.name!r} must be an identification "
            f"run on the ChassisDynamometer (kind={ident.kind!r}, plant={ident.plant!r})"
        )
    why = "manoeuvres must be validation scenarios (no estimator sees Fx on them)"
    mans = listed("manoeuvres", camp.manoeuvres, "validation", why)
    tracking = listed("tracking", camp.tracking, "tracking", 'expected a tracking scenario (kind = "tracking")')
    return dirs, ident, mans, tracking


def _read_disturbance(dist: DisturbanceTable, case_names: list[str], rd: _Reader) -> list[DisturbanceCase]:
    """``[disturbance]`` and ``[disturbance.interference]`` -> the cases of ``case_names``."""
    try:
        interf = InterferenceParams(**dist.interference.model_dump(exclude_unset=True))
    except DisturbanceError as exc:
        rd.add(f"{rd.where} [disturbance.interference]: {exc}")
        return []
    return [DisturbanceCase(c, dist.level, interf) for c in case_names]


def _read_tuning(tuning: TuningTable, rd: _Reader) -> dict[str, dict[str, dict[str, Any]]]:
    """The search space of every built-in method: ``[tuning.space.<method>]`` or, without the
    table, the method's default space (:func:`testbench.campaign.search_space.default_space`)."""
    where = rd.where
    spaces: dict[str, dict[str, dict[str, Any]]] = {}
    for m in METHODS:  # every built-in method, so that the resolved spaces do not depend on [campaign]
        raw = tuning.space.get(m, default_space(m))
        try:
            knobs = check_space(m, raw, f"{where} [tuning.space.{m}]:")
        except SpaceError as exc:
            rd.add(str(exc))
            continue
        spaces[m] = {k: kn.as_dict() for k, kn in knobs.items()}
        targets = set(hyperparameters(m, {k: kn.low for k, kn in knobs.items()}, {}, 1.0))
        overlap = sorted((set(knobs) | targets) & set(tuning.fixed.get(m, {})))
        if overlap:
            rd.add(f"{where} [tuning.{m}]: {overlap} both searched ([tuning.space.{m}]) and fixed")
    return spaces


def _plugin_spaces(plugins: Mapping[str, Any], rd: _Reader) -> dict[str, dict[str, dict[str, Any]]]:
    """The search space of every plug-in (its class's ``search_space``) in the tuner's form,
    less the knobs its ``options`` give a value (the campaign fixes those)."""
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for pid, spec in plugins.items():
        try:
            knobs = check_space(pid, plugin_search_space(pid, plugins), f"{rd.where} [estimators.{pid}] search_space:")
        except SpaceError as exc:
            rd.add(str(exc))
            continue
        out[pid] = {k: kn.as_dict() for k, kn in knobs.items() if k not in spec.options}
    rd.raise_if_problems()
    return out


def _read_plants(plants: Mapping[str, PlantTable], rd: _Reader) -> dict[str, dict[str, Any]]:
    """``[plants.<name>]`` ``fmu``, ``signals`` (paths relative to the file) -> absolute paths."""
    out: dict[str, dict[str, Any]] = {}
    for name, spec in plants.items():
        pw = f"{rd.where} [plants.{name}]"
        fmu = existing_file(rd.src.parent, spec.fmu, f"{pw}.fmu", "FMU file", rd.problems)
        sig = existing_file(rd.src.parent, spec.signals, f"{pw}.signals", "mapping file", rd.problems)
        out[name] = {"fmu": fmu, "signals": sig}
    return out


def _read_variants(
    factors: Mapping[str, dict[str, float]], variants: list[str], rd: _Reader
) -> dict[str, dict[str, float]]:
    """The factors of the campaign's variants (``nominal``: none); a variant without its
    ``[variants.<name>]`` table is a problem."""
    out: dict[str, dict[str, float]] = {"nominal": {}, **{k: dict(v) for k, v in factors.items()}}
    for v in variants:
        if v != "nominal" and not out.get(v):
            rd.add(f"{rd.where} [campaign].variants: {v!r} needs its factors in [variants.{v}]")
    return {v: out[v] for v in variants if v in out}


def load_config(path: str | Path | None = None, quick: bool = False) -> CampaignConfig:
    """Load and validate a campaign configuration.

    Parameters
    ----------
    path : str, Path or None
        TOML file, laid over the built-in default (:func:`merge_over_default`: keys it omits
        are the default's); None means the built-in paper campaign (``default.toml``) alone.
    quick : bool
        Use every scenario's ``[quick]`` variant (shorter, fewer runs).

    Returns
    -------
    CampaignConfig

    Raises
    ------
    ConfigError
        With every problem found (file, key, what was expected, valid keys/values).
    """
    src = DEFAULT_CONFIG if path is None else Path(path)
    raw = _read(src)
    if src.resolve() != DEFAULT_CONFIG:
        raw = merge_over_default(_read(DEFAULT_CONFIG), raw)
    rd = _Reader(src)
    tables = _check_tables(raw, rd)
    camp = tables.campaign
    quick = quick or camp.quick
    repeats = camp.repeats
    if quick and tables.quick.repeats is not None:
        repeats = min(repeats, tables.quick.repeats)
    dirs, ident, mans, tracking = _read_scenarios(camp, quick, rd)
    cases = _read_disturbance(tables.disturbance, camp.cases, rd)
    tuning = tables.tuning
    spaces = _read_tuning(tuning, rd)
    plants = _read_plants(tables.plants, rd)
    estimator_fmus = read_estimator_fmus(tables.estimator_fmus, rd.src.parent, rd.where, METHODS, rd.problems)
    taken = list(METHODS) + list(estimator_fmus)
    plugins = read_plugins(tables.estimators, rd.src.parent, rd.where, taken, rd.problems)
    _check_optional(camp.optional, list(camp.methods) + list(plugins), estimator_fmus, rd)
    factors = _read_variants(tables.variants, camp.variants, rd)
    rd.raise_if_problems()

    name = src.stem if camp.name is None else camp.name
    description = camp.description
    # the full configuration that ran: --resume and the report must not depend on today's default
    resolved = copy.deepcopy(raw)
    rc = resolved.setdefault("campaign", {})
    rc.update(scenario_dirs=[str(d) for d in dirs], quick=bool(quick), name=name, description=description)
    rc.update(camp.model_dump(include={"seed", "solver", "cases", "methods", "variants"}), repeats=repeats)
    resolved.setdefault("tuning", {}).update(budget=tuning.budget, metric=tuning.metric, space=copy.deepcopy(spaces))
    resolved["criteria"] = [dict(t) for t in tables.criteria]
    if plants:
        resolved["plants"] = {k: {kk: vv for kk, vv in v.items() if vv is not None} for k, v in plants.items()}
    if estimator_fmus:
        resolved["estimator_fmus"] = {k: v.resolved() for k, v in estimator_fmus.items()}
    if plugins:
        resolved["estimators"] = {k: v.resolved() for k, v in plugins.items()}
    # a plug-in is a method of every cell: its options are its fixed keywords, its declared
    # search space (testbench.campaign.plugins.plugin_search_space) is searched by the tuner
    # with the same budget as every method
    fixed = dict({m: dict(p) for m, p in tuning.fixed.items()}, **{k: dict(v.options) for k, v in plugins.items()})
    # (config.toml keeps the built-in spaces only: a plug-in's comes from its class)
    spaces = dict(spaces, **_plugin_spaces(plugins, rd))
    return CampaignConfig(
        name=name,
        description=description,
        identification=ident,  # type: ignore[arg-type]
        manoeuvres=tuple(mans),
        cases=tuple(cases),
        methods=tuple(camp.methods) + tuple(plugins),
        **camp.model_dump(include={"seed", "solver", "traces", "trace_precision"}),
        tuning_budget=tuning.budget,
        tuning_metric=tuning.metric,
        spaces=spaces,
        fixed=fixed,
        quick=bool(quick),
        plants=plants,
        raw=resolved,
        source=src,
        estimator_fmus=estimator_fmus,
        plugins=plugins,
        variants=tuple(camp.variants),
        variant_factors=factors,
        repeats=repeats,
        tracking=tuple(tracking),
    )
