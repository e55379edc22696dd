"""The one config reader (:class:`retargetkit.config.Config`): each kind of field, its bounds and its error."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from retargetkit.config import Config, bounds
from retargetkit.errors import ConfigError


@dataclass
class Inner(Config):
    lr: float = field(default=1e-3, metadata=bounds(0.0))
    names: list[str] = field(default_factory=list)


@dataclass
class Outer(Config):
    required: str
    steps: int = field(default=10, metadata=bounds(1, 100))
    inner: Inner = field(default_factory=Inner)
    weights: dict[str, float] = field(default_factory=lambda: {"a": 1.0}, metadata=bounds(0.0, keys=("a", "b"), merge=True))
    up: list[float] = field(default_factory=lambda: [0.0, 1.0, 0.0], metadata={"length": 3})
    render: str | bool = False
    mode: str = field(default="fast", metadata={"choices": ("fast", "slow")})
    margin: float | None = None
    derived: int = field(default=0, init=False)

    def check(self, c, context=None):
        self.derived = self.steps * 2


def test_every_kind_of_field_is_read():
    cfg = Outer.from_data({"required": "x", "inner": {"lr": 0.1, "names": ["a"]}, "weights": {"b": 2},
                           "render": "out.mp4", "margin": None, "steps": 7}, "f.yaml")
    assert cfg.inner == Inner(0.1, ["a"]) and cfg.weights == {"a": 1.0, "b": 2.0} and cfg.render == "out.mp4"
    assert cfg.margin is None and cfg.derived == 14 and cfg.up == [0.0, 1.0, 0.0] and cfg.mode == "fast"
    assert Outer.keys() == ("required", "steps", "inner", "weights", "up", "render", "mode", "margin")


@pytest.mark.parametrize("data, key, expected", [
    ({}, "required", "missing required key"),
    ({"steps": 0}, "steps", "expected an integer in [1, 100], got 0"),
    ({"steps": 2.0}, "steps", "expected an integer, got 2.0"),
    ({"inner": {"lr": -1}}, "inner.lr", "expected a number >= 0.0, got -1"),
    ({"inner": {"lr": float("nan")}}, "inner.lr", "expected a number, got nan"),
    ({"inner": {"zz": 1}}, "inner.zz", "unknown key (allowed: lr, names)"),
    ({"inner": {"names": [1]}}, "inner.names[0]", "expected str, got 1"),
    ({"weights": {"c": 1}}, "weights.c", "unknown key (allowed: a, b)"),
    ({"weights": {"a": -1}}, "weights.a", "expected a number >= 0.0, got -1"),
    ({"up": [1, 2]}, "up", "expected a list of 3 numbers, got [1, 2]"),
    ({"up": [1, "a", 3]}, "up[1]", "expected a number, got 'a'"),
    ({"render": 3}, "render", "expected str or bool, got 3"),
    ({"mode": "medium"}, "mode", "expected one of fast, slow, got 'medium'"),
    ({"derived": 1}, "derived", "unknown key"),
])
def test_each_error_names_the_file_and_key_path(data, key, expected):
    with pytest.raises(ConfigError) as e:
        Outer.from_data({"required": "x", **data} if key != "required" else data, "f.yaml", key="")
    assert str(e.value).startswith(f"f.yaml: {key}: ") and expected in str(e.value), str(e.value)
    assert (e.value.path, e.value.key) == ("f.yaml", key)


def test_a_section_below_a_key_prefixes_its_paths():
    with pytest.raises(ConfigError, match=r"^p\.yaml: train\.inner\.lr: expected a number >= 0\.0"):
        Outer.from_data({"required": "x", "inner": {"lr": -1}}, "p.yaml", key="train")


def test_load_applies_overrides_before_validation(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("required: x\nsteps: 5\n")
    assert Outer.load(p, ["steps=6", "inner.lr=0.5"]).steps == 6
    with pytest.raises(ConfigError, match=r"c\.yaml: steps: expected an integer in \[1, 100\], got 500"):
        Outer.load(p, ["steps=500"])


@dataclass
class Folders(Config):
    dir: str | list[str] = field(default=".", metadata={"nonempty": True})


@pytest.mark.parametrize("data, key, expected", [
    ({"dir": 3}, "dir", "expected str or list, got 3"),
    ({"dir": ["a", 3]}, "dir[1]", "expected str, got 3"),
    ({"dir": []}, "dir", "expected a non-empty list, got []"),
])
def test_a_union_with_a_list_checks_its_items(data, key, expected):
    assert Folders.from_data({"dir": ["a", "b"]}).dir == ["a", "b"] and Folders.from_data({"dir": "a"}).dir == "a"
    with pytest.raises(ConfigError) as e:
        Folders.from_data(data, "f.yaml")
    assert str(e.value) == f"f.yaml: {key}: {expected}"


def test_a_floating_base_takes_its_own_torso_cost_unless_the_config_sets_one():
    from retargetkit.retargeting.ik.config import DEFAULT_WEIGHTS, FLOATING_TORSO, parse_ik_config

    default = parse_ik_config({"type": "mink"})
    assert default.for_base(False) is default and default.weights["torso"] == DEFAULT_WEIGHTS["torso"]
    floating = default.for_base(True)
    assert floating.weights["torso"] == FLOATING_TORSO != DEFAULT_WEIGHTS["torso"]
    assert default.weights["torso"] == DEFAULT_WEIGHTS["torso"]  # the copy, not the config, changed
    assert floating.weights["head"] == default.weights["head"]
    given = parse_ik_config({"type": "mink", "weights": {"torso": 3.0}})
    assert given.for_base(True).weights["torso"] == 3.0
