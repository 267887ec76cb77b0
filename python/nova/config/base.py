"""Shared base of every configuration section."""

from __future__ import annotations

import re
from typing import Any, ClassVar, Dict, Mapping

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError, model_validator


class _YamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2's float rule: ``1e5`` and ``-2E-3`` are numbers (YAML 1.1, PyYAML's
    default, reads a float only with a dot, so ``1e5`` became the string '1e5' and a strict section refused it)."""


_YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def load_yaml(text: str) -> Any:
    """YAML text → Python data (safe: plain data only); exponent floats without a dot are floats."""
    return yaml.load(text, Loader=_YamlLoader)


class Section(BaseModel):
    """A configuration section: unknown keys, wrong types and out-of-range values are rejected."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, strict=True)


class ProfiledSection(Section):
    """A section that can also be given by the name of a profile: a named set of its values (``PROFILES``, each
    a partial mapping over the defaults). In YAML or a dict the section is then just the name, e.g.
    ``control: {vehicle: quadx-1kg}``; in Python ``VehicleConfig.profile("quadx-1kg")``. The name is resolved to
    values at validation time and not kept: a dump holds the values."""

    PROFILES: ClassVar[Dict[str, Mapping[str, Any]]] = {}
    PROFILE_KIND: ClassVar[str] = "profile"

    @classmethod
    def profile_values(cls, name: Any) -> Dict[str, Any]:
        """The values of profile `name` (a copy); ValueError naming the valid names when it is not one."""
        if not isinstance(name, str):
            raise TypeError(f"a {cls.PROFILE_KIND} profile is named by a string, got {type(name).__name__} {name!r}")
        if name not in cls.PROFILES:
            raise ValueError(f"unknown {cls.PROFILE_KIND} profile {name!r}; valid names: {', '.join(cls.PROFILES)}")
        return dict(cls.PROFILES[name])

    @classmethod
    def profile(cls, name: str):
        """The section of profile `name`."""
        return cls(**cls.profile_values(name))

    @model_validator(mode="before")
    @classmethod
    def _named_profile(cls, data: Any) -> Any:
        return cls.profile_values(data) if isinstance(data, str) else data


class ConfigError(ValueError):
    """A configuration value is wrong; the message names the key and what was expected."""

    @classmethod
    def from_validation(cls, exc: ValidationError) -> "ConfigError":
        lines = []
        for err in exc.errors():
            key = ".".join(str(p) for p in err["loc"]) or "<root>"
            if err["type"] == "extra_forbidden":
                lines.append(f"{key}: unknown key")
            else:
                got = err.get("input")
                lines.append(f"{key}: {err['msg']} (got {got!r})")
        return cls("invalid configuration:\n  " + "\n  ".join(lines))


def vector(n: int, description: str = ""):
    """A list of exactly `n` finite floats (YAML lists map here; tuples are not YAML)."""
    from typing import Annotated, List

    from pydantic import Field

    return Annotated[List[float], Field(min_length=n, max_length=n, description=description)]
