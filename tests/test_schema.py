"""The declarative schema layer (testbench.schema): every problem at once, the file and the
dotted key named, close matches for misspellings, unit and range in the message."""

from __future__ import annotations

from typing import Annotated, Any, Literal

import pytest
from pydantic import AfterValidator, Field, model_validator

from testbench.schema import (
    Problems,
    Table,
    check,
    choice,
    close_matches,
    distinct,
    exactly_one,
    existing_path,
    matching,
    nonzero,
    quantity,
    raise_problems,
    retired,
    shorthand,
    unknown,
    validated,
)


class _Inner(Table):
    spike_rate: float = quantity(10.0, unit="1/s", ge=0, help="spikes per second")


class _Head(Table):
    name: str = quantity(..., help="the scenario's name")
    dt: float = quantity(1e-3, unit="s", gt=0, help="sample time")
    repeats: int = quantity(1, ge=1, le=1000)
    level: float = quantity(0.05, ge=0, lt=1)
    solver: Literal["cs", "cvode"] = "cs"
    cases: list[Annotated[str, choice(["clean", "noise"], "case")]] = ["clean"]


class _File(Table):
    head: _Head
    inner: _Inner = _Inner()


def _problems(data):
    problems: list[str] = []
    assert check(_File, data, "f.toml", problems) is None
    return problems


def test_every_problem_of_a_file_is_reported_at_once_with_its_dotted_key():
    data = {
        "head": {"dt": -1.0, "repeats": 0, "level": 1.0, "solver": "rk", "cases": ["rain", 3], "nmae": "x"},
        "inner": {"spike_rat": 1.0},
        "haed": {},
    }
    assert sorted(_problems(data)) == sorted(
        [
            "f.toml [head]: missing required key 'name' (the scenario's name)",
            "f.toml [head].dt: expected a number > 0 s, got -1.0 (sample time)",
            "f.toml [head].repeats: expected an integer in 1..1000, got 0",
            "f.toml [head].level: expected a number in [0, 1), got 1.0",
            "f.toml [head].solver: expected one of ['cs', 'cvode'], got 'rk'",
            "f.toml [head].cases[0]: unknown case 'rain'; valid cases: ['clean', 'noise']",
            "f.toml [head].cases[1]: expected str, got 3",
            "f.toml [head]: unknown key 'nmae'; valid keys: ['cases', 'dt', 'level', 'name', 'repeats', "
            "'solver'] (did you mean 'name'?)",
            "f.toml [inner]: unknown key 'spike_rat'; valid keys: ['spike_rate'] (did you mean 'spike_rate'?)",
            "f.toml: unknown table [haed]; valid tables: ['head', 'inner'] (did you mean 'head'?)",
        ]
    )


def test_nothing_is_converted_and_non_finite_numbers_are_refused():
    head = {"name": "a"}
    assert _problems({"head": dict(head, repeats=True)}) == ["f.toml [head].repeats: expected int, got True"]
    assert _problems({"head": dict(head, repeats=2.5)}) == ["f.toml [head].repeats: expected int, got 2.5"]
    assert _problems({"head": dict(head, dt="1")}) == ["f.toml [head].dt: expected float, got '1' (sample time)"]
    assert _problems({"head": dict(head, dt=float("inf"))}) == [
        "f.toml [head].dt: expected a finite number > 0 s, got inf (sample time)"
    ]
    assert _problems({"head": 3}) == ["f.toml [head]: must be a table, got 3"]


def test_a_valid_table_gives_its_values_and_the_defaults():
    got = check(_File, {"head": {"name": "a", "repeats": 3, "dt": 1}}, "f.toml", [])
    assert got is not None and (got.head.repeats, got.head.dt, got.inner.spike_rate) == (3, 1.0, 10.0)
    assert isinstance(got.head.dt, float)


def test_an_array_of_tables_is_named_by_index_without_brackets():
    problems: list[str] = []
    check(_Inner, {"spike_rate": -1}, "c.toml:", problems, root="criteria[2]", tables=False)
    assert problems == ["c.toml: criteria[2].spike_rate: expected a number >= 0 1/s, got -1 (spikes per second)"]


