"""One typed configuration for the whole stack, grouped by module, loadable from YAML.

Every section is a pydantic model that forbids unknown keys and checks ranges; the defaults are the seed's
values. Add a section by writing its model in its own file here and adding one field to :class:`NovaConfig`.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any, Mapping, Union

import yaml
from pydantic import ValidationError

from nova.config.base import ConfigError, Section, load_yaml
from nova.config.camera import CameraConfig, ExtrinsicsConfig, ImuConfig
from nova.config.control import ControlConfig
from nova.config.estimation import EstimationConfig
from nova.config.perception import PerceptionConfig
from nova.config.pipeline import GeometryMemoryConfig, PipelineConfig, WorldVelocityConfig
from nova.config.runtime import FailsafeConfig, LogConfig, RealSenseConfig, RuntimeConfig

__all__ = [
    "CameraConfig",
    "ConfigError",
    "ControlConfig",
    "EstimationConfig",
    "FailsafeConfig",
    "GeometryMemoryConfig",
    "ExtrinsicsConfig",
    "ImuConfig",
    "LogConfig",
    "NovaConfig",
    "PerceptionConfig",
    "PipelineConfig",
    "RealSenseConfig",
    "RuntimeConfig",
    "WorldVelocityConfig",
    "load_config",
    "parse_overrides",
]


class NovaConfig(Section):
    """The resolved configuration of the whole stack."""

    camera: CameraConfig = CameraConfig()
    extrinsics: ExtrinsicsConfig = ExtrinsicsConfig()
    imu: ImuConfig = ImuConfig()
    perception: PerceptionConfig = PerceptionConfig()
    estimation: EstimationConfig = EstimationConfig()
    control: ControlConfig = ControlConfig()
    pipeline: PipelineConfig = PipelineConfig()
    runtime: RuntimeConfig = RuntimeConfig()

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> "NovaConfig":
        """Validate a (partial) nested mapping; missing keys take their defaults."""
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise ConfigError(f"configuration must be a mapping of sections, got {type(data).__name__}")
        try:
            return cls.model_validate(dict(data))
        except ValidationError as exc:
            raise ConfigError.from_validation(exc) from None

    @classmethod
    def from_yaml(cls, path: Union[str, Path]) -> "NovaConfig":
        """Load and validate a YAML file."""
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"configuration file {path} does not exist")
        try:
            data = load_yaml(path.read_text())
        except yaml.YAMLError as exc:
            raise ConfigError(f"{path} is not valid YAML: {exc}") from None
        return cls.from_dict(data)

    def updated(self, changes: Mapping[str, Any]) -> "NovaConfig":
        """This configuration with the (partial, nested) `changes` applied, validated again, e.g.
        ``cfg.updated({"control": {"rate_hz": 100.0}})``."""
        return NovaConfig.from_dict(_merged(self.model_dump(mode="json"), changes))

    def to_yaml(self) -> str:
        """The configuration as YAML (every value, defaults included)."""
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)


def _merged(base: Mapping[str, Any], changes: Mapping[str, Any]) -> dict:
    out = dict(base)
    for key, value in changes.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merged(out[key], value)
        else:
            out[key] = value
    return out


def load_config(path: Union[str, Path, None] = None) -> NovaConfig:
    """The defaults, or the defaults overridden by the YAML file at `path`."""
    return NovaConfig() if path is None else NovaConfig.from_yaml(path)


def parse_overrides(items, into: Mapping[str, Any] | None = None) -> dict:
    """KEY=VALUE strings (``control.rate_command_lead_s=0.2``; the value is read as YAML) as a nested mapping of
    changes, merged into a copy of `into`: for :meth:`NovaConfig.updated` or :meth:`NovaConfig.from_dict`."""
    tree = copy.deepcopy(dict(into or {}))
    for item in items:
        if not isinstance(item, str):
            raise TypeError(f"an override must be a KEY=VALUE string, got {type(item).__name__}")
        key, sep, value = item.partition("=")
        if not sep or not key or any(not part for part in key.split(".")):
            raise ConfigError(f"an override needs KEY=VALUE with a dotted key, got {item!r}")
        *parents, leaf = key.split(".")
        node = tree
        for name in parents:
            child = node.get(name)
            if child is None:
                child = node[name] = {}
            elif not isinstance(child, dict):
                raise ConfigError(f"override {key}: {name} is a value, not a section")
            node = child
        try:
            node[leaf] = load_yaml(value)
        except yaml.YAMLError as exc:
            raise ConfigError(f"override {key}: {value!r} is not valid YAML ({exc})") from None
    return tree
