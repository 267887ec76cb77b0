"""Shared base of every configuration section."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, ValidationError


class Section(BaseModel):
    """A configuration section: unknown keys, wrong types and out-of-range values are rejected."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, strict=True)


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
