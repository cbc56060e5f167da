"""Whether two runs are comparable: configuration, plant FMUs and seeds, and how they are paired.

A run directory is the baseline artifact (docs/report.md, section "Baselines"). Two runs are
comparable when they ran the same experiment on the same plants:

* the resolved ``config.toml`` is the same apart from presentation keys (:data:`PRESENTATION`),
  the per-cell selections (:data:`SELECTIONS`: methods, manoeuvres, cases, variants, repeats),
  compared cell by cell instead, and the keys the caller chooses to ignore;
* every plant both runs use has the same FMU source hash (``modelica_sha256`` in
  ``metadata.json``; the FMU file's ``fmu_sha256`` when no source hash is recorded);
* the seeds: with the same seeds (campaign seed and every common cell's seed in
  ``metadata.json``) repeat ``r`` of both runs saw the same samples, noise and excitation and
  the comparison is *paired* by repeat. With different seeds only runs with at least two repeats
  on each side can be compared, *unpaired*; single-seed runs with different seeds are refused.

Pure logic on two :class:`~testbench.rundir.RunData`; the changes per cell are
:mod:`testbench.compare.comparison`'s.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from ..rundir import RunData

__all__ = [
    "PRESENTATION",
    "SELECTIONS",
    "NotComparableError",
    "config_differences",
    "plant_differences",
    "comparison_mode",
    "comparison_notes",
]

#: configuration keys that change how a run is presented, not what it computes
PRESENTATION = (
    "campaign.name",
    "campaign.description",
    "campaign.compare",
    "criteria",
    "campaign.scenario_dirs",
    "plants.*.fmu",
    "plants.*.signals",
    "estimator_fmus.*.fmu",
    "estimators.*.path",
    "campaign.traces",
    "campaign.trace_precision",
)  # what a run keeps, not computes
#: configuration keys that select cells; compared cell by cell (a missing cell is named)
SELECTIONS = (
    "campaign.methods",
    "campaign.manoeuvres",
    "campaign.cases",
    "campaign.variants",
    "campaign.repeats",
    "campaign.seed",
)


class NotComparableError(ValueError):
    """Two runs cannot be compared (different configuration, plant FMUs or seeds).

    Attributes
    ----------
    differences : list of str
        Every difference found, each naming the key or plant and both values.
    config_keys : list of str
        The dotted configuration keys among them (what ``ignore`` would accept).
    """

    def __init__(self, differences: Sequence[str], config_keys: Sequence[str] = ()) -> None:
        self.differences = list(differences)
        self.config_keys = list(config_keys)
        super().__init__("not comparable: " + "; ".join(self.differences))


def _flatten(obj: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(obj, dict):
        out: dict[str, Any] = {}
        for k, v in obj.items():
            out.update(_flatten(v, f"{prefix}{k}."))
        if not obj and prefix:
            out[prefix[:-1]] = {}
        return out
    return {prefix[:-1]: obj}


def _matches(key: str, pattern: str) -> bool:
    """Dotted ``key`` is ``pattern`` or below it; ``*`` matches one part."""
    kp, pp = key.split("."), pattern.split(".")
    return len(kp) >= len(pp) and all(p in ("*", k) for k, p in zip(kp, pp))


def _short(value: Any, width: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= width else text[: width - 3] + "..."


def config_differences(
    baseline: dict[str, Any], run: dict[str, Any], ignore: Iterable[str] = ()
) -> list[tuple[str, str]]:
    """Keys of two resolved configurations that differ, apart from :data:`PRESENTATION`,
    :data:`SELECTIONS` and ``ignore`` (dotted keys or prefixes, ``*`` for one part).

    Returns
    -------
    list of (str, str)
        (dotted key, message) such as ``("tuning.space.cffsir.window", "config.toml
        [tuning.space.cffsir].window: {...} in the baseline, {...} in the run")``, by key.
    """
    skip = (*PRESENTATION, *SELECTIONS, *ignore)
    fb, fr = _flatten(baseline), _flatten(run)
    out = []
    for key in sorted(set(fb) | set(fr)):
        if any(_matches(key, p) for p in skip):
            continue
        missing = object()
        vb, vr = fb.get(key, missing), fr.get(key, missing)
        if vb == vr:
            continue
        table, _, leaf = key.rpartition(".")
        where = f"[{table}].{leaf}" if table else leaf
        tb = "absent" if vb is missing else _short(vb)
        tr = "absent" if vr is missing else _short(vr)
        out.append((key, f"config.toml {where}: {tb} in the baseline, {tr} in the run"))
    return out


def plant_differences(baseline: dict[str, Any], run: dict[str, Any]) -> list[str]:
    """Plants used by both runs whose FMUs differ (``metadata.json`` ``fmus``).

    The FMU source hash (``modelica_sha256``) decides when both runs record it (an FMU rebuilt
    from the same Modelica sources is the same plant); otherwise the FMU file hash
    (``fmu_sha256``). A run that records neither for a plant cannot be checked, which is a
    difference too.
    """
    fb = baseline.get("fmus") if isinstance(baseline.get("fmus"), dict) else None
    fr = run.get("fmus") if isinstance(run.get("fmus"), dict) else None
    if fb is None or fr is None:
        side = "baseline" if fb is None else "run"
        if fb is None and fr is None:
            side = "baseline and the run"
        return [f"metadata.json of the {side} records no plant FMUs (key 'fmus'): cannot tell whether the plants match"]
    out = []
    for plant in sorted(set(fb) & set(fr)):
        b, r = fb[plant] or {}, fr[plant] or {}
        for key, what in (("modelica_sha256", "FMU source hash"), ("fmu_sha256", "FMU file hash")):
            hb, hr = b.get(key), r.get(key)
            if hb and hr:
                if hb != hr:
                    out.append(f"plant {plant}: {what} {hb[:12]}... in the baseline, {hr[:12]}... in the run")
                break
        else:
            side = "run" if b.get("modelica_sha256") or b.get("fmu_sha256") else "baseline"
            out.append(f"plant {plant}: no FMU hash recorded in the {side}: cannot tell whether the plants match")
    return out


def _seed_differences(baseline: RunData, run: RunData) -> list[str]:
    """Seeds (campaign and common cells) that differ; empty when repeat r of both runs saw the
    same samples."""

    def seeds(r: RunData) -> dict[str, Any]:
        s = r.metadata.get("seeds")
        out = dict(s) if isinstance(s, dict) else {}
        camp = r.config.get("campaign", {}) if isinstance(r.config.get("campaign"), dict) else {}
        if "seed" in camp:
            out["campaign"] = camp["seed"]
        return out

    sb, sr = seeds(baseline), seeds(run)
    out = []
    for key in sorted(set(sb) & set(sr)):
        if sb[key] != sr[key]:
            out.append(f"seed {key}: {sb[key]!r} in the baseline, {sr[key]!r} in the run")
    if not sb or not sr:
        out.append("no seeds recorded in the " + ("baseline" if not sb else "run"))
    return out


def comparison_mode(baseline: RunData, run: RunData, vb: dict, vr: dict, ignore: list[str]) -> tuple[str, list[str]]:
    """How the runs are compared ("paired", "tolerance" or "unpaired") and the seed
    differences; raises NotComparableError naming every reason the runs are not comparable."""
    config = config_differences(baseline.config, run.config, ignore)
    problems = [msg for _, msg in config]
    problems += plant_differences(baseline.metadata, run.metadata)
    reps_b = max((len(s) for s in vb.values()), default=0)
    reps_r = max((len(s) for s in vr.values()), default=0)
    seeds = _seed_differences(baseline, run)
    if not seeds:
        mode = "paired" if min(reps_b, reps_r) >= 2 else "tolerance"
    elif reps_b >= 2 and reps_r >= 2:
        mode = "unpaired"
    else:
        mode = ""
        problems += seeds
        problems.append(
            "a run with one repeat is compared on the same samples only: give both "
            "runs the same seeds, or at least two repeats each ([campaign] repeats)"
        )
    if problems:
        raise NotComparableError(problems, [key for key, _ in config])
    return mode, seeds


def comparison_notes(baseline: RunData, run: RunData, ignore: list[str], mode: str, seeds: list[str]) -> list[str]:
    """The notes of a comparison: ignored keys, different seeds, different campaign axes."""
    notes = [f"configuration key {k!r} ignored on request" for k in ignore]
    if mode == "unpaired":
        notes.append("different seeds (" + "; ".join(seeds) + "): the repeats are compared as independent samples")
    for key in ("methods", "manoeuvres", "cases", "variants", "repeats"):
        cb = baseline.config.get("campaign", {}).get(key)
        cr = run.config.get("campaign", {}).get(key)
        if cb != cr:
            notes.append(
                f"[campaign].{key}: {_short(cb)} in the baseline, {_short(cr)} in the "
                "run (compared where both have the cell)"
            )
    return notes
