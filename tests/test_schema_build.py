"""Objects built from checked tables, and keys a variant of a table refuses (testbench.schema)."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from testbench.schema import Table, built, check, given, quantity, read_as, refused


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
