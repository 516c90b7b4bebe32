"""The config loader: defaults, overrides, and errors that name the file and the key."""

from __future__ import annotations

import dataclasses
import tomllib

import pytest

from tacplan.config import DEFAULT, Config, default_toml_text, load_config
from tacplan.errors import ConfigError


def write(tmp_path, text: str):
    p = tmp_path / "c.toml"
    p.write_text(text)
    return p


def test_default_file_is_complete_and_round_trips(tmp_path):
    assert isinstance(DEFAULT, Config)
    # the resolved TOML reloads to the same config
    again = load_config(write(tmp_path, DEFAULT.to_toml()))
    assert again == DEFAULT
    assert again.digest() == DEFAULT.digest()
    # every key of default.toml is a field and vice versa
    raw = tomllib.loads(default_toml_text())
    assert set(raw) == {f.name for f in dataclasses.fields(Config)}
    for name, section in raw.items():
        assert set(section) == {f.name for f in dataclasses.fields(getattr(DEFAULT, name))}


def test_override_subset(tmp_path):
    cfg = load_config(write(tmp_path, "[memory]\nhalf_life_s = 3\n"))
    assert cfg.memory.half_life_s == 3.0 and isinstance(cfg.memory.half_life_s, float)
    assert cfg.rays == DEFAULT.rays


@pytest.mark.parametrize("text, needle", [
    ("[memory]\nhalf_life_s = -1\n", "[memory].half_life_s = -1.0: must be > 0"),
    ("[memory]\nhalf_life_s = 0\n", "[memory].half_life_s = 0.0: must be > 0"),
    ("[memory]\nhalf_lif_s = 1\n", "unknown key [memory].half_lif_s"),
    ("[nope]\nx = 1\n", "unknown section [nope]"),
    ("[rays]\ncount = 7.5\n", "[rays].count = 7.5: must be an integer"),
    ("[rays]\ncount = true\n", "[rays].count = True: must be an integer"),
    ("[terrain]\nw_r = 0.5\n", "must sum to 1"),
    ("[tentacle]\nbend_model = \"banana\"\n", "[tentacle].bend_model = 'banana'"),
    ("[memory]\nalpha = \"x\"\n", "[memory].alpha = 'x': must be a number"),
    ("[memory]\nalpha = nan\n", "must be finite"),
    ("memory = 3\n", "[memory] must be a table"),
    ("[memory\n", "not valid TOML"),
])
def test_errors_name_file_and_key(tmp_path, text, needle):
    p = write(tmp_path, text)
    with pytest.raises(ConfigError) as exc:
        load_config(p)
    assert str(p) in str(exc.value)
    assert needle in str(exc.value)


def test_missing_file():
    with pytest.raises(ConfigError, match="no such config file"):
        load_config("/nonexistent/tacplan.toml")


def test_replace_validates():
    assert DEFAULT.replace("memory", half_life_s=2.0).memory.half_life_s == 2.0
    with pytest.raises(ConfigError, match="half_life_s"):
        DEFAULT.replace("memory", half_life_s=0.0)
    with pytest.raises(ConfigError, match="unknown section"):
        DEFAULT.replace("nope", x=1)
