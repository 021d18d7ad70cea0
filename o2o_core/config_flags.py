"""Command-line flags generated from dataclass fields, and YAML config files for them.

A dataclass field becomes a flag when it is declared with :func:`option`: the field's
default (``default`` / the dataclass default), its type (from the annotation; ``X | None``
takes ``X``) and its help text then live in the dataclass alone, and
:meth:`ConfigFlags.add_fields` turns it into an argparse argument.  A ``bool`` field with
``switch=VALUE`` is an on/off flag (``--no-mirror``): given, the field takes ``VALUE``;
absent, its default.  Help texts may use ``%(default)s`` (argparse fills it in).

``--config FILE.yaml`` (:meth:`ConfigFlags.add_config_argument`) reads a YAML mapping whose
keys are the *long flag names without the leading dashes* (``batch-size: 64``,
``no-mirror: true``), each value what the flag takes (an integer, a number, a string,
``true``/``false`` for a switch, ``null`` where the flag's default is None; ``1e-3``
is a number, as in YAML 1.2).  Precedence:
the dataclass default < the config file < a flag given on the command line.  Unknown keys,
keys of required flags (they stay on the command line) and values of the wrong type are
rejected with a ``ValueError`` naming the file, the key and what is valid.

Used by ``o2o train`` (``TrainConfig``) and ``o2o datagen`` (``GenerationConfig``).
"""

from __future__ import annotations

import argparse
import dataclasses
import typing
from collections.abc import Callable
from dataclasses import MISSING, dataclass
from pathlib import Path
from typing import Any

#: The key of a field's metadata that holds its :class:`FlagSpec`.
METADATA_KEY = "flag"


class _NotSet:
    """'No value given' (``dataclasses.MISSING`` cannot be a dataclass field's default)."""

    def __repr__(self) -> str:
        return "NOT_SET"


NOT_SET: Any = _NotSet()


@dataclass(frozen=True)
class FlagSpec:
    """How one dataclass field appears on the command line.

    Attributes:
        help: argparse help (may use ``%(default)s``); None: no help text.
        flag: the long flag (default ``--`` + the field name with dashes).
        choices, metavar, required: as in ``argparse.add_argument``.
        switch: for a bool-like field, the value the on/off flag gives the field
            (``NOT_SET``: an ordinary flag taking a value).
        default: the flag's default when it differs from the field's (``NOT_SET``: the
            field's default; a field without a dataclass default gets None).
    """

    help: str | None = None
    flag: str | None = None
    choices: tuple | None = None
    metavar: str | None = None
    required: bool = False
    switch: Any = NOT_SET
    default: Any = NOT_SET


def option(default: Any = MISSING, *, help: str | None = None, flag: str | None = None,
           choices=None, metavar: str | None = None, required: bool = False, switch: Any = NOT_SET,
           flag_default: Any = NOT_SET) -> Any:
    """A ``dataclasses.field`` that is also a command-line flag (see the module docstring)."""
    spec = FlagSpec(help=help, flag=flag, choices=tuple(choices) if choices is not None else None,
                    metavar=metavar, required=required, switch=switch, default=flag_default)
    kwargs: dict[str, Any] = {"metadata": {METADATA_KEY: spec}}
    if default is not MISSING:
        kwargs["default"] = default
    return dataclasses.field(**kwargs)


def flag_fields(cls) -> list[dataclasses.Field]:
    """The fields of dataclass ``cls`` declared with :func:`option`, in declaration order."""
    return [f for f in dataclasses.fields(cls) if METADATA_KEY in f.metadata]


def _field_default(f: dataclasses.Field) -> Any:
    return None if f.default is MISSING else f.default


def _value_type(cls, name: str) -> type:
    """The annotation of field ``name`` without ``| None`` (int, float, str or bool)."""
    hint = typing.get_type_hints(cls)[name]
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    kind = args[0] if args else hint
    if kind not in (int, float, str, bool):
        raise TypeError(f"{cls.__name__}.{name}: a flag needs an int, float, str or bool field, got {hint}")
    return kind