def test_close_matches_ignore_case_and_give_nothing_for_a_stranger():
    assert close_matches("Seeds", ["seed", "solver", "budget"]) == ["seed"]
    assert close_matches("zzz", ["seed", "solver"]) == []


def test_close_matches_by_part_add_the_names_that_hold_it_or_begin_it():
    names = ["U", "i", "w", "Fx", "drive.omega"]
    assert close_matches("w_FL", names) == []  # too far for difflib alone
    assert close_matches("w_FL", names, parts=True) == ["w"]  # a per-wheel name of a one-wheel signal
    assert close_matches("omega", names, parts=True) == ["drive.omega"]
    assert close_matches("W", [*names, "w_ref", "w_max"], n=2, parts=True) == ["w", "w_ref"]  # at most n


def test_a_dataclass_table_takes_the_fields_and_leaves_the_defaults_to_the_dataclass():
    import dataclasses

    from testbench.schema import dataclass_table

    @dataclasses.dataclass(frozen=True)
    class Spec:
        teeth: int
        gain: float = 2.0
        split: tuple[float, float] = (0.5, 0.5)

    table = dataclass_table(Spec)
    problems: list[str] = []
    got = check(table, {"teeth": 3, "split": [0.25, 0.75]}, "s.toml", problems, root="spec")
    assert problems == [] and got is not None
    assert Spec(**got.model_dump(exclude_unset=True)) == Spec(teeth=3, split=[0.25, 0.75])
    check(table, {"gain": "high", "tooth": 3}, "s.toml", problems, root="spec", hint=" (no such key here)")
    assert sorted(problems) == sorted(
        [
            "s.toml [spec]: missing required key 'teeth'",
            "s.toml [spec]: unknown key 'tooth'; valid keys: ['gain', 'split', 'teeth'] (did you mean 'teeth'?)"
            " (no such key here)",
            "s.toml [spec].gain: expected float, got 'high'",
        ]
    )


def test_an_array_of_tables_of_a_file_is_numbered_from_one():
    class _Run(Table):
        duration: float = quantity(..., unit="s", gt=0)

    class _Runs(Table):
        segments: list[_Run] = []

    problems: list[str] = []
    check(_Runs, {"segments": [{"duration": 1.0}, {"duration": -1.0}, 3]}, "d.toml", problems)
    assert problems == [
        "d.toml [[segments]] #2.duration: expected a number > 0 s, got -1.0",
        "d.toml [[segments]] #3: must be a table, got 3",
    ]


class _Plant(Table):
    fmu: Annotated[str, existing_path("FMU file")]
    signals: Annotated[str, existing_path("mapping file")] | None = None
    folder: Annotated[str, existing_path("folder", folder=True)] | None = None


class _Plants(Table):
    plants: dict[str, _Plant] = {}


def test_a_path_is_read_from_the_file_s_folder_and_a_missing_one_is_named(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "a.fmu").write_text("x")
    problems: list[str] = []
    got = check(_Plants, {"plants": {"X": {"fmu": "a.fmu", "folder": "."}}}, "f.toml", problems, base=tmp_path / "sub")
    assert problems == [] and got is not None
    assert got.plants["X"] == _Plant(fmu=str((tmp_path / "sub" / "a.fmu").resolve()), folder=str(tmp_path / "sub"))
    data = {"plants": {"X": {"fmu": "sub", "signals": "../b.toml", "folder": "a.fmu"}}}
    assert check(_Plants, data, "f.toml", problems, base=tmp_path / "sub") is None
    assert sorted(problems) == sorted(
        [
            f"f.toml [plants.X].fmu: FMU file {str(tmp_path / 'sub' / 'sub')!r} does not exist",
            f"f.toml [plants.X].signals: mapping file {str(tmp_path / 'b.toml')!r} does not exist",
            f"f.toml [plants.X].folder: folder {str(tmp_path / 'sub' / 'a.fmu')!r} does not exist",  # a file
        ]
    )


def test_without_a_base_a_path_is_read_from_the_working_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a.fmu").write_text("x")
    got = check(_Plant, {"fmu": "a.fmu"}, "f.toml", [])
    assert got is not None and got.fmu == str((tmp_path / "a.fmu").resolve())


