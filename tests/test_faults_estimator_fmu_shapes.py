"""Estimator FMUs of other shapes and tolerances (``[estimator_fmus.<id>]``).

Refused or run differently before: an input with a start value had to be fed (an FMU with a
Binary input could not be used at all); an FMI 3 array input mapped element by element was
"fed by nothing"; a Model Exchange estimator always ran at CVODE's 1e-6 (no ``rtol`` key); in
Co-Simulation the tolerance of the FMU's default experiment was not passed (fmpy passes it).
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from estimator_fmu_run import write_campaign
from third_party_fmus import without_start, write_estimator_signal_map

from testbench.campaign import ConfigError, load_config
from testbench.estimator_fmu import child
from testbench.estimator_fmu.external import EstimatorFmuSpec, _check_inputs, run_estimator_fmus
from testbench.plant.signal_map import MappingError, SignalBinding, SignalMap


def _load(tmp_path: Path, table: str):
    (tmp_path / "two.toml").write_text('[inputs]\nU = "volt"\ni = "amp"\n[outputs]\nFx_hat = "force"\n')
    write_estimator_signal_map(tmp_path)
    return load_config(write_campaign(tmp_path, table))


def test_an_unfed_input_with_a_start_value_keeps_it(fmus, tmp_path):
    cfg = _load(tmp_path, f'[estimator_fmus.x1]\nfmu = "{fmus["bad_est"]}"\nsignals = "two.toml"\n')
    assert "x1" in cfg.estimator_fmus  # speed (start 0) is not fed: it stays at 0


def test_an_unfed_input_without_a_start_value_is_named(fmus, tmp_path):
    bare = without_start(fmus["bad_est"], tmp_path / "bare.fmu", "speed")
    with pytest.raises(
        ConfigError,
        match=r"FMU input\(s\) speed are fed by nothing and have no "
        r"start value: map them to U, i, w",
    ):
        _load(tmp_path, f'[estimator_fmus.x1]\nfmu = "{bare}"\nsignals = "two.toml"\n')
    cfg = _load(tmp_path, f'[estimator_fmus.x1]\nfmu = "{bare}"\nsignals = "map.toml"\n')
    assert "x1" in cfg.estimator_fmus  # mapped: fed


def _var(name: str, start=None):
    return SimpleNamespace(name=name, causality="input", start=start)


def test_an_array_input_mapped_element_by_element_is_fed():
    md = SimpleNamespace(modelVariables=[_var("u"), _var("flag", start="00")])
    smap = SignalMap(
        tuple(SignalBinding(s, f"u[{k}]") for k, s in enumerate(("U", "i", "w"), 1)),
        (SignalBinding("Fx_hat", "y"),),
        None,
        "test",
    )
    _check_inputs(md, smap, {})  # was: "u are fed by nothing"; flag (Binary) keeps its start
    with pytest.raises(MappingError, match="u are fed by nothing"):
        _check_inputs(md, SignalMap((), (SignalBinding("Fx_hat", "y"),), None, "test"), {})


@pytest.mark.parametrize("rtol", ["0", "1.5", "true", '"tight"'])
def test_rtol_must_be_a_relative_tolerance(fmus, tmp_path, rtol):
    with pytest.raises(
        ConfigError,
        match=r"\[estimator_fmus.x1\].rtol: expected (a number in \(0, 1\)|float), got .* "
        r"\(a relative tolerance, e\.g\. 1e-8\)",
    ):
        _load(tmp_path, f'[estimator_fmus.x1]\nfmu = "{fmus["bad_est"]}"\nsignals = "map.toml"\nrtol = {rtol}\n')


def test_rtol_is_recorded_in_the_resolved_configuration(fmus, tmp_path):
    cfg = _load(tmp_path, f'[estimator_fmus.x1]\nfmu = "{fmus["bad_est"]}"\nsignals = "map.toml"\nrtol = 1e-9\n')
    assert cfg.estimator_fmus["x1"].rtol == 1e-9
    assert cfg.raw["estimator_fmus"]["x1"]["rtol"] == 1e-9


def _md(tolerance):
    return SimpleNamespace(defaultExperiment=None if tolerance is None else SimpleNamespace(tolerance=tolerance))


def test_the_tolerance_an_estimator_fmu_runs_at():
    cs = EstimatorFmuSpec("x", "x.fmu", interface="CoSimulation")
    me = EstimatorFmuSpec("x", "x.fmu", interface="ModelExchange")
    assert child.tolerance(cs, _md("1e-08")) == 1e-8  # the FMU's default experiment, as fmpy
    assert child.tolerance(cs, _md(None)) is None and child.tolerance(cs, _md("")) is None
    assert child.tolerance(me, _md("1e-08")) is None  # ME: CVODE's own default unless rtol
    for spec in (cs, me):
        assert child.tolerance(EstimatorFmuSpec(**{**spec.__dict__, "rtol": 1e-10}), _md("1e-4")) == 1e-10


def test_rtol_reaches_cvode_of_a_model_exchange_estimator(fmus, tmp_path):
    """The child's ME stepping at rtol = 1e-10 equals this process's plant runtime at 1e-10,
    and differs from the default 1e-6 (the key is not ignored)."""
    from testbench.estimator_fmu.external import signal_map
    from testbench.plant import Plant
    from testbench.plant.fmu_file import read_fmu_description

    (tmp_path / "me.toml").write_text('[inputs]\nU = "drive.u"\n[outputs]\nFx_hat = "sensor.y"\n')
    n = 80
    k = np.arange(n)
    out = {}
    for rtol in (None, 1e-10):
        spec = EstimatorFmuSpec(
            "stiff",
            str(fmus["stiff_me"]),
            str(tmp_path / "me.toml"),
            interface="ModelExchange",
            solver="cvode",
            rtol=rtol,
        )
        traces = pd.DataFrame({"t": k * 1e-3, "segment": 0, "U_FL": np.sin(0.2 * k) + 1.0, "i_FL": 0.0, "w_FL": 0.0})
        assert run_estimator_fmus({"stiff": spec}, traces, ("FL",), 1e-3) == {}
        out[rtol] = traces["fx_stiff_FL"].to_numpy()
    smap = signal_map(str(tmp_path / "me.toml"), read_fmu_description(fmus["stiff_me"]))
    ref = []
    with Plant.from_fmu(fmus["stiff_me"], signals=smap, interface="me", rtol=1e-10) as plant:
        plant.reset(0.0)
        for u in np.sin(0.2 * k) + 1.0:
            plant.set_inputs({"U": u})
            plant.advance(1e-3)
            ref.append(plant.outputs()["Fx_hat"])
    assert np.array_equal(out[1e-10], np.array(ref))
    assert not np.array_equal(out[None], out[1e-10])
