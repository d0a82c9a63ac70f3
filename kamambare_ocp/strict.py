"""Strict input: YAML without YAML 1.1 surprises, numbers that are numbers, names that stay put.

* :func:`load_yaml` parses with the YAML 1.2 core schema for scalars (``010`` and ``1:00`` are
  text, not 8 and 60; ``yes``/``no``/``on``/``off`` are text, not booleans; ``1e-8`` is a number)
  and refuses duplicate keys, which YAML 1.1 loaders silently resolve to the last one.
* :data:`Number`, :data:`Integer`, :data:`IntKey`: a ``bool`` is never a number, a string is
  never coerced to a number, and ``inf``/``nan`` are refused everywhere.
* :func:`check_name`: a problem, cycle or result name is a single path component that starts
  with a letter or digit, has at most :data:`~kamambare_ocp.limits.MAX_NAME_LENGTH`
  characters, and does not end in a suffix reserved for failed or unverified attempts.
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Any

import yaml
from pydantic import BeforeValidator, Field

from .limits import MAX_NAME_LENGTH

RESERVED_SUFFIXES = (".failed", ".unverified", ".lock")
NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


def _show(v: Any) -> str:
    if isinstance(v, str):
        return f"the text {v[:40]!r}"
    if isinstance(v, bool):
        return f"the boolean {str(v).lower()}"
    if v is None:
        return "nothing (null)"
    if isinstance(v, (list, tuple)):
        return "a list"
    if isinstance(v, dict):
        return "a mapping"
    return f"{v!r}"[:40]


def _number(v: Any) -> Any:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"must be a number, got {_show(v)}")
    if not math.isfinite(v):
        raise ValueError(f"must be a finite number, got {v}")
    return v


def _integer(v: Any) -> Any:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ValueError(f"must be an integer, got {_show(v)}")
    return v


def _int_key(v: Any) -> Any:
    # a JSON round trip (summary.json) turns integer keys into decimal strings
    if isinstance(v, str) and re.fullmatch(r"[0-9]{1,3}", v):
        return int(v)
    return _integer(v)


#: a finite real number (``int`` or ``float``, not ``bool``, not text)
Number = Annotated[float, BeforeValidator(_number), Field(allow_inf_nan=False)]
#: an integer (not ``bool``, not a float, not text)
Integer = Annotated[int, BeforeValidator(_integer)]
#: an integer mapping key (a leg number); a decimal string from JSON is accepted
IntKey = Annotated[int, BeforeValidator(_int_key)]


def check_name(v: Any) -> str:
    """Validate a problem, cycle or result name (raises ``ValueError`` with the reason)."""
    if not isinstance(v, str):
        raise ValueError(f"must be a text, got {_show(v)}")
    if len(v) > MAX_NAME_LENGTH:
        raise ValueError(f"at most {MAX_NAME_LENGTH} characters, got {len(v)}")
    if not NAME_RE.fullmatch(v):
        raise ValueError(
            f"{v[:40]!r}: a name starts with a letter or digit and has only letters, digits, "
            "'_', '.' and '-'"
        )
    if v.endswith(RESERVED_SUFFIXES):
        raise ValueError(
            f"{v!r}: a name cannot end in {', '.join(RESERVED_SUFFIXES)} (reserved for failed "
            "and unverified attempts)"
        )
    return v


Name = Annotated[str, BeforeValidator(check_name)]


class _NoDuplicates:
    """A loader's ``construct_mapping`` that refuses duplicate keys."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                dup = key in seen
            except TypeError:
                raise yaml.constructor.ConstructorError(
                    None, None, "a key that is a list or a mapping", key_node.start_mark
                ) from None
            if dup:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)  # type: ignore[misc]


class StrictLoader(_NoDuplicates, yaml.SafeLoader):
    """``yaml.SafeLoader`` with YAML 1.2 core scalars and no duplicate keys."""


StrictLoader.yaml_implicit_resolvers = {
    ch: [(tag, rx) for tag, rx in rs if not tag.endswith((":bool", ":int", ":float"))]
    for ch, rs in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:bool", re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"), list("tTfF")
)
StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:int", re.compile(r"^[-+]?(?:0|[1-9][0-9]*)$"), list("-+0123456789")
)
StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:(?:[0-9]+\.[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?|[0-9]+[eE][-+]?[0-9]+)
        |[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


if getattr(yaml, "__with_libyaml__", False):

    class _StrictCLoader(_NoDuplicates, yaml.CSafeLoader):
        """:class:`StrictLoader` on libyaml's parser (the same resolvers and constructors)."""

    _StrictCLoader.yaml_implicit_resolvers = StrictLoader.yaml_implicit_resolvers
else:  # pragma: no cover - PyYAML built without libyaml
    _StrictCLoader = None  # type: ignore[assignment,misc]


def load_yaml(text: str) -> Any:
    """Parse YAML text with :class:`StrictLoader` (raises ``yaml.YAMLError``)."""
    return yaml.load(text, Loader=StrictLoader)  # noqa: S506 - a SafeLoader subclass


def load_shipped_yaml(text: str) -> Any:
    """Parse one of the package's own data files (e.g. the shipped robot description):
    :func:`load_yaml` on libyaml's parser when PyYAML has it (the robot file in 1 ms instead
    of 12; the same resolvers and constructors, the same result), else :func:`load_yaml`.
    A user's file always goes to :func:`load_yaml` (libyaml accepts a few inputs, e.g. a tab
    after a colon, that :class:`StrictLoader` refuses)."""
    if _StrictCLoader is None:  # pragma: no cover - PyYAML built without libyaml
        return load_yaml(text)
    return yaml.load(text, Loader=_StrictCLoader)  # noqa: S506 - a CSafeLoader subclass


__all__ = [
    "IntKey",
    "Integer",
    "Name",
    "Number",
    "StrictLoader",
    "check_name",
    "load_shipped_yaml",
    "load_yaml",
]
