from dataclasses import dataclass, field

import pytest

from swim.config import Config, ConfigError, parse_overrides


@dataclass(frozen=True)
class Model(Config):
    width: int = 64
    lr: float = 3e-4
    kind: str = "conv"
    sizes: tuple[int, ...] = (1, 2)

    PRESETS = {"debug": {"width": 4}, "quick": {"width": 16}}

    def validate(self) -> None:
        self.check(self.width > 0, "width", "must be positive")
        self.check(self.kind in ("conv", "nvae"), "kind", "must be conv or nvae")


@dataclass(frozen=True)
class Command(Config):
    model: Model = field(default_factory=Model)
    steps: int = 10
    fast: bool = False

    PRESETS = {"debug": {"steps": 1}}


def test_presets_compose():
    c = Command.preset("debug")
    assert c.steps == 1 and c.model.width == 4
    assert Command.preset("paper").model.width == 64
    with pytest.raises(ConfigError, match="unknown preset"):
        Command.preset("huge")


def test_overrides_parse_by_type_and_validate():
    c = Command.preset("quick").with_overrides(parse_overrides(["model.width=32", "fast=true", "model.sizes=3,4,5"]))
    assert c.model.width == 32 and c.fast is True and c.model.sizes == (3, 4, 5)
    with pytest.raises(ConfigError, match=r"Model.width = -1: must be positive"):
        c.with_overrides({"model.width": "-1"})
    with pytest.raises(ConfigError, match="expected int"):
        c.with_overrides({"steps": "many"})
    with pytest.raises(ConfigError, match="no field 'stepz'"):
        c.with_overrides({"stepz": "1"})
    with pytest.raises(ConfigError, match="key=value"):
        parse_overrides(["width"])


def test_round_trip_through_json(tmp_path):
    c = Command.preset("debug").with_overrides({"model.kind": "nvae"})
    c.save(tmp_path / "config.json")
    assert Command.load(tmp_path / "config.json") == c
    with pytest.raises(ConfigError, match="unknown field"):
        Command.from_dict({"steps": 1, "bogus": 2})


def test_configs_are_frozen():
    c = Command()
    with pytest.raises(Exception):
        c.steps = 3  # type: ignore[misc]