@dataclass(frozen=True)
class _Flag:
    """One config-file key: the argparse dest it sets and what its value must be."""

    key: str
    dest: str
    kind: type                # int | float | str | bool (bool: an on/off switch)
    default: Any
    choices: tuple | None
    field: str | None         # the dataclass field it fills (None: a hand-written flag)
    switch: Any = NOT_SET
    required: bool = False


def _recording(action_cls: type[argparse.Action]) -> type[argparse.Action]:
    """``action_cls`` that also notes its dest in ``namespace._explicit`` (the flags typed)."""

    class Recording(action_cls):
        def __call__(self, parser, namespace, values, option_string=None):
            super().__call__(parser, namespace, values, option_string)
            explicit = set(getattr(namespace, "_explicit", ()))
            explicit.add(self.dest)
            namespace._explicit = explicit

    Recording.__name__ = f"Recording{action_cls.__name__}"
    return Recording


_STORE = _recording(argparse._StoreAction)
_STORE_TRUE = _recording(argparse._StoreTrueAction)


class ConfigFlags:
    """The flags of one sub-command that a ``--config`` file may set.

    ``flags = ConfigFlags(parser)``; ``flags.add_fields(TrainConfig, "steps", ...)`` (in the
    order ``--help`` lists them); ``flags.add_argument(...)`` for a configurable flag that is
    no dataclass field; ``flags.add_config_argument()`` once.  At run time
    :func:`resolve` applies the file to the parsed arguments.
    """

    def __init__(self, parser: argparse.ArgumentParser) -> None:
        self.parser = parser
        self.flags: dict[str, _Flag] = {}
        self.classes: list[type] = []

    def add_fields(self, cls, *names: str) -> None:
        """One flag per named field of ``cls`` (each declared with :func:`option`)."""
        by_name = {f.name: f for f in flag_fields(cls)}
        if cls not in self.classes:
            self.classes.append(cls)
        for name in names:
            if name not in by_name:
                raise KeyError(f"{cls.__name__}.{name} is not declared with option()")
            f = by_name[name]
            spec: FlagSpec = f.metadata[METADATA_KEY]
            flag = spec.flag or "--" + name.replace("_", "-")
            default = _field_default(f) if spec.default is NOT_SET else spec.default
            kind = _value_type(cls, name)
            if spec.switch is not NOT_SET:
                action = self.parser.add_argument(flag, action=_STORE_TRUE, help=spec.help)
                self._remember(flag, action.dest, bool, False, None, name, spec.switch, spec.required)
                continue
            kwargs: dict[str, Any] = {"default": default, "help": spec.help}
            if kind is not str:
                kwargs["type"] = kind
            for key in ("choices", "metavar"):
                if getattr(spec, key) is not None:
                    kwargs[key] = getattr(spec, key)
            if spec.required:
                kwargs["required"] = True
            action = self.parser.add_argument(flag, action=_STORE, **kwargs)
            self._remember(flag, action.dest, kind, default, spec.choices, name, NOT_SET, spec.required)

    def add_argument(self, flag: str, *, type: Callable = str, default: Any = None, help: str | None = None,
                     choices=None, metavar: str | None = None) -> None:
        """A configurable flag that is no dataclass field (``type``: int, float or str)."""
        kwargs: dict[str, Any] = {"default": default, "help": help}
        if type is not str:
            kwargs["type"] = type
        if choices is not None:
            kwargs["choices"] = choices
        if metavar is not None:
            kwargs["metavar"] = metavar
        action = self.parser.add_argument(flag, action=_STORE, **kwargs)
        self._remember(flag, action.dest, type, default, tuple(choices) if choices else None, None, NOT_SET, False)

    def add_config_argument(self, example: str) -> None:
        """``--config FILE.yaml`` (``example``: one line of such a file for the help) and the
        parser default that lets :func:`resolve` find this table."""
        self.parser.add_argument(
            "--config", default=None, metavar="FILE.yaml",
            help=f"read flags from this YAML mapping (keys: the long flag names without '--', e.g. "
                 f"{example}); a flag given on the command line wins over the file")
        self.parser.set_defaults(_config_flags=self)

    def _remember(self, flag, dest, kind, default, choices, field, switch, required) -> None:
        key = flag.lstrip("-")
        self.flags[key] = _Flag(key, dest, kind, default, choices, field, switch, required)

    # -- reading a file --------------------------------------------------------------------

    def file_values(self, path: str | Path) -> dict[str, Any]:
        """dest -> value of every key in the YAML file ``path`` (ValueError on a bad key or value)."""
        import yaml

        path = Path(path)
        try:
            data = yaml.load(path.read_text(), Loader=_loader())
        except FileNotFoundError:
            raise FileNotFoundError(f"--config: {path} does not exist") from None
        except yaml.YAMLError as exc:
            raise ValueError(f"--config {path}: not valid YAML: {exc}") from None
        if data is None:
            return {}
        if not isinstance(data, dict):
            raise ValueError(f"--config {path}: expected a mapping of flag names to values, "
                             f"got {type(data).__name__}")
        valid = sorted(k for k, f in self.flags.items() if not f.required)
        values = {}
        for key, value in data.items():
            flag = self.flags.get(str(key).replace("_", "-")) if isinstance(key, str) else None
            if flag is None or key != flag.key:
                hint = f" (write {flag.key}: keys are the flag names, with dashes)" if flag else ""
                raise ValueError(f"--config {path}: unknown key {key!r}{hint}; valid keys: {', '.join(valid)}")
            if flag.required:
                raise ValueError(f"--config {path}: {key!r} cannot come from a file; "
                                 f"give --{key} on the command line")
            values[flag.dest] = _checked(path, flag, value)
        return values


