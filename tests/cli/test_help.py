"""``--help`` of every command that takes a model lists every preset in models/, one line each, from the files."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from tscdl_bayes.cli import main
from tscdl_bayes.config import ModelPreset
from tscdl_bayes.errors import InputError

MODELS = Path(__file__).resolve().parents[2] / "models"


def _help(command: str, capsys) -> list[str]:
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    return capsys.readouterr().out.splitlines()


@pytest.mark.parametrize("command", ["run", "compare", "table1"])
def test_help_lists_every_preset_with_its_summary(command, capsys, monkeypatch):
    monkeypatch.delenv("TSCDL_MODELS", raising=False)
    lines = _help(command, capsys)
    presets = sorted(MODELS.glob("*.toml"))
    assert len(presets) >= 7
    for path in presets:
        summary = tomllib.loads(path.read_text())["summary"]
        assert [ln for ln in lines if ln.split()[:1] == [path.stem] and ln.rstrip().endswith(summary)], path.name


def test_a_new_preset_is_listed_without_changing_the_cli(tmp_path, monkeypatch, capsys):
    (tmp_path / "mine.toml").write_text('summary = "my own model"\n[pruning]\nrho = 0.6\n')
    (tmp_path / "plain.toml").write_text('description = "a first clause: then details; and more"\n')
    monkeypatch.setenv("TSCDL_MODELS", str(tmp_path))
    lines = _help("run", capsys)
    assert any(ln.split()[:1] == ["mine"] and ln.endswith("my own model") for ln in lines)
    # without a summary, the head of the description
    assert any(ln.split()[:1] == ["plain"] and ln.endswith("a first clause") for ln in lines)


@pytest.mark.parametrize("value", [3, "two\nlines"])
def test_a_summary_is_one_line_of_text(value):
    with pytest.raises(InputError, match="'summary' must be one line of text"):
        ModelPreset.from_dict({"summary": value}, where="p.toml")