def test_a_path_that_may_be_a_file_or_a_folder(tmp_path):
    class _Dirs(Table):
        dirs: list[Annotated[str, existing_path("scenario folder or file", folder=None)]] = []

    class _Campaign(Table):
        campaign: _Dirs

    (tmp_path / "s.toml").write_text("x")
    problems: list[str] = []
    got = check(_Campaign, {"campaign": {"dirs": [".", "s.toml"]}}, "c.toml", problems, base=tmp_path)
    assert problems == [] and got is not None
    assert got.campaign.dirs == [str(tmp_path), str(tmp_path / "s.toml")]
    check(_Campaign, {"campaign": {"dirs": [".", "nope"]}}, "c.toml", problems, base=tmp_path)
    missing = str(tmp_path / "nope")
    assert problems == [f"c.toml [campaign].dirs[1]: scenario folder or file {missing!r} does not exist"]


class _Tuning(Table):
    budget: int = 48
    grid: Annotated[Any, retired("grids are no longer read; give a range in [tuning.space]")] = Field(
        default=None, exclude=True
    )


def test_a_retired_key_is_refused_with_what_to_write_instead_and_is_no_valid_key():
    problems: list[str] = []
    check(_Tuning, {"grid": {"csir": {"window": [1, 2]}}, "budgt": 2}, "t.toml", problems)
    assert sorted(problems) == [
        "t.toml [grid]: grids are no longer read; give a range in [tuning.space]",
        "t.toml: unknown table [budgt]; valid tables: ['budget'] (did you mean 'budget'?)",
    ]
    assert check(_Tuning, {"budget": 3}, "t.toml", problems) == _Tuning(budget=3)
    assert "grid" not in _Tuning(budget=3).model_dump()


class _Run(Table):
    methods: list[str] = ["a", "b"]
    optional: list[str] = []
    extra: dict[str, dict[str, float]] = {}

    @model_validator(mode="after")
    def _across(self) -> _Run:
        Problems.raise_any(
            [(("optional",), f"{m!r} is not a method; its methods: {self.methods}") for m in self.optional]
            + [(("extra", k, "x"), "x must come with y") for k, v in self.extra.items() if "x" in v and "y" not in v]
        )
        return self


class _RunFile(Table):
    run: _Run = _Run()


def test_a_check_across_keys_names_each_problem_s_own_key():
    problems: list[str] = []
    data = {"run": {"optional": ["c", "d"], "extra": {"k": {"x": 1.0}, "j": {"x": 1.0, "y": 2.0}}}}
    assert check(_RunFile, data, "r.toml", problems) is None
    assert problems == [
        "r.toml [run].optional: 'c' is not a method; its methods: ['a', 'b']",
        "r.toml [run].optional: 'd' is not a method; its methods: ['a', 'b']",
        "r.toml [run.extra.k].x: x must come with y",
    ]
    assert check(_RunFile, {"run": {"optional": []}}, "r.toml", problems) == _RunFile()


def test_a_name_a_reader_knows_the_list_of_gets_the_message_of_a_choice():
    assert unknown("scenario", "jtrun", ["jturn", "sine_steer"]) == (
        "unknown scenario 'jtrun'; valid scenarios: ['jturn', 'sine_steer'] (did you mean 'jturn'?)"
    )


def test_a_distinct_list_names_what_it_lists_twice():
    class _Methods(Table):
        methods: Annotated[list[str], distinct("method")] = []

    problems: list[str] = []
    assert check(_Methods, {"methods": ["a", "b"]}, "m.toml", problems) == _Methods(methods=["a", "b"])
    check(_Methods, {"methods": ["a", "b", "a", "c", "b", "a"]}, "m.toml", problems)
    assert problems == ["m.toml methods: method 'a', 'b' are listed twice"]
    problems.clear()
    check(_Methods, {"methods": ["a", "a"]}, "m.toml", problems)
    assert problems == ["m.toml methods: method 'a' is listed twice"]


class _Bind(Table):
    variable: str
    scale: float = 1.0


class _Map(Table):
    inputs: dict[
        Annotated[str, matching(r"[A-Za-z_]\w*", "a signal name")],
        Annotated[_Bind, shorthand("variable", "a variable name or a table { variable = ... }")],
    ] = {}