def _loader():
    """yaml.SafeLoader that also reads ``1e-3`` as a number (YAML 1.2; PyYAML's 1.1 wants ``1.0e-3``)."""
    import re

    import yaml

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"), list("-+0123456789"))
    return Loader


def _checked(path: Path, flag: _Flag, value: Any) -> Any:
    """``value`` of ``flag`` from a config file, as the parsed flag would hold it."""
    where = f"--config {path}: {flag.key}"
    if value is None and flag.default is None and flag.kind is not bool:
        return None
    if flag.kind is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{where} must be true or false (a switch), got {value!r}")
    elif flag.kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where} must be an integer, got {value!r}")
    elif flag.kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{where} must be a number, got {value!r}")
        value = float(value)
    elif flag.kind is str:
        if not isinstance(value, str):
            raise ValueError(f"{where} must be a string, got {value!r}")
    if flag.choices is not None and value not in flag.choices:
        raise ValueError(f"{where} must be one of {', '.join(map(str, flag.choices))}; got {value!r}")
    return value


def resolve(args: argparse.Namespace) -> argparse.Namespace:
    """``args`` with the ``--config`` file applied under the flags typed on the command line.

    Returns a new namespace (``args`` itself when there is no file); idempotent.
    """
    table: ConfigFlags | None = getattr(args, "_config_flags", None)
    path = getattr(args, "config", None)
    if table is None or path is None:
        return args
    explicit = getattr(args, "_explicit", set())
    merged = argparse.Namespace(**vars(args))
    for dest, value in table.file_values(path).items():
        if dest not in explicit:
            setattr(merged, dest, value)
    return merged


def field_values(args: argparse.Namespace, cls, names=None) -> dict[str, Any]:
    """field name -> value, from parsed ``args``, of the flag fields of ``cls`` (or ``names``).

    A switch gives its ``switch`` value when set, else the field's dataclass default.
    """
    out = {}
    for f in flag_fields(cls):
        if names is not None and f.name not in names:
            continue
        spec: FlagSpec = f.metadata[METADATA_KEY]
        dest = (spec.flag or "--" + f.name).lstrip("-").replace("-", "_")
        value = getattr(args, dest)
        if spec.switch is not NOT_SET:
            value = spec.switch if value else _field_default(f)
        out[f.name] = value
    return out
