"""The schema kit of the input files: value types, the model decorator settings, and the
translation of a pydantic error into one :class:`~fcp_gait_ros.core.errors.FcpInputError`.

The configuration (:mod:`fcp_gait_ros.core.config`) and the scenarios
(:mod:`fcp_gait_ros.core.scenario`) are frozen *pydantic dataclasses*: real
:mod:`dataclasses` (``dataclasses.replace``, ``asdict``, ``fields`` and hashing work as
for any frozen dataclass) whose constructor validates.  A model is declared as::

    @dataclass(frozen=True, config=SCHEMA)
    class Landing:
        search_speed_mps: Annotated[Positive, doc("speed of the search [m/s]")]

and a new key is one such line (plus its value in the YAML file).  Unions of models
(terrain types) are discriminated by their ``type`` field (``Literal["stairs"]``).

Attribute reads stay as fast as on a plain frozen dataclass (``cfg.gait.*`` is read on the
controllers' hot path), measured on CPython 3.11:

* every field's constraint lives in its annotation, never in a default: a pydantic
  ``Field(...)`` given as a dataclass default stays on the class as an attribute and
  makes each read of that attribute on an instance about twice as slow (50 vs 22 ns);
* :func:`validate` returns a copy whose attributes are set one by one, as a dataclass
  ``__init__`` does: pydantic-core gives a validated instance a fresh ``__dict__`` that
  CPython cannot share between the instances of a class, and a read of
  ``cfg.gait.stance.load_gain_m`` then takes 20 ns instead of 13 ns.

Values are strict where YAML could hide a mistake: a number is an int or a float (an int
is taken as a float: 600 for 600.0) but not ``true`` or ``"600"``; an integer is not
``10.5``; a flag is ``true``/``false``, not 1.  Pure module (pydantic, no rclpy, no
pybullet).
"""
from __future__ import annotations

import dataclasses
import functools
import types
import typing
from collections.abc import Mapping
from typing import Annotated, Any, Literal, Union

from pydantic import BeforeValidator, ConfigDict, Field, Strict, TypeAdapter, ValidationError
from pydantic.fields import FieldInfo

from fcp_gait_ros.core.errors import FcpInputError, unknown_key_message

__all__ = ["SCHEMA", "Number", "Positive", "NonNegative", "Integer", "Flag", "Text", "vector",
           "doc", "KeyedError", "validate", "describe", "model_fields", "leaf_fields", "dotted"]

#: Settings of every model: unknown keys are errors; NaN and infinities are not numbers;
#: a validator is built when first used (a node process that reads no scenario builds
#: none for it; measured 60 ms less at import, 40 ms more at the first load_config).
SCHEMA = ConfigDict(extra="forbid", allow_inf_nan=False, defer_build=True)

Number = Annotated[float, Strict()]
Positive = Annotated[Number, Field(gt=0)]
NonNegative = Annotated[Number, Field(ge=0)]
Integer = Annotated[int, Strict()]
Flag = Annotated[bool, Strict()]
Text = Annotated[str, Strict()]

#: The field of a model that selects its member of a union (``terrain.type``).
TAG = "type"


def doc(text: str) -> Any:
    """The description of a key (``Annotated[Positive, doc("K_p of eq. (1)")]``); the ROS
    nodes declare it as the parameter's description."""
    return Field(description=text)


def vector(n: int, element: Any = Number) -> Any:
    """A list of exactly ``n`` values of type ``element``, held as a tuple."""
    def length(value: Any) -> Any:
        if not isinstance(value, (list, tuple)) or len(value) != n:
            raise ValueError(f"expected a list of {n} numbers, got {value!r}")
        return value
    return Annotated[tuple[(element,) * n], BeforeValidator(length)]


class KeyedError(ValueError):
    """Raised by a model's own check: ``key`` is dotted, relative to the model."""

    def __init__(self, key: str, message: str):
        self.key = key
        super().__init__(message)


# --------------------------------------------------------------------------- validation

@functools.cache
def _adapter(cls: type) -> TypeAdapter:
    return TypeAdapter(cls)


def validate(cls: type, data: Any, source: str, error: type[FcpInputError] = FcpInputError) -> Any:
    """``data`` (a mapping as read from YAML) validated into the model ``cls``.

    Raises ``error(source, key, message)`` for the first problem: an unknown key first,
    then a missing one, then the others in the order of the schema.
    """
    try:
        model = _adapter(cls).validate_python(data)
    except ValidationError as exc:
        problems = sorted(exc.errors(), key=lambda e: _PRIORITY.get(e["type"], 2))
        key, message = describe(cls, problems[0])
        raise error(source, key, message) from None
    return _rebuilt(model)


def _rebuilt(value: Any) -> Any:
    """``value`` with every model in it copied attribute by attribute (the module
    docstring says why): equal, of the same classes, with fast attribute reads."""
    if isinstance(value, tuple):
        return tuple(_rebuilt(v) for v in value)
    if not _is_model(type(value)):
        return value
    copy = object.__new__(type(value))
    for name, item in value.__dict__.items():
        object.__setattr__(copy, name, _rebuilt(item))
    return copy