def test_a_shorthand_string_stands_for_the_table_and_a_key_must_match_its_pattern():
    problems: list[str] = []
    got = check(_Map, {"inputs": {"U": "drive.v", "w": {"variable": "hub.w", "scale": 2.0}}}, "m.toml", problems)
    assert problems == [] and got is not None
    assert got.inputs == {"U": _Bind(variable="drive.v"), "w": _Bind(variable="hub.w", scale=2.0)}
    check(_Map, {"inputs": {"U": 3, "2w": "hub.w", "i": {"scale": 2.0}}}, "m.toml", problems)
    assert sorted(problems) == [
        "m.toml [inputs.i]: missing required key 'variable'",
        "m.toml [inputs].2w: expected a signal name, got '2w'",
        "m.toml [inputs].U: expected a variable name or a table { variable = ... }, got 3",
    ]


def test_validated_gives_the_table_or_raises_every_problem():
    assert validated(_File, {"head": {"name": "a"}}, "f.toml", ValueError, "invalid file").head.name == "a"
    with pytest.raises(KeyError) as err:
        validated(_File, {"head": {"dt": 0}, "haed": {}}, "f.toml", KeyError, "invalid file")
    assert err.value.args[0].splitlines() == [
        "invalid file:",
        "  f.toml [head]: missing required key 'name' (the scenario's name)",
        "  f.toml [head].dt: expected a number > 0 s, got 0 (sample time)",
        "  f.toml: unknown table [haed]; valid tables: ['head', 'inner'] (did you mean 'head'?)",
    ]


def test_a_number_inside_a_table_or_list_gets_its_own_unit_and_range():
    class _Factors(Table):
        factors: dict[str, Annotated[float, quantity(..., gt=0, help="a factor")]] = {}
        times: list[Annotated[float, quantity(..., unit="s", ge=0)]] = []

    class _File(Table):
        run: _Factors

    problems: list[str] = []
    got = check(_File, {"run": {"factors": {"a": 2, "b": 0.5}, "times": [0, 1.5]}}, "v.toml", problems)
    assert problems == [] and got is not None and got.run.factors == {"a": 2.0, "b": 0.5}
    check(_File, {"run": {"factors": {"a": 0, "b": "x"}, "times": [1.0, -1]}}, "v.toml", problems)
    assert problems == [
        "v.toml [run.factors].a: expected a number > 0, got 0 (a factor)",
        "v.toml [run.factors].b: expected float, got 'x' (a factor)",
        "v.toml [run].times[1]: expected a number >= 0 s, got -1",
    ]


def test_exactly_one_of_two_keys_names_both_with_their_help():
    class _Source(Table):
        class_: str | None = Field(None, alias="class", description="a module:attribute")
        entry_point: str | None = None
        _one = exactly_one("class_", "entry_point")

    problems: list[str] = []
    assert check(_Source, {"class": "m:X"}, "p.toml", problems) == _Source(**{"class": "m:X"})
    assert check(_Source, {"entry_point": "e"}, "p.toml", problems) == _Source(entry_point="e")
    check(_Source, {}, "p.toml", problems, root="plugin")
    check(_Source, {"class": "m:X", "entry_point": "e"}, "p.toml", problems, root="plugin")
    assert problems == ["p.toml [plugin]: give exactly one of 'class' (a module:attribute) and 'entry_point'"] * 2


def test_raise_problems_raises_all_of_them_or_nothing():
    raise_problems(ValueError, "invalid file", [])
    with pytest.raises(ValueError) as err:
        raise_problems(ValueError, "invalid file", ["a: one", "b: two"])
    assert str(err.value) == "invalid file:\n  a: one\n  b: two"


class _Scaled(Table):
    scale: Annotated[float, AfterValidator(nonzero)] = 1.0


def test_nonzero_refuses_zero_only():
    problems: list[str] = []
    assert check(_Scaled, {"scale": -0.5}, "m.toml", problems) == _Scaled(scale=-0.5)
    assert check(_Scaled, {"scale": 0}, "m.toml", problems, root="outputs.w") is None
    assert problems == ["m.toml [outputs.w].scale: expected a non-zero number, got 0"]
