"""Recorded logs as manoeuvres (kind = "recorded", testbench.scenarios.recorded, testbench.sim.replay):
a log written from a simulated cell and replayed reproduces the cell's metrics under every
disturbance case (CSV, Parquet, MDF4); any subset of wheels, with or without a reference force;
decimation to the campaign's sample time; every bad-log case stops before the first cell with a
message naming the file and the channel."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tiny_scenarios
from campaign_toml import campaign_toml

from testbench.campaign import load_config, run_campaign
from testbench.campaign.config import ConfigError
from testbench.scenarios import ScenarioError, parse_scenario
from testbench.signals import WHEELS

UNITS = {"U": "V", "i": "A", "w": "rad/s", "fx_true": "N"}


def _config(manoeuvre: str) -> str:
    """The replay campaign: ``manoeuvre`` (a recorded log) under every case, three methods."""
    return campaign_toml(
        "recorded",
        "rc_ident",
        [manoeuvre],
        methods=["pio_model", "kalman", "csir"],
        cases=["clean", "noise", "interference"],
        seed=9,
    )


CONFIG = _config("rc_turn")


def write_log(path: Path, frame: pd.DataFrame, units: dict[str, str] | None = None) -> Path:
    """``frame`` (a column ``t`` [s] and channels) as a CSV, Parquet or MDF4 log by ``path``'s suffix;
    ``units``: channel -> unit written where the format carries it."""
    units = units or {}
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".csv":
        frame.rename(columns={c: f"{c} [{u}]" for c, u in units.items()}).to_csv(path, index=False)
    elif path.suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        fields = [pa.field(c, pa.float64(), metadata={"unit": units[c]} if c in units else None) for c in frame.columns]
        pq.write_table(pa.Table.from_pandas(frame, schema=pa.schema(fields), preserve_index=False), path)
    else:
        from asammdf import MDF, Signal

        t = frame["t"].to_numpy()
        mdf = MDF(version="4.10")
        mdf.append([Signal(frame[c].to_numpy(), t, name=c, unit=units.get(c, "")) for c in frame.columns if c != "t"])
        mdf.save(path, overwrite=True)
    return path


def cell_log(traces: pd.DataFrame, wheels=WHEELS, reference=WHEELS) -> tuple[pd.DataFrame, dict[str, str]]:
    """The measured channels of a simulated cell (and its true force as the reference)."""
    cols = {"t": traces["t"].to_numpy()}
    units = {}
    for w in wheels:
        for q in ("U", "i", "w"):
            cols[f"{q}_{w}"] = traces[f"{q}_{w}"].to_numpy()
            units[f"{q}_{w}"] = UNITS[q]
    for w in reference:
        cols[f"Fx_{w}"] = traces[f"fx_true_{w}"].to_numpy()
        units[f"Fx_{w}"] = "N"
    return pd.DataFrame(cols), units


def scenario_text(name: str, file: str, time: str = "t", channels: str | None = None, extra: str = "") -> str:
    """A recorded scenario over the log ``file``: its time channel, ``[recorded.channels]``
    (default: :func:`channel_lines`) and ``extra`` lines of ``[scenario]``."""
    channels = channel_lines() if channels is None else channels
    return (
        textwrap.dedent(f"""
        [scenario]
        name = "{name}"
        kind = "recorded"
        score_from = 0.1
        seed = 33
        {extra}
        [plant_parameters]
        vx0 = 15.0
        [recorded]
        file = "{file}"
        time = "{time}"
        [recorded.channels]
    """)
        + textwrap.dedent(channels)
        + textwrap.dedent("""
        [disturbance_reference]
        U = 50.0
        i = 30.0
        w = 50.0
    """)
    )


def channel_lines(wheels=WHEELS, reference=WHEELS) -> str:
    lines = [f'{q}_{w} = "{q}_{w}"' for w in wheels for q in ("U", "i", "w")]
    return "\n".join(lines + [f'fx_ref_{w} = "Fx_{w}"' for w in reference]) + "\n"


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    root = tmp_path_factory.mktemp("recorded_sim")
    tiny_scenarios.write_scenarios(
        root, {"rc_ident": tiny_scenarios.identification("rc_ident"), "rc_turn": tiny_scenarios.jturn("rc_turn")}
    )
    (root / "c.toml").write_text(textwrap.dedent(CONFIG))
    run = run_campaign(load_config(root / "c.toml"), reports_dir=root / "reports", jobs=1, progress=False)
    return run, pd.read_parquet(run / "cells" / "rc_turn__clean" / "traces.parquet")


def _replayed(root: Path, scenario: str) -> Path:
    tiny_scenarios.write_scenarios(root, {"rc_ident": tiny_scenarios.identification("rc_ident")})
    (root / "scenarios" / "rc_turn.toml").write_text(scenario)
    (root / "c.toml").write_text(textwrap.dedent(CONFIG))
    return run_campaign(load_config(root / "c.toml"), reports_dir=root / "reports", jobs=1, progress=False)


def _turn_metrics(run: Path) -> pd.Series:
    m = pd.read_csv(run / "metrics.csv")
    return m[m.manoeuvre == "rc_turn"].set_index(["case", "method", "wheel", "metric"]).value.sort_index()


@pytest.mark.parametrize("suffix, time", [(".csv", "t"), (".mf4", "time"), (".parquet", "t")])
def test_a_log_of_a_simulated_cell_replayed_reproduces_its_metrics(simulated, tmp_path, suffix, time):
    run, traces = simulated
    frame, units = cell_log(traces)
    write_log(tmp_path / "scenarios" / "logs" / f"turn{suffix}", frame, units)
    replayed = _replayed(tmp_path, scenario_text("rc_turn", f"logs/turn{suffix}", time, channel_lines()))
    want, got = _turn_metrics(run), _turn_metrics(replayed)
    assert list(got.index) == list(want.index) and len(want) == 3 * 3 * 5 * 5
    assert set(want.index.get_level_values("case")) == {"clean", "noise", "interference"}
    rel = float(((got - want).abs() / want.abs()).max())
    assert rel <= 1e-9, rel


def test_a_faster_log_is_decimated_to_the_campaign_sample_time(simulated, tmp_path):
    run, traces = simulated
    frame, units = cell_log(traces)
    fine = pd.DataFrame({"t": np.arange(2 * len(frame) - 1) * 0.0005})
    for c in frame.columns[1:]:
        x = frame[c].to_numpy()
        fine[c] = np.interp(fine["t"], frame["t"], x)
        fine.loc[::2, c] = x  # the replayed samples are the cell's, bit for bit
    write_log(tmp_path / "scenarios" / "logs" / "fine.mf4", fine, units)
    replayed = _replayed(tmp_path, scenario_text("rc_turn", "logs/fine.mf4", "time", channel_lines(), "dt = 0.001"))
    want, got = _turn_metrics(run), _turn_metrics(replayed)
    assert float(((got - want).abs() / want.abs()).max()) <= 1e-9


def test_a_subset_of_wheels_is_scored_where_the_log_has_a_reference(simulated, tmp_path):
    from testbench.report import finish_run

    run, traces = simulated
    frame, units = cell_log(traces, wheels=("FL", "RR"), reference=("FL",))
    write_log(tmp_path / "scenarios" / "logs" / "two.csv", frame, units)
    replayed = _replayed(tmp_path, scenario_text("rc_turn", "logs/two.csv", "t", channel_lines(("FL", "RR"), ("FL",))))
    got = _turn_metrics(replayed)
    assert set(got.index.get_level_values("wheel")) == {"FL", "mean"}
    want = _turn_metrics(run)
    fl = got.xs("FL", level="wheel")
    assert float(((fl - want.xs("FL", level="wheel")).abs() / fl.abs()).max()) <= 1e-9
    tr = pd.read_parquet(replayed / "cells" / "rc_turn__noise" / "traces.parquet")
    assert np.isfinite(tr["fx_pio_model_RR"]).all() and tr["fx_true_RR"].isna().all()
    assert "fx_pio_model_FR" not in tr
    assert finish_run(replayed).index_html.is_file()


def test_a_log_without_reference_gives_estimates_without_metrics(simulated, tmp_path):
    from testbench.report import finish_run

    run, traces = simulated
    frame, units = cell_log(traces, reference=())
    write_log(tmp_path / "scenarios" / "logs" / "noref.parquet", frame, units)
    replayed = _replayed(tmp_path, scenario_text("rc_turn", "logs/noref.parquet", "t", channel_lines(reference=())))
    assert _turn_metrics(replayed).empty
    tr = pd.read_parquet(replayed / "cells" / "rc_turn__clean" / "traces.parquet")
    ref = pd.read_parquet(run / "cells" / "rc_turn__clean" / "traces.parquet")
    for w in WHEELS:
        np.testing.assert_array_equal(tr[f"fx_kalman_{w}"], ref[f"fx_kalman_{w}"])
    outcome = finish_run(replayed)
    assert outcome.index_html.is_file() and not outcome.failed_cells


# ---------------------------------------------------------------------------- bad logs
@pytest.fixture()
def good(simulated):
    return cell_log(simulated[1])


def _error(tmp_path: Path, frame: pd.DataFrame | None, units: dict, suffix: str = ".csv", **scenario: str) -> str:
    """The message of the ScenarioError of the scenario ``bad`` over ``logs/log<suffix>``,
    written from ``frame`` and ``units`` (no file for None); ``scenario``: the keywords of
    :func:`scenario_text` (``time``, ``channels``, ``extra``)."""
    if frame is not None:
        write_log(tmp_path / "logs" / f"log{suffix}", frame, units)
    path = tmp_path / "bad.toml"
    path.write_text(scenario_text("bad", f"logs/log{suffix}", **scenario))
    with pytest.raises(ScenarioError) as err:
        parse_scenario(path)
    return str(err.value)


def test_a_misspelt_channel_is_named_with_its_close_matches(tmp_path, good):
    frame, units = good
    msg = _error(tmp_path, frame.rename(columns={"i_RL": "i_RL_meas"}), units)
    assert "no channel 'i_RL' (did you mean " in msg and "'i_RL_meas'" in msg.split("did you mean")[1]
    assert "log.csv" in msg


def test_a_missing_channel_is_named(tmp_path, good):
    frame, units = good
    msg = _error(tmp_path, frame.drop(columns=["Fx_FR"]), units)
    assert "no channel 'Fx_FR'" in msg


def test_time_that_goes_back_is_refused(tmp_path, good):
    frame, units = good
    t = frame["t"].to_numpy().copy()
    t[100], t[101] = t[101], t[100]
    msg = _error(tmp_path, frame.assign(t=t), units)
    assert "time channel 't' is not increasing: sample 101" in msg


def test_irregular_time_is_refused(tmp_path, good):
    frame, units = good
    t = frame["t"].to_numpy().copy()
    t[200:] += 0.0004
    msg = _error(tmp_path, frame.assign(t=t), units)
    assert "time channel 't' is irregular" in msg and "0.0014 s" in msg


def test_a_nan_gap_is_refused_with_its_channel_and_time(tmp_path, good):
    frame, units = good
    w = frame["w_FR"].to_numpy().copy()
    w[150:160] = np.nan
    msg = _error(tmp_path, frame.assign(w_FR=w), units, ".mf4", time="time")
    assert "channel 'w_FR' (w_FR) has 10 NaN or infinite sample(s) in 1 gap(s), the first at t = 0.15 s" in msg


@pytest.mark.parametrize("dt", ["dt = 0.0015", "dt = 0.0005"])
def test_a_sample_time_that_does_not_fit_the_log_is_refused(tmp_path, good, dt):
    frame, units = good
    msg = _error(tmp_path, frame, units, extra=dt)
    assert "does not fit the log's sample time 0.001 s" in msg


@pytest.mark.parametrize("suffix, time", [(".mf4", "time"), (".csv", "t"), (".parquet", "t")])
def test_a_unit_that_does_not_match_is_refused(tmp_path, good, suffix, time):
    frame, units = good
    msg = _error(tmp_path, frame, dict(units, w_RL="rpm"), suffix, time=time)
    assert "channel 'w_RL' (w_RL) has unit 'rpm'; expected rad/s" in msg


def test_a_declared_unit_converts_with_its_scale_and_is_checked(tmp_path, good):
    frame, units = good
    rpm = frame.assign(w_FL=frame["w_FL"] * 60 / (2 * np.pi))
    lines = channel_lines().replace(
        'w_FL = "w_FL"', 'w_FL = { channel = "w_FL", scale = 0.10471975511965977, unit = "rpm" }'
    )
    write_log(tmp_path / "logs" / "log.mf4", rpm, dict(units, w_FL="rpm"))
    path = tmp_path / "ok.toml"
    path.write_text(scenario_text("ok", "logs/log.mf4", "time", lines))
    scen = parse_scenario(path)
    np.testing.assert_allclose(scen.recorded.arrays()["w_FL"], frame["w_FL"], rtol=1e-14)
    msg = _error(tmp_path, rpm, dict(units, w_FL="1/min"), ".mf4", channels=lines, time="time")
    assert "has unit '1/min' in the file, not the 'rpm' its entry declares" in msg


@pytest.mark.parametrize(
    "suffix, content",
    [(".mf4", b"not an MDF file at all" * 10), (".parquet", b"PAR1 broken"), (".csv", b"\x00\x01\x02")],
)
def test_an_unreadable_file_is_named(tmp_path, suffix, content):
    (tmp_path / "logs").mkdir()
    (tmp_path / "logs" / f"log{suffix}").write_bytes(content)
    msg = _error(tmp_path, None, {}, suffix)
    assert f"log{suffix}" in msg and ("cannot read" in msg or "no channel" in msg), msg


def test_a_missing_file_or_unknown_format_is_named(tmp_path, good):
    msg = _error(tmp_path, None, {}, ".csv")
    assert "the log file does not exist" in msg
    msg = _error(tmp_path, None, {}, ".txt")
    assert "unknown log format '.txt'" in msg


@pytest.mark.parametrize(
    "channels, words",
    [
        ('U_FX = "U_FL"\n', "[recorded.channels].U_FX: unknown testbench signal (did you mean 'U_F"),
        ('U_FL = "U_FL"\nw_FL = "w_FL"\n', "wheel FL needs U_FL, i_FL and w_FL; missing ['i_FL']"),
        (
            'U_FL = { chan = "U_FL" }\n',
            "[recorded.channels.U_FL]: unknown key 'chan'; valid keys: ['channel', 'scale', 'unit']",
        ),
        ("U_FL = 3\n", "[recorded.channels].U_FL: expected a channel name or"),
    ],
)
def test_the_channel_table_is_checked(tmp_path, good, channels, words):
    frame, units = good
    assert words in _error(tmp_path, frame, units, channels=channels)


def test_a_bad_log_stops_the_campaign_before_the_first_cell(tmp_path, good):
    frame, units = good
    tiny_scenarios.write_scenarios(tmp_path, {"rc_ident": tiny_scenarios.identification("rc_ident")})
    write_log(tmp_path / "scenarios" / "logs" / "turn.csv", frame.rename(columns={"U_FL": "Ufl"}), units)
    (tmp_path / "scenarios" / "rc_turn.toml").write_text(
        scenario_text("rc_turn", "logs/turn.csv", "t", channel_lines())
    )
    (tmp_path / "c.toml").write_text(textwrap.dedent(CONFIG))
    with pytest.raises(ConfigError, match=r"turn.csv: no channel 'U_FL'"):
        load_config(tmp_path / "c.toml")


# ------------------------------------------------------- runs, and a log as identification run
DYNO_CONFIG = _config("rc_dyno")
DYNO = tiny_scenarios.dynamometer("rc_dyno", ((0.18, 0.4), (0.12, 0.3)))


def _dyno_log_scenario(name: str, file: str, seed: int, role: str, refs: str) -> str:
    return textwrap.dedent(f"""
        [scenario]
        name = "{name}"
        kind = "recorded"
        plant = "ChassisDynamometer"
        score_from = 0.2
        seed = {seed}
        eig_every = 20
        [plant_parameters]
        Jroller = 10.0
        [recorded]
        file = "{file}"
        time = "time"
        role = "{role}"
        [recorded.channels]
        U_FL = "U"
        i_FL = "i"
        w_FL = "w"
        fx_ref_FL = "Fx"
        R_FL = "R"
        run = "run"
        [disturbance_reference]
    """) + textwrap.dedent(refs)


def _dyno_log(traces: pd.DataFrame, force: str) -> tuple[pd.DataFrame, dict[str, str]]:
    frame = pd.DataFrame(
        {
            "t": traces["t"],
            "U": traces["U_FL"],
            "i": traces["i_FL"],
            "w": traces["w_FL"],
            "Fx": traces[force],
            "R": traces["R_FL"],
            "run": traces["segment"].astype(float),
        }
    )
    return frame, {"U": "V", "i": "A", "w": "rad/s", "Fx": "N", "R": "Ohm"}


@pytest.fixture(scope="module")
def dyno_sim(tmp_path_factory):
    root = tmp_path_factory.mktemp("recorded_dyno")
    tiny_scenarios.write_scenarios(root, {"rc_ident": tiny_scenarios.identification("rc_ident"), "rc_dyno": DYNO})
    (root / "c.toml").write_text(textwrap.dedent(DYNO_CONFIG))
    return run_campaign(load_config(root / "c.toml"), reports_dir=root / "reports", jobs=1, progress=False)


def _all_metrics(run: Path) -> pd.Series:
    m = pd.read_csv(run / "metrics.csv")
    return m.set_index(["manoeuvre", "case", "method", "wheel", "metric"]).value.sort_index()


def _run_with(root: Path, scenarios: dict[str, str]) -> Path:
    tiny_scenarios.write_scenarios(root, scenarios)
    (root / "c.toml").write_text(textwrap.dedent(DYNO_CONFIG))
    return run_campaign(load_config(root / "c.toml"), reports_dir=root / "reports", jobs=1, progress=False)


def test_a_log_of_several_runs_replays_run_by_run(dyno_sim, tmp_path):
    traces = pd.read_parquet(dyno_sim / "cells" / "rc_dyno__clean" / "traces.parquet")
    frame, units = _dyno_log(traces, "fx_true_FL")
    write_log(tmp_path / "scenarios" / "logs" / "dyno.mf4", frame, units)
    replayed = _run_with(
        tmp_path,
        {
            "rc_ident": tiny_scenarios.identification("rc_ident"),
            "rc_dyno": _dyno_log_scenario(
                "rc_dyno", "logs/dyno.mf4", 22, "validation", "U = 60.0\ni = 40.0\nw = 60.0\n"
            ),
        },
    )
    want, got = _all_metrics(dyno_sim), _all_metrics(replayed)
    assert list(got.index) == list(want.index)
    assert float(((got - want).abs() / want.abs()).max()) <= 1e-9
    tr = pd.read_parquet(replayed / "cells" / "rc_dyno__noise" / "traces.parquet")
    assert tr["segment"].tolist() == traces["segment"].tolist()


def test_a_dynamometer_log_serves_as_the_identification_run(dyno_sim, tmp_path):
    from testbench.rundir import read_tuning

    traces = pd.read_parquet(dyno_sim / "cells" / "rc_ident__clean" / "traces.parquet")
    frame, units = _dyno_log(traces, "fx_meas_FL")  # the force the identifiers were given
    write_log(tmp_path / "scenarios" / "logs" / "ident.mf4", frame, units)
    replayed = _run_with(
        tmp_path,
        {
            "rc_ident": _dyno_log_scenario(
                "rc_ident", "logs/ident.mf4", 11, "identification", "U = 60.0\ni = 40.0\nw = 60.0\nFx = 100.0\n"
            ),
            "rc_dyno": DYNO,
        },
    )
    want, got = _all_metrics(dyno_sim), _all_metrics(replayed)
    assert list(got.index) == list(want.index)  # eig_err of the identification cells included
    assert "eig_err" in set(got.index.get_level_values("metric"))
    assert float(((got - want).abs() / want.abs()).max()) <= 1e-9
    for case in ("clean", "noise", "interference"):
        a = read_tuning(dyno_sim, f"rc_ident__{case}").methods
        b = read_tuning(replayed, f"rc_ident__{case}").methods
        assert a and {m: t.scores for m, t in a.items()} == {m: t.scores for m, t in b.items()}


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda t: t.replace('run = "run"\n', ""), "an identification log needs >= 2 runs"),
        (lambda t: t.replace('fx_ref_FL = "Fx"\n', ""), "needs the measured force fx_ref_FL"),
        (
            lambda t: t.replace("Fx = 100.0\n", ""),
            "[disturbance_reference]: missing required key 'Fx' (reference level r_c of the measured force [N], "
            "needed here)",
        ),
        (
            lambda t: t.replace('plant = "ChassisDynamometer"', 'plant = "Vehicle4WIDEV"'),
            "an identification log is a dynamometer run",
        ),
        (lambda t: t.replace('role = "identification"', 'role = "training"'), "[recorded].role: expected one of"),
    ],
)
def test_an_identification_log_is_checked(dyno_sim, tmp_path, edit, words):
    traces = pd.read_parquet(dyno_sim / "cells" / "rc_ident__clean" / "traces.parquet")
    frame, units = _dyno_log(traces, "fx_meas_FL")
    write_log(tmp_path / "logs" / "ident.mf4", frame, units)
    path = tmp_path / "ident.toml"
    path.write_text(
        edit(
            _dyno_log_scenario(
                "ident", "logs/ident.mf4", 11, "identification", "U = 60.0\ni = 40.0\nw = 60.0\nFx = 100.0\n"
            )
        )
    )
    with pytest.raises(ScenarioError) as err:
        parse_scenario(path)
    assert words in str(err.value), str(err.value)


def test_fxbench_run_refuses_a_bad_log_before_the_first_cell(tmp_path, good, capsys):
    from testbench.cli import main as fxbench

    frame, units = good
    t = frame["t"].to_numpy().copy()
    t[300:] += 0.0004
    tiny_scenarios.write_scenarios(tmp_path, {"rc_ident": tiny_scenarios.identification("rc_ident")})
    write_log(tmp_path / "scenarios" / "logs" / "turn.mf4", frame.assign(t=t), units)
    (tmp_path / "scenarios" / "rc_turn.toml").write_text(
        scenario_text("rc_turn", "logs/turn.mf4", "time", channel_lines())
    )
    (tmp_path / "c.toml").write_text(textwrap.dedent(CONFIG))
    code = fxbench(["run", str(tmp_path / "c.toml"), "--reports-dir", str(tmp_path / "reports"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "turn.mf4" in err and "is irregular" in err, err
    assert not (tmp_path / "reports").exists() or not any((tmp_path / "reports").iterdir())


def test_the_recorded_table_is_checked_with_the_rest_of_the_file(tmp_path):
    """[recorded] is declared in the file's schema: its problems come with the other tables' (the
    log is read once they pass), and a missing one is named."""
    path = tmp_path / "both.toml"
    text = scenario_text("both", "logs/none.csv", "time", channel_lines()).replace("seed = 33", "seed = -1")
    path.write_text(text.replace('file = "logs/none.csv"\n', ""))
    with pytest.raises(ScenarioError) as err:
        parse_scenario(path)
    assert str(err.value).splitlines()[1:] == [
        f"  {path} [scenario].seed: expected an integer >= 0, got -1 (the base seed)",
        f"  {path} [recorded]: missing required key 'file' (the log file, relative to the scenario file)",
    ]
    good = scenario_text("both", "logs/none.csv", "time", channel_lines())
    path.write_text(good[: good.index("[recorded]")] + good[good.index("[disturbance_reference]") :])
    with pytest.raises(ScenarioError) as err:
        parse_scenario(path)
    assert str(err.value).splitlines()[1:] == [
        f"  {path}: missing required key 'recorded' (of the log: file, time, channels)"
    ]
