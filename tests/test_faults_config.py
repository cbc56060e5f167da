"""Fault injection, configurations that cannot run: found before the first cell, and before a
run directory is made (``fxbench run`` exits 2 with the file, the key and what is valid).

Numbers out of range (timing, sizes, tuning points), plant files that are not what they claim
(not a zip, truncated, no model description, the wrong plant, a broken signal mapping, unknown
parameters), a malformed scheduler address, criteria naming what the campaign does not have.
"""

from __future__ import annotations

import re
import shutil
import zipfile
from pathlib import Path

import pytest
from campaign_toml import write_dyno_signal_map
from tiny_campaign import write_tiny_campaign

from testbench.campaign import CampaignError, ConfigError, load_config, run_campaign
from testbench.campaign.executors import ExecutorError, check_scheduler_address
from testbench.cli import main as cli_main
from testbench.exporter import ensure_fmu


def tiny(folder: Path, config: dict | None = None, scenarios: dict | None = None, extra: str = "") -> Path:
    """The tiny campaign of test_campaign with text replacements (``{old: new}``)."""
    path = write_tiny_campaign(folder, extra=extra)
    files = {path: config or {}}
    files |= {folder / "scenarios" / f"{name}.toml": reps for name, reps in (scenarios or {}).items()}
    for file, reps in files.items():
        text = file.read_text()
        for old, new in reps.items():
            assert old in text, (file, old)
            text = text.replace(old, new)
        file.write_text(text)
    return path


def refused(cfg_path: Path, tmp_path: Path, match: str, error=CampaignError) -> None:
    """The configuration loads (or not: ``error=ConfigError``) and the campaign refuses to
    start, with ``match`` in its message, before creating a run directory."""
    reports = tmp_path / "reports"
    with pytest.raises(error, match=match):
        run_campaign(load_config(cfg_path), reports_dir=reports, jobs=1, progress=False)
    assert not reports.exists() or not any(reports.iterdir())


# ------------------------------------------------------------------------ timing, emptiness
@pytest.mark.parametrize(
    "scen, old, new, match",
    [
        (
            "tiny_dyno",
            "score_from = 0.2",
            "score_from = 5.0",
            r"tiny_dyno\.toml \[scenario\]\.score_from: 5 s is after the last sample of the run \(0\.5 s\), at "
            r"0\.499 s: no sample would be scored; expected score_from <= 0\.499 s",
        ),
        (
            "tiny_ident",
            "score_from = 0.2",
            "score_from = 0.55",
            r"tiny_ident\.toml \[scenario\]\.score_from: 0\.55 s is after the last sample of run 2 \(0\.5 s\)",
        ),
        (
            "tiny_dyno",
            "dt = 0.001",
            "dt = 10.0",
            r"tiny_dyno\.toml \[scenario\]\.dt: 10 s leaves 0 sample\(s\) in the run \(0\.5 s\)",
        ),
        (
            "tiny_turn",
            "duration = 0.4",
            "duration = inf",
            r"tiny_turn\.toml \[scenario\]\.duration: expected a finite number > 0 s, got inf",
        ),
        (
            "tiny_turn",
            "w = 50.0\n",
            "w = 50.0\n[quick]\nduration = 0.05\n",
            r"score_from: 0\.1 s is after the last sample of the run \(0\.05 s\) with --quick \(\[quick\]\)",
        ),
        (
            "tiny_turn",
            "t0 = 0.1",
            "t0 = 100.0",
            r"tiny_turn\.toml \[steering\]\.t0: 100 s is not before the last sample of the run \(0\.4 s\), "
            r"at 0\.399 s: the step steering would never start",
        ),
    ],
    ids=[
        "score-from-past-end",
        "score-from-past-held-out-run",
        "dt-above-run",
        "duration-inf",
        "quick-too-short",
        "steering-after-the-end",
    ],
)
def test_scenario_timing_is_checked_when_it_is_read(tmp_path, scen, old, new, match):
    refused(tiny(tmp_path, scenarios={scen: {old: new}}), tmp_path, match, error=ConfigError)


