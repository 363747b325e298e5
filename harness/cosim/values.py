"""One coercion of a value to an FMU variable's type, for the master and for SSP files.

What reaches an FMU through ctypes must fit its C type exactly, or ctypes changes it without a
word: an Integer (and an FMI 2.0 Enumeration) must be in int32 range (``4294967301`` would
arrive as ``5``), an FMI 3.0 Int8 ... UInt64 (and Enumeration, an Int64) in its own range, a
Float32 within the range of a float, a Boolean is ``True``/``False`` or the integers 0 and 1, a String holds no
NUL (C would cut it there) and is valid UTF-8. Two sets of rules differ in what may be stored,
not in how a value is read: :data:`FMU_VALUES` (set on an instance: a Real must be finite, an
FMU input or parameter that is NaN or infinite has no meaning) and :data:`SSP_VALUES` (written
to or read from an SSP file: NaN and infinities are valid ``xs:double``, and a String must hold
only characters XML can store).
"""
from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass
from typing import Any, Sequence, Union

import numpy as np

__all__ = ["FMU_VALUES", "SSP_VALUES", "Value", "ValueRules", "coerce", "integer_range"]

Value = Union[float, int, bool, str]

_XML_INVALID = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")
# bits and signedness of the integer types (FMI 2.0: Integer; FMI 3.0: Int8 ... UInt64)
_INTEGER = {"Integer": (32, True), "Int8": (8, True), "UInt8": (8, False), "Int16": (16, True),
            "UInt16": (16, False), "Int32": (32, True), "UInt32": (32, False), "Int64": (64, True),
            "UInt64": (64, False)}
_ENUMERATION = {"2.0": "Integer", "3.0": "Int64"}  # what an Enumeration's value is
_FLOAT32_MAX = float(np.finfo(np.float32).max)


@dataclass(frozen=True)
class ValueRules:
    """What a coerced value may be beyond fitting its type.

    Parameters
    ----------
    finite_reals : bool
        Refuse NaN and infinite Reals.
    xml_text : bool
        Refuse Strings with characters XML 1.0 cannot store.
    """

    finite_reals: bool = True
    xml_text: bool = False


FMU_VALUES = ValueRules()
"""Values set on an FMU instance (start values, events)."""

SSP_VALUES = ValueRules(finite_reals=False, xml_text=True)
"""Values stored in SSP files (``ssv:Real`` allows ``NaN``/``INF``; the file is XML)."""


def integer_range(type_: str, version: str = "2.0") -> tuple[int, int, int]:
    """``(bits, lowest, highest)`` of an integer FMI type (FMI 2.0 Integer: 32 bits, signed).

    Examples
    --------
    >>> integer_range("UInt8"), integer_range("Enumeration", "3.0")[0]
    ((8, 0, 255), 64)
    """
    bits, signed = _INTEGER[_ENUMERATION.get(version, "Integer") if type_ == "Enumeration" else type_]
    return (bits, -(2 ** (bits - 1)), 2 ** (bits - 1) - 1) if signed else (bits, 0, 2 ** bits - 1)


def coerce(value: Any, type_: str, rules: ValueRules = FMU_VALUES, version: str = "2.0",
           items: Sequence[tuple[str, int]] = ()) -> Value:
    """``value`` as the Python value FMI type ``type_`` takes; ValueError saying why it does not fit.

    Parameters
    ----------
    value : object
        A number, bool or string (numpy scalars too).
    type_ : str
        The variable's FMI type: FMI 2.0 ``Real``, ``Integer``; FMI 3.0 ``Float64``, ``Float32``,
        ``Int8`` ... ``UInt64``; ``Enumeration``, ``Boolean``, ``String`` of both.
    rules : ValueRules
        :data:`FMU_VALUES` or :data:`SSP_VALUES`.
    version : str
        The FMI version of the variable ("2.0", "3.0"): an Enumeration is 32 or 64 bits.
    items : sequence of (str, int)
        An Enumeration's items (name, value), from its declared type: a name given as a string
        is sent as its value, so a scenario may name a choice as it names it to a Python FMU.

    Returns
    -------
    float, int, bool or str

    Raises
    ------
    ValueError
        The value is not of the type, out of its range, or breaks ``rules``; the message quotes it.

    Examples
    --------
    >>> coerce(3, "Real"), coerce(2.0, "Integer"), coerce(1, "Boolean")
    (3.0, 2, True)
    >>> coerce("white_noise", "Enumeration", items=[("zero", 1), ("white_noise", 2)])
    2
    >>> coerce(2**32 + 5, "Integer")
    Traceback (most recent call last):
    ...
    ValueError: the Integer value 4294967301 does not fit in 32 bits: it is outside the 32-bit range [-2147483648, 2147483647] of FMI 2.0
    """
    if type_ in ("Real", "Float64", "Float32"):
        return _real(value, type_, rules)
    if type_ == "Enumeration" and isinstance(value, str):
        return _item(value, items)
    if type_ in _INTEGER or type_ == "Enumeration":
        return _integer(value, type_, version)
    if type_ == "Boolean":
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
        if isinstance(value, numbers.Integral) and value in (0, 1):
            return bool(value)
        raise ValueError(f"expected a Boolean (true, false, 0 or 1), got {value!r}")
    if type_ == "String":
        return _string(value, rules)
    raise ValueError(f"variables of type {type_} are not supported")


def _real(value: Any, type_: str, rules: ValueRules) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(f"expected {_an(type_)} (number), got {value!r}")
    try:
        number = float(value)
    except OverflowError:
        raise ValueError(f"the {type_} {value!r} is beyond the range of a double") from None
    if rules.finite_reals and not math.isfinite(number):
        raise ValueError(f"expected a finite {type_}, got {value!r}")
    if type_ == "Float32" and math.isfinite(number) and abs(number) > _FLOAT32_MAX:
        raise ValueError(f"the Float32 {value!r} is beyond the range of a float (|x| <= {_FLOAT32_MAX!r})")
    return number


def _an(word: str) -> str:
    return f"an {word}" if word[0] in "AEIOU" and not word.startswith("UInt") else f"a {word}"


def _item(name: str, items: Sequence[tuple[str, int]]) -> int:
    for item, number in items:
        if item == name:
            return int(number)
    if not items:
        raise ValueError(f"expected an Enumeration value (an integer), got {name!r}: the FMU declares no "
                         f"item names for it")
    raise ValueError(f"{name!r} is not an item of this Enumeration; its items are "
                     f"{', '.join(repr(i) for i, _ in items)}")


def _integer(value: Any, type_: str, version: str) -> int:
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"expected {_an(type_)}, got {value!r}")
    if isinstance(value, numbers.Integral):
        number = int(value)
    elif isinstance(value, numbers.Real) and math.isfinite(value) and float(value).is_integer():
        number = int(value)
    else:
        raise ValueError(f"expected {_an(type_)}, got {value!r}")
    bits, low, high = integer_range(type_, version)
    if not low <= number <= high:
        raise ValueError(f"the {type_} value {number} does not fit in {bits} bits: it is outside the "
                         f"{bits}-bit range [{low}, {high}] of FMI {version}")
    return number


def _string(value: Any, rules: ValueRules) -> str:
    if not isinstance(value, str):
        raise ValueError(f"expected a String, got {value!r}")
    if "\x00" in value:
        raise ValueError(f"the String {value!r} holds a NUL character, where C would cut it")
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        raise ValueError(f"the String {value!r} is not valid Unicode (it cannot be UTF-8)") from None
    if rules.xml_text and _XML_INVALID.search(value):
        raise ValueError(f"the String {value!r} holds characters XML cannot store")
    return value
