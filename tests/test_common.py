"""The shared layer: one base exception, options made from a dataclass."""

import dataclasses
import importlib
import inspect
import pkgutil

import pytest

import common
import features
import generator
import models
from common.cli import ArgumentParser, add_dataclass_options, field_docs
from common.errors import ProjectError


def _project_modules():
    for package in (common, features, generator, models):
        yield package
        for info in pkgutil.iter_modules(package.__path__, package.__name__ + "."):
            if not info.name.endswith("__main__"):
                yield importlib.import_module(info.name)


def test_every_project_error_derives_from_the_one_base():
    errors = {
        obj
        for module in _project_modules()
        for _, obj in inspect.getmembers(module, inspect.isclass)
        if issubclass(obj, Exception)
        and obj.__module__.split(".")[0] in {"common", "features", "generator", "models"}
    }
    assert len(errors) >= 6  # UsageError, FeaturesError and its kinds, ParameterError, ...
    assert [e.__name__ for e in errors if not issubclass(e, ProjectError)] == []


@dataclasses.dataclass
class _Args:
    count: int = dataclasses.field(default=3, metadata={"minimum": 1})
    """how many
    things"""
    rate: float = 2.5
    """a rate (Hz)"""
    mode: str = dataclasses.field(default="a", metadata={"choices": ("a", "b")})
    label: str | None = None
    """free text"""


def test_field_docs_read_each_fields_docstring_and_fold_blanks():
    assert field_docs(_Args) == {
        "count": "how many things",
        "rate": "a rate (Hz)",
        "label": "free text",
    }


def test_dataclass_options_parse_types_defaults_minimum_and_choices(capsys):
    parser = ArgumentParser(prog="x")
    add_dataclass_options(parser, _Args)
    assert vars(parser.parse_args([])) == dataclasses.asdict(_Args())
    parsed = parser.parse_args(["--count", "4", "--rate", "1e2", "--mode", "b", "--label", "z"])
    assert _Args(**vars(parsed)) == _Args(count=4, rate=100.0, mode="b", label="z")
    for bad in (["--count", "0"], ["--mode", "c"], ["--rate", "fast"]):
        with pytest.raises(SystemExit) as exc:
            parser.parse_args(bad)
        assert exc.value.code == 2
        assert bad[0] in capsys.readouterr().err
    assert "how many things" in parser.format_help()
