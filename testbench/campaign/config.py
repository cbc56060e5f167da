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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from estimators.registry import METHODS

from ..estimator_fmu.external import read_estimator_fmus
from ..rundir import TRACES_DEFAULT
from ..scenarios import Scenario, ScenarioError, available_scenarios, load_scenario
from ..schema import raise_problems, unknown, validated
from ..sim.disturbances import DisturbanceCase, DisturbanceError, InterferenceParams
from ..tomlfile import read_toml
from .config_tables import VARIANTS, CampaignTable, ConfigFile, DisturbanceTable, TuningTable
from .plugins import read_plugins
from .search_space import KNOB_KEYWORDS, SpaceError, check_space, default_space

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


#: how deep a table of the user's file is laid over the default's key by key (1: its keys; 2:
#: also the keys of the tables in it); a table not named here is replaced whole ([[criteria]])
_LAYERS = {
    "campaign": 1,
    "quick": 1,
    "plants": 1,
    "estimator_fmus": 1,
    "estimators": 1,
    "disturbance": 2,
    "variants": 2,
    "tuning": 2,
}
#: ``[campaign]`` keys a user's file does not inherit: its name, and what names methods
_OWN = ("name", "description", "tracking", "compare")


def _read(path: Path) -> dict[str, Any]:
    return read_toml(path, ConfigError, "configuration file")


