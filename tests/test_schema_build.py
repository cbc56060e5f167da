"""Objects built from checked tables, and keys a variant of a table refuses (testbench.schema)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import pytest

from testbench.schema import Table, built, check, check_ranges, given, quantity, ranged, read_as, refused


@dataclass(frozen=True)
class _Spec:
    teeth: int = 96
    split: tuple[float, ...] = (0.5, 0.5)

    def __post_init__(self) -> None:
        if abs(sum(self.split) - 1.0) > 1e-12:
            raise ValueError(f"split must sum to 1, got {list(self.split)}")


class _SpecTable(Table):
    teeth: int | None = quantity(None, ge=1, help="teeth per revolution")
    split: list[float] | None = None


class _File(Table):
    spec: built(_SpecTable, _Spec) = _Spec()  # type: ignore[valid-type]
    other: refused("no 'other' in this kind of file (it belongs to the other kind)") = None  # type: ignore[valid-type]


class _Error(ValueError):
    pass


def test_given_holds_the_keys_given_only_and_arrays_as_tuples():
    t = _SpecTable.model_validate({"split": [0.25, 0.75]})
    assert given(t) == {"split": (0.25, 0.75)}
    assert given(_SpecTable.model_validate({})) == {}


def test_a_built_table_is_the_object_and_its_checks_name_the_table():
    assert _File.model_validate({"spec": {"teeth": 3}}).spec == _Spec(teeth=3)
    assert _File.model_validate({}).spec == _Spec()
    problems: list[str] = []
    assert check(_File, {"spec": {"split": [0.5, 0.6]}}, "f.toml", problems) is None
    assert problems == ["f.toml [spec]: split must sum to 1, got [0.5, 0.6]"]
    problems.clear()
    check(_File, {"spec": {"teeth": 0, "tooth": 1}}, "f.toml", problems)
    assert sorted(problems) == [
        "f.toml [spec].teeth: expected an integer >= 1, got 0 (teeth per revolution)",
        "f.toml [spec]: unknown key 'tooth'; valid keys: ['split', 'teeth'] (did you mean 'teeth'?)",
    ]


def test_a_refused_key_gives_its_reason_and_absent_passes():
    problems: list[str] = []
    check(_File, {"other": {"a": 1}}, "f.toml", problems)
    assert problems == ["f.toml [other]: no 'other' in this kind of file (it belongs to the other kind)"]
    assert _File.model_validate({}).other is None


def test_read_as_raises_every_problem_or_what_the_object_refused():
    assert read_as(_SpecTable, _Spec, {"teeth": 4}, "[x]", _Error) == _Spec(teeth=4)
    with pytest.raises(_Error) as exc:
        read_as(_SpecTable, _Spec, {"teeth": "4", "split": "a"}, "[x]", _Error)
    assert (
        str(exc.value) == "[x].teeth: expected int, got '4' (teeth per revolution); [x].split: expected list, got 'a'"
    )
    with pytest.raises(_Error, match=r"^\[x\]: split must sum to 1, got \[1\.0, 1\.0\]$"):
        read_as(_SpecTable, _Spec, {"split": [1.0, 1.0]}, "[x]", _Error)


@dataclass(frozen=True)
class _Run:
    throttle: float = ranged(ge=0, le=1)
    duration: float = ranged(gt=0, unit="s")
    load: float | None = ranged(None, ge=0, unit="N m")
    t0: float = ranged(0.0, unit="s")

    def __post_init__(self) -> None:
        check_ranges(self, "run parameter", _Error)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(throttle=1.5, duration=1.0), "run parameter 'throttle' must be in [0, 1], got 1.5"),
        (dict(throttle=0.5, duration=0.0), "run parameter 'duration' must be > 0 s, got 0.0"),
        (dict(throttle=0.5, duration=math.inf), "run parameter 'duration' must be > 0 s, got inf"),
        (dict(throttle=0.5, duration=1.0, load=-1.0), "run parameter 'load' must be >= 0 N m, got -1.0"),
        (dict(throttle=0.5, duration=1.0, t0=math.nan), "run parameter 't0' must be a finite number, got nan"),
        (dict(throttle=True, duration=1.0), "run parameter 'throttle' must be in [0, 1], got True"),
        (dict(throttle=0.5, duration="1"), "run parameter 'duration' must be > 0 s, got '1'"),
        (
            dict(throttle=2.0, duration=-1.0, load=-3.0),
            "run parameter 'throttle' must be in [0, 1], got 2.0; run parameter 'duration' must be > 0 s, got -1.0; "
            "run parameter 'load' must be >= 0 N m, got -3.0",
        ),
    ],
)
def test_check_ranges_names_the_field_its_range_and_unit(kwargs, message):
    with pytest.raises(_Error) as exc:
        _Run(**kwargs)
    assert str(exc.value) == message


def test_ranged_fields_keep_their_defaults_and_take_any_real_number():
    run = _Run(throttle=np.float64(1.0), duration=np.int64(2))
    assert run.load is None and run.t0 == 0.0 and run.duration == 2
    assert [f.default for f in dataclasses.fields(_Run)][2:] == [None, 0.0]
    with pytest.raises(TypeError):
        _Run(throttle=0.5)  # type: ignore[call-arg]  # a ranged field without a default is required