@pytest.mark.parametrize(
    "key, old",
    [
        ("cases", 'cases = ["clean", "noise"]'),
    ],
)
def test_a_campaign_without_cells_is_a_user_error(tmp_path, capsys, key, old):
    cfg = tiny(tmp_path, config={old: f"{key} = []"})
    refused(
        cfg,
        tmp_path,
        rf"tiny\.toml \[campaign\]\.{key}: needs at least one entry \(the campaign "
        r"would run nothing\)",
    )
    code = cli_main(["run", str(cfg), "--no-progress", "--reports-dir", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and "needs at least one entry" in err


@pytest.mark.parametrize(
    "scen, old, new, match",
    [
        (
            "tiny_turn",
            "duration = 0.4",
            "duration = 1e9",
            r"tiny_turn\.toml \[scenario\]: a cell of 'tiny_turn' has 1,000,000,000,000 samples \(1e\+09 s at "
            r"dt = 0\.001 s\) and its traces would need [\d.]+ [TP]iB, more than this machine has",
        ),
        ("tiny_dyno", "duration = 0.5", "duration = 1e9", r"a cell of 'tiny_dyno' has 1,000,000,000,000 samples"),
    ],
    ids=["vehicle", "dyno-run"],
)
def test_a_run_that_no_memory_holds_is_refused_before_it_starts(tmp_path, scen, old, new, match):
    refused(tiny(tmp_path, scenarios={scen: {old: new}}), tmp_path, match)


def test_identified_methods_need_the_identification_sample_time(tmp_path):
    refused(
        tiny(tmp_path, scenarios={"tiny_dyno": {"dt = 0.001": "dt = 0.002"}}),
        tmp_path,
        r"tiny_dyno\.toml \[scenario\]\.dt: 0\.002 s differs from the identification scenario's "
        r"0\.001 s .* the identified methods \['csir'\] run at the sample time they were identified at",
    )


# ------------------------------------------------------------------------------ tuning points
# both ends of every search space are built before the first cell (testbench.campaign.preflight)
W = "window = { low = 100, high = 200, integer = true }"


@pytest.mark.parametrize(
    "old, new, match",
    [
        (
            W,
            "window = { low = 1, high = 200, integer = true }",
            r"\[tuning\] csir, every knob at its low end \{'window': 1\}: window=1 is too small for block_rows=5",
        ),
        (
            "block_rows = 5",
            "block_rows = 1000000",
            r"\[tuning\] csir, every knob at its low end .*window=100 is too small",
        ),
        (
            W,
            "window = { low = 100, high = 10000000000, integer = true }",
            r"\[tuning\] csir, every knob at its high end .* window=10000000000 would need .* TiB of memory",
        ),
        (
            'fx_rate_std = { low = 1000.0, high = 8000.0, scale = "log" }',
            'fx_rate_std = { low = -1.0, high = 8000.0, scale = "linear" }',
            r"\[tuning\] kalman, every knob at its low end \{'fx_rate_std': -1\.0\}: "
            r"fx_rate_std must be finite and >= 0",
        ),
        (
            'pole_bandwidth = { low = 60.0, high = 120.0, scale = "log" }',
            'pole_bandwidth = { low = -60.0, high = 120.0, scale = "linear" }',
            r"\[tuning\] pio_model, every knob at its low end .*poles must have negative real parts",
        ),
        (
            "update_every = 10",
            'update_every = 10\nfx_alignment = "centre"',
            r"\[tuning\] csir, every knob at its low end "
            r".*fx_alignment must be one of \['zoh', 'midpoint'\], got 'centre'",
        ),
        (
            "update_every = 10",
            "update_every = 10\nkp_scale = 3.0",
            r"\[tuning\] csir, every knob at its low end .*kp_scale must be in \[0, 1\], got 3\.0",
        ),
    ],
    ids=[
        "window-1",
        "block-rows-huge",
        "window-terabytes",
        "kalman-negative-std",
        "poles-unstable",
        "fx-alignment",
        "kp-scale",
    ],
)
def test_every_tuning_point_is_built_before_the_first_cell(tmp_path, old, new, match):
    refused(tiny(tmp_path, config={old: new}), tmp_path, match)


# ------------------------------------------------------------------------------ plant files
def _fake_fmus(folder: Path) -> dict[str, Path]:
    real = Path(ensure_fmu("ChassisDynamometer"))
    data = real.read_bytes()
    out = {}
    out["text"] = folder / "text.fmu"
    out["text"].write_text("this is not a zip archive")
    out["truncated"] = folder / "truncated.fmu"
    out["truncated"].write_bytes(data[: len(data) // 2])
    out["no-description"] = folder / "nodesc.fmu"
    with zipfile.ZipFile(out["no-description"], "w") as z:
        z.writestr("resources/readme.txt", "x")
    out["bad-xml"] = folder / "badxml.fmu"
    with zipfile.ZipFile(out["bad-xml"], "w") as z:
        z.writestr("modelDescription.xml", "<<<not xml")
    out["vehicle"] = folder / "vehicle.fmu"
    shutil.copy(ensure_fmu("Vehicle4WIDEV"), out["vehicle"])
    return out


@pytest.mark.parametrize(
    "kind, match",
    [
        ("text", r"text\.fmu is not an FMU: not a zip archive"),
        ("truncated", r"truncated\.fmu is not an FMU: not a zip archive"),
        ("no-description", r"nodesc\.fmu is not an FMU: it has no modelDescription\.xml at its root"),
        ("bad-xml", r"badxml\.fmu: cannot parse modelDescription\.xml"),
        ("vehicle", r"FMU vehicle\.fmu \(Vehicle4WIDEV\): bad parameters: - unknown parameter 'Jroller'"),
    ],
)
def test_a_plant_fmu_that_is_not_the_plant_is_refused_before_the_run_directory(tmp_path, capsys, kind, match):
    fmu = _fake_fmus(tmp_path)[kind]
    cfg = tiny(tmp_path, extra=f'\n[plants.ChassisDynamometer]\nfmu = "{fmu.name}"\n')
    refused(cfg, tmp_path, r"scenario 'tiny_(ident|dyno)' \(.*\), plant ChassisDynamometer: .*" + match)
    code = cli_main(["run", str(cfg), "--no-progress", "--reports-dir", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and not (tmp_path / "r").exists()


def test_a_broken_signal_mapping_is_refused_before_the_run(tmp_path):
    (tmp_path / "m.toml").write_text("[[[")
    shutil.copy(ensure_fmu("ChassisDynamometer"), tmp_path / "c.fmu")
    cfg = tiny(tmp_path, extra='\n[plants.ChassisDynamometer]\nfmu = "c.fmu"\nsignals = "m.toml"\n')
    refused(cfg, tmp_path, r"plant ChassisDynamometer: .*m\.toml: not valid TOML")


def test_a_mapping_without_a_recorded_signal_is_refused_before_the_run(tmp_path):
    write_dyno_signal_map(tmp_path / "m.toml", without="Fx_sensor")
    shutil.copy(ensure_fmu("ChassisDynamometer"), tmp_path / "c.fmu")
    cfg = tiny(tmp_path, extra='\n[plants.ChassisDynamometer]\nfmu = "c.fmu"\nsignals = "m.toml"\n')
    refused(
        cfg,
        tmp_path,
        r"scenario 'tiny_ident' .*run 1: the plant has no output signal\(s\) "
        r"'Fx_sensor' that the loop records on identification runs",
    )


def test_an_unknown_plant_parameter_is_refused_before_the_run(tmp_path):
    cfg = tiny(tmp_path, scenarios={"tiny_dyno": {"Jroller = 10.0": "Jrollerx = 10.0"}})
    refused(
        cfg,
        tmp_path,
        r"scenario 'tiny_dyno' .*bad parameters: - unknown parameter 'Jrollerx'\. "
        r"Close matches: Jroller",
    )


@pytest.mark.parametrize(
    "text, name, value",
    [
        ("Jroller = -10.0", "Jroller", r"-10\.0"),
        ("Jroller = 0.0\nmotorL = -1e-3", "motorL", r"-0\.001"),
    ],
)
def test_a_physical_parameter_below_its_declared_bound_is_refused_before_the_run(tmp_path, text, name, value):
    # the Modelica sources declare min = 0 on masses, inertias, resistances, ...; the FMU carries
    # the bound, and the run refuses a value below it instead of simulating a negative inertia
    cfg = tiny(tmp_path, scenarios={"tiny_dyno": {"Jroller = 10.0": text}})
    refused(
        cfg,
        tmp_path,
        rf"scenario 'tiny_dyno' .*'{name}' = {value} is outside \[0, inf\] "
        r"\(the FMU's declared min/max\)",
    )


# --------------------------------------------------------------------------- scheduler address
@pytest.mark.parametrize(
    "address, match",
    [
        ("not an address", r"missing port number"),
        ("127.0.0.1", r"missing port number"),
        ("tcp://localhost:99999", r"port 99999 is not in 1\.\.65535"),
        ("tcp://:8786", r"no host name"),
        ("ftp://host:21", r"unknown scheme 'ftp'"),
    ],
)
def test_a_malformed_scheduler_address_is_refused_at_once(address, match):
    with pytest.raises(ExecutorError, match=rf"^--scheduler '{address}' is not a scheduler address \({match}"):
        check_scheduler_address(address)


def test_fxbench_run_with_a_malformed_scheduler_exits_2_in_one_line(tmp_path, capsys):
    code = cli_main(
        [
            "run",
            str(tiny(tmp_path)),
            "--scheduler",
            "not an address",
            "--no-progress",
            "--reports-dir",
            str(tmp_path / "r"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "expected [tcp://]HOST:PORT" in err


# ---------------------------------------------------------------------------------- criteria
@pytest.mark.parametrize(
    "criterion, match",
    [
        (
            'method = "cffsir"\nmanoeuvre = "tiny_dyno"\ncase = "clean"',
            r"criteria\[0\] method 'cffsir' is not in this campaign; its methods: \['csir', 'pio_model', 'kalman'\]",
        ),
        (
            'method = "csir"\nmanoeuvre = "jturn"\ncase = "clean"',
            r"criteria\[0\] manoeuvre 'jturn' is not in this campaign",
        ),
        ('method = "csir"\nmanoeuvre = "tiny_dyno"\ncase = "interference"', r"criteria\[0\] case 'interference'"),
    ],
)
def test_criteria_naming_what_the_campaign_lacks_are_refused_before_the_run(tmp_path, capsys, criterion, match):
    cfg = tiny(tmp_path, extra=f'\n[[criteria]]\nmetric = "nrmse_pct"\n{criterion}\nmax = 10.0\n')
    code = cli_main(["run", str(cfg), "--no-progress", "--reports-dir", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and not (tmp_path / "r").exists()
    assert re.search(match, err), err