def merge_over_default(default: dict[str, Any], user: dict[str, Any]) -> dict[str, Any]:
    """The user's configuration laid over the default one (neither argument is modified).

    Rules (docs/runs.md, section 1; the depths are :data:`_LAYERS`):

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
    out, user = copy.deepcopy(default), copy.deepcopy(user)
    if isinstance(out.get("campaign"), dict):
        for key in _OWN:
            out["campaign"].pop(key, None)
    tuning, given = out.get("tuning"), user.get("tuning")
    if isinstance(tuning, dict) and isinstance(given, dict):  # a method named: both its tables are the user's
        named = {m for t in ("space", "fixed") if isinstance(given.get(t), dict) for m in given[t]}
        for t in ("space", "fixed"):
            if isinstance(tuning.get(t), dict):
                tuning[t] = {m: p for m, p in tuning[t].items() if m not in named}
    return {**out, **{key: _layer(out.get(key), value, _LAYERS.get(key, 0)) for key, value in user.items()}}


def _layer(base: Any, over: Any, depth: int) -> Any:
    """``over`` laid over ``base`` key by key, ``depth`` tables deep (what is no table replaces)."""
    if depth == 0 or not (isinstance(base, dict) and isinstance(over, dict)):
        return over
    return {**base, **{key: _layer(base.get(key), value, depth - 1) for key, value in over.items()}}


def _read_scenarios(
    camp: CampaignTable, quick: bool, where: str, problems: list[str]
) -> tuple[list[Path], Scenario | None, list[Scenario], list[Scenario]]:
    """``[campaign]`` ``scenario_dirs``, ``identification``, ``manoeuvres`` and ``tracking`` ->
    (folders, identification, validation and tracking scenarios), each the ``--quick`` version
    if asked."""
    where, dirs = f"{where} [campaign]", [Path(d) for d in camp.scenario_dirs]  # absolute (ConfigFile)
    try:
        known = available_scenarios(dirs)
    except ScenarioError as exc:  # removed since the check
        raise ConfigError(f"{where}.scenario_dirs: {exc}") from None

    def listed(key: str, names: list[str], kind: str, why: str, plant: str | None = None) -> list[Scenario]:
        out = []
        for name in names:
            try:
                s = load_scenario(name, dirs) if name in known else None
            except ScenarioError as exc:
                problems.append(str(exc))
                continue
            if s is None:
                problems.append(f"{where}.{key}: {unknown('scenario', name, sorted(known))}")
            elif s.kind != kind or plant not in (None, s.plant):
                problems.append(f"{where}.{key}: scenario {name!r} is of kind {s.kind!r} on the {s.plant}; {why}")
            else:
                out.append(s.quick_version() if quick else s)
        return out

    why = "the identification must be an identification run on the ChassisDynamometer"
    ident = listed("identification", [camp.identification], "identification", why, "ChassisDynamometer")
    why = "manoeuvres must be validation scenarios (no estimator sees Fx on them)"
    mans = listed("manoeuvres", camp.manoeuvres, "validation", why)
    tracking = listed("tracking", camp.tracking, "tracking", 'expected a tracking scenario (kind = "tracking")')
    return dirs, next(iter(ident), None), mans, tracking


def _read_disturbance(
    dist: DisturbanceTable, case_names: list[str], where: str, problems: list[str]
) -> list[DisturbanceCase]:
    """``[disturbance]`` and ``[disturbance.interference]`` -> the cases of ``case_names``."""
    try:
        interf = InterferenceParams(**dist.interference.model_dump(exclude_unset=True))
    except DisturbanceError as exc:
        problems.append(f"{where} [disturbance.interference]: {exc}")
        return []
    return [DisturbanceCase(c, dist.level, interf) for c in case_names]


def _read_tuning(tuning: TuningTable, where: str, problems: list[str]) -> dict[str, dict[str, dict[str, Any]]]:
    """The search space of every built-in method: ``[tuning.space.<method>]`` or, without the
    table, the method's default space (:func:`testbench.campaign.search_space.default_space`);
    a knob may not also be fixed, nor the keyword it sets (:data:`KNOB_KEYWORDS`)."""
    spaces: dict[str, dict[str, dict[str, Any]]] = {}
    for m in METHODS:  # every built-in method, so that the resolved spaces do not depend on [campaign]
        try:
            knobs = check_space(m, tuning.space.get(m, default_space(m)), f"{where} [tuning.space.{m}]:")
        except SpaceError as exc:
            problems.append(str(exc))
            continue
        spaces[m] = {k: kn.as_dict() for k, kn in knobs.items()}
        overlap = sorted((set(knobs) | {KNOB_KEYWORDS.get(k, k) for k in knobs}) & set(tuning.fixed.get(m, {})))
        if overlap:
            problems.append(f"{where} [tuning.{m}]: {overlap} both searched ([tuning.space.{m}]) and fixed")
    return spaces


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
        With every problem found (file, key, what was expected, valid keys/values): first those
        of the file's declaration (:class:`testbench.campaign.config_tables.ConfigFile`), then
        those the scenarios, search spaces, FMUs and plug-in classes find.
    """
    src = DEFAULT_CONFIG if path is None else Path(path)
    raw = _read(src)
    if src.resolve() != DEFAULT_CONFIG:
        raw = merge_over_default(_read(DEFAULT_CONFIG), raw)
    where, problems = str(src), list[str]()
    tables = validated(ConfigFile, raw, where, ConfigError, "invalid configuration", base=src.parent)
    camp, tuning = tables.campaign, tables.tuning
    quick = quick or camp.quick
    repeats = min(camp.repeats, tables.quick.repeats or camp.repeats) if quick else camp.repeats
    dirs, ident, mans, tracking = _read_scenarios(camp, quick, where, problems)
    cases = _read_disturbance(tables.disturbance, camp.cases, where, problems)
    spaces = _read_tuning(tuning, where, problems)
    estimator_fmus = read_estimator_fmus(tables.estimator_fmus, where, problems)
    plugins = read_plugins(tables.estimators, where, problems)
    raise_problems(ConfigError, "invalid configuration", problems)

    name = src.stem if camp.name is None else camp.name
    # the full configuration that ran: --resume and the report must not depend on today's default
    resolved = copy.deepcopy(raw)
    rc = resolved.setdefault("campaign", {})
    rc.update(scenario_dirs=[str(d) for d in dirs], quick=bool(quick), name=name, description=camp.description)
    rc.update(camp.model_dump(include={"seed", "solver", "cases", "methods", "variants"}), repeats=repeats)
    resolved.setdefault("tuning", {}).update(budget=tuning.budget, metric=tuning.metric, space=copy.deepcopy(spaces))
    resolved["criteria"] = [dict(t) for t in tables.criteria]
    further = {
        "plants": {k: v.model_dump(exclude_none=True) for k, v in tables.plants.items()},
        "estimator_fmus": {k: v.resolved() for k, v in estimator_fmus.items()},
        "estimators": {k: v.resolved() for k, v in plugins.items()},
    }
    resolved.update({k: v for k, v in further.items() if v})
    # a plug-in is a method of every cell: its options are its fixed keywords, its class's
    # search space (less the knobs its options fix) is searched by the tuner with the same
    # budget as every method; config.toml keeps the built-in spaces only
    fixed = dict({m: dict(p) for m, p in tuning.fixed.items()}, **{k: dict(v.options) for k, v in plugins.items()})
    for pid, spec in plugins.items():
        spaces[pid] = {k: dict(kn) for k, kn in spec.search_space.items() if k not in spec.options}
    return CampaignConfig(
        name=name,
        identification=ident,  # type: ignore[arg-type]
        manoeuvres=tuple(mans),
        cases=tuple(cases),
        methods=tuple(camp.methods) + tuple(plugins),
        **camp.model_dump(include={"description", "seed", "solver", "traces", "trace_precision"}),
        tuning_budget=tuning.budget,
        tuning_metric=tuning.metric,
        spaces=spaces,
        fixed=fixed,
        quick=bool(quick),
        plants={k: v.model_dump() for k, v in tables.plants.items()},
        raw=resolved,
        source=src,
        estimator_fmus=estimator_fmus,
        plugins=plugins,
        variants=tuple(camp.variants),
        variant_factors={v: dict(tables.variants.get(v, {})) for v in camp.variants},
        repeats=repeats,
        tracking=tuple(tracking),
    )
