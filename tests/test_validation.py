"""stablegrasp.validation.from_plain: plain data into typed dataclasses, or one UserError naming the key."""

from dataclasses import dataclass
from typing import Any

import pytest

from stablegrasp.errors import UserError
from stablegrasp.validation import from_plain


@dataclass(frozen=True)
class Inner:
    size_m: float
    count: int = 1


@dataclass(frozen=True)
class Outer:
    name: str
    inner: Inner
    pair: tuple[float, float] | None = None
    many: tuple[int, ...] = ()
    extra: dict[str, Any] | None = None
    flag: bool = False


def test_a_good_mapping_builds_with_defaults_and_conversions():
    built = from_plain(Outer, {"name": "a", "inner": {"size_m": 2}, "pair": [1, 2.5], "many": [3, 4],
                               "extra": {"anything": [1]}, "flag": True}, "f.yaml")
    assert built == Outer("a", Inner(2.0), (1.0, 2.5), (3, 4), {"anything": [1]}, True)
    assert isinstance(built.inner.size_m, float)
    assert from_plain(Outer, {"name": "b", "inner": {"size_m": 1.0}, "pair": None}, "f").pair is None


@pytest.mark.parametrize("raw, message", [
    ([], "f: expected a mapping, not list"),
    ({"name": "a"}, "f: missing setting 'inner'"),
    ({"name": "a", "inner": {"size_m": 1}, "colour": 3}, "f: unknown setting 'colour'"),
    ({"name": "a", "inner": {"size_m": float("nan")}}, "f: inner: size_m must be a finite number"),
    ({"name": "a", "inner": {"size_m": True}}, "f: inner: size_m must be float"),
    ({"name": "a", "inner": {"size_m": 1, "count": True}}, "f: inner: count must be int"),
    ({"name": "a", "inner": {"size_m": 1, "count": 1.5}}, "f: inner: count must be int"),
    ({"name": 3, "inner": {"size_m": 1}}, "f: name must be str"),
    ({"name": "a", "inner": {"size_m": 1}, "pair": [1, 2, 3]}, "f: pair must be a list of 2"),
    ({"name": "a", "inner": {"size_m": 1}, "many": [1, "x"]}, "f: many[1] must be int"),
    ({"name": "a", "inner": {"size_m": 1}, "extra": [1]}, "f: extra must be a mapping, not list"),
    ({"name": "a", "inner": None}, "f: inner: expected a mapping, not nothing"),
])
def test_a_bad_mapping_is_one_error_naming_the_key(raw, message):
    with pytest.raises(UserError) as error:
        from_plain(Outer, raw, "f")
    assert message in str(error.value) and "\n" not in str(error.value)