_PRIORITY = {"unexpected_keyword_argument": 0, "extra_forbidden": 0, "missing": 1}
_EXPECTED = {"float_type": "a number", "float_parsing": "a number", "int_type": "an integer",
             "int_parsing": "an integer", "int_from_float": "an integer", "bool_type": "true or false",
             "bool_parsing": "true or false", "string_type": "a string", "tuple_type": "a list",
             "list_type": "a list", "dict_type": "a mapping", "model_attributes_type": "a mapping",
             "dataclass_type": "a mapping", "dataclass_exact_type": "a mapping"}
_BOUNDS = {"greater_than": ("gt", ">"), "greater_than_equal": ("ge", ">="),
           "less_than": ("lt", "<"), "less_than_equal": ("le", "<=")}


def describe(cls: type, err: Mapping[str, Any]) -> tuple[str, str]:
    """(dotted key, message) of one pydantic error of model ``cls``."""
    key, owner, annotation = _locate(cls, err["loc"])
    kind, value, ctx = err["type"], err.get("input"), err.get("ctx") or {}
    if kind in ("unexpected_keyword_argument", "extra_forbidden"):
        known = [dotted(key.rpartition(".")[0], name) for name, info in model_fields(owner).items()
                 if not info.exclude] if owner else []      # exclude=True: set by the loader, not a key of the file
        return key, unknown_key_message(key, known)
    if kind == "missing":
        return key, "missing key"
    if kind == "union_tag_not_found":
        return dotted(key, TAG), "missing key"
    if kind == "union_tag_invalid":
        expected = ctx.get("expected_tags", "").replace("'", "")
        return dotted(key, TAG), f"unknown type {ctx.get('tag')!r}; expected one of: {expected}"
    if kind == "value_error":
        raised = ctx.get("error")
        if isinstance(raised, KeyedError):
            return dotted(key, raised.key), str(raised)
        return key, str(raised)
    if kind in _EXPECTED:
        return key, f"expected {_EXPECTED[kind]}, got {value!r}"
    if kind in _BOUNDS:
        name, sign = _BOUNDS[kind]
        return key, f"must be {sign} {ctx[name]:g}, got {value!r}"
    if kind == "finite_number":
        return key, f"must be finite, got {value!r}"
    if kind == "literal_error" and typing.get_origin(annotation) is Literal:
        choices = ", ".join(str(c) for c in typing.get_args(annotation))
        return key, f"must be one of {choices}; got {value!r}"
    return key, f"{err['msg']}, got {value!r}"


def _locate(cls: type, loc: tuple) -> tuple[str, type | None, Any]:
    """The dotted key of a pydantic location, the model holding its last name, and the
    annotation found there.

    pydantic puts the tag of a discriminated union into the location
    (``terrain.stairs.rise_m``); the file has no such level, so it is dropped.
    """
    key, owner, tp = "", None, cls
    for part in loc:
        tp = _strip(tp)
        if _is_union(tp):
            member = _member(tp, part)
            if member is not None:
                tp = member
                continue
        if isinstance(part, int):
            key = f"{key}[{part}]"
            args = typing.get_args(tp)
            tp = args[0] if len(args) == 2 and args[1] is Ellipsis else (
                args[part] if part < len(args) else None)
        else:
            key = dotted(key, part)
            fields = model_fields(tp) if _is_model(tp) else {}
            owner = tp if fields else None
            tp = fields[part].annotation if part in fields else None
    return key, owner, _strip(tp)


def _strip(tp: Any) -> Any:
    return typing.get_args(tp)[0] if typing.get_origin(tp) is Annotated else tp


def _is_union(tp: Any) -> bool:
    return typing.get_origin(tp) in (Union, types.UnionType)


def _is_model(tp: Any) -> bool:
    return isinstance(tp, type) and hasattr(tp, "__pydantic_fields__")


def _member(union: Any, tag: Any) -> type | None:
    for member in typing.get_args(union):
        if _is_model(member) and TAG in model_fields(member) and model_fields(member)[TAG].default == tag:
            return member
    return None


def dotted(prefix: str, name: str) -> str:
    """``dotted("gait", "kp") == "gait.kp"``; ``dotted("", "kp") == "kp"``."""
    return f"{prefix}.{name}" if prefix else name


# --------------------------------------------------------------------------- introspection

def model_fields(cls: type) -> dict[str, FieldInfo]:
    """The fields of a model, in declaration order: name -> pydantic FieldInfo."""
    return dict(cls.__pydantic_fields__)


def leaf_fields(cls: type, prefix: str = "") -> dict[str, FieldInfo]:
    """Dotted name -> FieldInfo of every leaf of a tree of models (``gait.stance.load_gain_m``)."""
    out: dict[str, FieldInfo] = {}
    for name, info in model_fields(cls).items():
        if _is_model(info.annotation) and dataclasses.is_dataclass(info.annotation):
            out.update(leaf_fields(info.annotation, dotted(prefix, name)))
        else:
            out[dotted(prefix, name)] = info
    return out
