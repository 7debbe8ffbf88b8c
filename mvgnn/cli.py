"""What the console scripts share: ``--help`` built from the configs, one-line errors and a type
check of the composed config before any work (the progress of training is
:func:`mvgnn.callbacks.training_progress`).

Each script's ``main`` is ``run_app(CONFIG_NAME, app)``: ``app`` is the plain function of the
config (``infer(cfg)``, ``evaluate(cfg)``, ...), run as a ``@hydra.main`` app over
``pkg://mvgnn.conf``. Around Hydra, :func:`run_app`

* answers ``--help`` / ``-h`` itself (:func:`help_text`): the app's keys, one line each (the
  key, its value with the command line's overrides applied, its YAML comment), its config
  groups and their options, and the examples of the config's header comment. Hydra's own
  ``--hydra-help`` still works;
* checks the command line before a run directory exists (exit status 2): Hydra's override
  syntax (a path with spaces is told how to quote), the composition (an unknown key, a group
  option that does not exist), the required keys (``???``) and the types of the app's own keys
  (:func:`config_problems`);
* turns the project's user errors inside the run (``ValueError``, which
  :class:`~mvgnn.data.readers.ReaderError`, :class:`~mvgnn.data.predictions.PredictionsError`
  and :class:`~mvgnn.skeletons.SkeletonError` are, a missing file, omegaconf's errors) into
  ``mvgnn-<app>: error: <message>`` on stderr, the traceback into the run's log file, and exit
  status 1. ``HYDRA_FULL_ERROR=1`` shows every traceback instead.

The key types come from the configs themselves (:func:`app_config`): a key's default in its
YAML file gives its type (an integer, a number, true / false, a string, a list of ...); a key
also takes ``null`` where its default is null or its comment says what null means
(``(null: all)``); keys whose default is null get their type from :data:`NULL_DEFAULT_TYPES`.
The chain's keys (``conf/pipeline_defaults.yaml``) are :func:`mvgnn.pipeline.build_pipeline`'s
to check, and it does, naming the key. Value ranges stay with the apps (``pictures >= 0``).

This module imports neither torch nor Lightning: ``--help`` answers in well under a second.
"""

from __future__ import annotations

import difflib
import logging
import os
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cache
from typing import Any

__all__ = [
    "NULL_DEFAULT_TYPES",
    "AppConfig",
    "ConfigError",
    "Key",
    "Kind",
    "app_config",
    "config_problems",
    "help_text",
    "run_app",
    "split_comment",
    "user_message",
]

log = logging.getLogger(__name__)

CONFIG_MODULE = "mvgnn.conf"
CONFIG_PATH = f"pkg://{CONFIG_MODULE}"

#: Exit statuses: a bad command line (nothing ran), an error of the run.
USAGE_ERROR, RUN_ERROR, INTERRUPTED = 2, 1, 130


# ---------------------------------------------------------------------------- key types


def _integer(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _number(value) -> bool:
    return _integer(value) or isinstance(value, float)


def _string(value) -> bool:  # a file name may well be all digits: Hydra reads it as a number
    return _number(value) or isinstance(value, str)


@dataclass(frozen=True)
class Kind:
    """What a key holds: ``name`` for the error message (``'many' is not <name>``),
    ``plural`` for a list of them, ``check`` the test of a plain (resolved) value."""

    name: str
    check: Callable[[Any], bool]
    plural: str = ""

    def list_of(self) -> Kind:
        return Kind(
            f"a list of {self.plural}", lambda v: isinstance(v, list) and all(map(self.check, v))
        )


INTEGER = Kind("an integer", _integer, "integers")
NUMBER = Kind("a number", _number, "numbers")
BOOLEAN = Kind("true or false", lambda v: isinstance(v, bool), "true / false values")
STRING = Kind("a string", _string, "strings")
LIST = Kind("a list", lambda v: isinstance(v, list))
MAPPING = Kind("a mapping ({key: value, ...})", lambda v: isinstance(v, dict))
THREE_NUMBERS = Kind(
    "a list of 3 numbers ([x, y, z])",
    lambda v: isinstance(v, list) and len(v) == 3 and all(map(_number, v)),
)
IMAGE_SIZE = Kind(
    "[width, height] in whole pixels",
    lambda v: isinstance(v, list) and len(v) == 2 and all(map(_integer, v)),
)

#: The types of the app keys whose default is null (any other key's type is its default's),
#: by config name. A null-default key left out here is not checked.
NULL_DEFAULT_TYPES: dict[str, dict[str, Kind]] = {
    "infer": {
        "space_center": THREE_NUMBERS,
        "space_size": THREE_NUMBERS,
        "rig_image_size": IMAGE_SIZE,
        "skeleton": STRING,
        "fps": NUMBER,
    },
    "eval": {"frames": INTEGER, "views": LIST},
    "bench": {"real_frames": INTEGER, "rig_image_size": IMAGE_SIZE},
    "demo": {"data_root": STRING},
    "train": {"ckpt_path": STRING, "stages": STRING.list_of(), "stage_overrides": MAPPING},
}

#: Root configs of the defaults lists whose keys another module checks (and names the key).
CHECKED_ELSEWHERE = {"pipeline_defaults": "mvgnn.pipeline.build_pipeline"}

MISSING = "???"


def _kind_of(default) -> Kind | None:
    if default is None:
        return None
    if isinstance(default, bool):
        return BOOLEAN
    if isinstance(default, int):
        return INTEGER
    if isinstance(default, float):
        return NUMBER
    if isinstance(default, str):
        return STRING
    if isinstance(default, dict):
        return MAPPING
    if isinstance(default, list):
        for kind in (INTEGER, NUMBER, STRING):
            if default and all(map(kind.check, default)):
                return kind.list_of()
        return LIST
    return None


# ------------------------------------------------------------------ reading the configs


@dataclass(frozen=True)
class Key:
    """A top-level key of an app config: its YAML default, its comment (the trailing
    ``# ...`` and its continuation lines, else the comment block right above it), the file
    it is in, what it holds (``None``: not checked here) and whether it takes null."""

    name: str
    default: Any
    comment: str
    source: str
    kind: Kind | None
    nullable: bool

    @property
    def required(self) -> bool:
        return self.default == MISSING

    @property
    def summary(self) -> str:
        """The comment up to its first ``;`` outside brackets (the key in a few words)."""
        depth = 0
        for i, char in enumerate(self.comment):
            depth += (char in "([{") - (char in ")]}")
            if char == ";" and depth == 0:
                return self.comment[:i].strip()
        return self.comment


@dataclass(frozen=True)
class Group:
    """A config group of the app's defaults list, its default option and its comment."""

    name: str
    default: str | None
    comment: str


@dataclass(frozen=True)
class AppConfig:
    """What ``conf/<name>.yaml`` says of its app: its description and example command
    lines (the header comment), its keys and the ones of the root configs it includes
    (``pipeline_defaults``), and its config groups."""

    name: str
    prog: str
    description: list[str]
    examples: list[str]
    keys: dict[str, Key]
    groups: list[Group]
    included: dict[str, str] = field(default_factory=dict)  # key -> the root config it is in


def _config_text(name: str) -> str:
    from importlib.resources import files

    return files(CONFIG_MODULE).joinpath(f"{name}.yaml").read_text(encoding="utf-8")


def split_comment(line: str) -> tuple[str, str | None]:
    """``line`` without its trailing ``# comment``, and the comment (None if none)."""
    quote = None
    for i, char in enumerate(line):
        if quote:
            quote = None if char == quote else quote
        elif char in "'\"":
            quote = char
        elif char == "#" and (i == 0 or line[i - 1].isspace()):
            return line[:i].rstrip(), line[i + 1 :].strip()
    return line, None


_TOP_KEY = re.compile(r"^([A-Za-z_][\w]*)\s*:")
_DEFAULTS_ENTRY = re.compile(r"^\s*-\s*(?:override\s+)?([\w/]+)\s*(?::\s*(\S+))?")


def yaml_comments(text: str) -> tuple[dict[str, str], dict[str, str]]:
    """The comments of the top-level keys of a YAML text, and of its defaults-list
    entries: ``key: value  # comment`` with the indented comment lines that follow it, or,
    for a key without one, the unindented comment block right above it."""
    keys: dict[str, str] = {}
    entries: dict[str, str] = {}
    block: list[str] = []
    current: tuple[dict, str] | None = None  # where continuation lines go
    for line in text.splitlines():
        stripped = line.strip()
        if not stripped:
            block, current = [], None
            continue
        if stripped.startswith("#"):
            text_ = stripped[1:].strip()
            if line[0].isspace() and current is not None:
                where, name = current
                where[name] = f"{where[name]} {text_}".strip()
            elif not line[0].isspace():
                block.append(text_)
                current = None
            continue
        body, comment = split_comment(line)
        key, entry = _TOP_KEY.match(body), _DEFAULTS_ENTRY.match(body)
        if key:
            name = key.group(1)
            keys[name] = comment if comment is not None else " ".join(block)
            current = (keys, name) if comment is not None else None
        elif entry:
            name = entry.group(1)
            entries[name] = comment or ""
            current = (entries, name) if comment is not None else None
        else:
            current = None
        block = []
    return keys, entries


@cache
def app_config(name: str) -> AppConfig:
    """What ``conf/<name>.yaml`` (and the root configs its defaults list includes) tells of
    the app ``mvgnn-<name>``: see :class:`AppConfig`."""
    import yaml

    text = _config_text(name)
    values = yaml.safe_load(text) or {}
    comments, entry_comments = yaml_comments(text)
    header = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        header.append(line[1:].strip())
    prog = f"mvgnn-{name}"
    example = re.compile(rf"^{re.escape(prog)}(\s|$)")
    first = next((i for i, line in enumerate(header) if example.match(line)), len(header))
    description = [line for line in header[:first] if line]
    if description:
        description[0] = re.sub(rf"^{re.escape(prog)}:\s*", "", description[0])
        description[-1] = re.sub(r"(,?\s*e\.g\.?|:)$", ".", description[-1])
    examples = [line for line in header if example.match(line)][:3]

    null_types = NULL_DEFAULT_TYPES.get(name, {})
    keys: dict[str, Key] = {}
    included: dict[str, str] = {}
    groups: list[Group] = []

    def add(key: str, default, comment: str, source: str, checked: bool) -> None:
        kind = (_kind_of(default) or null_types.get(key)) if checked else None
        nullable = default is None or re.search(r"\bnull\b", comment) is not None
        keys[key] = Key(key, default, comment, source, kind, nullable)

    for entry in values.get("defaults", []):
        if isinstance(entry, str) and entry != "_self_":
            sub_text = _config_text(entry)
            sub_comments, _ = yaml_comments(sub_text)
            for key, default in (yaml.safe_load(sub_text) or {}).items():
                add(key, default, sub_comments.get(key, ""), f"{entry}.yaml",
                    entry not in CHECKED_ELSEWHERE)  # fmt: skip
                included[key] = entry
        elif isinstance(entry, dict):
            for group, option in entry.items():
                if group != "hydra":
                    groups.append(Group(group, option, entry_comments.get(group, "")))
    for key, default in values.items():
        if key != "defaults":
            add(key, default, comments.get(key, ""), f"{name}.yaml", True)
    # The app's own keys first, then those of the root configs it includes.
    own = {k: v for k, v in keys.items() if k not in included}
    keys = own | {k: v for k, v in keys.items() if k in included}
    return AppConfig(name, prog, description, examples, keys, groups, included)


# --------------------------------------------------------------------- checking values


class ConfigError(ValueError):
    """A command line the app cannot run: the problems, each naming its key."""


def _plain(cfg, key: str):
    from omegaconf import OmegaConf

    value = cfg[key]
    return OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value


def config_problems(cfg, app: AppConfig) -> list[str]:
    """What is wrong with the app keys of the composed ``cfg``, each naming the key: the
    required ones left at ``???``, then the values of another type than the key's (see
    :func:`app_config`). Empty when the app may run."""
    from omegaconf import OmegaConf

    missing, wrong = [], []
    present = set(cfg.keys())  # ``key in cfg`` is false for a ``???`` value
    for key in app.keys.values():
        if key.name not in present:
            continue
        if OmegaConf.is_missing(cfg, key.name):
            missing.append(key)
            continue
        if key.kind is None:
            continue
        try:
            value = _plain(cfg, key.name)
        except Exception:  # an interpolation only the run resolves (${hydra:...})
            continue
        if (value is None and key.nullable) or (value is not None and key.kind.check(value)):
            continue
        expected = key.kind.name + (" or null" if key.nullable else "")
        about = f" ({key.summary})" if key.summary else ""
        wrong.append(f"{key.name}: {value!r} is not {expected}{about}")
    problems = []
    if missing:
        names = [k.name for k in missing]
        verb = "is" if len(names) == 1 else "are"
        said = "; ".join(f"{k.name}: {k.comment}" if len(missing) > 1 else k.comment
                         for k in missing if k.comment)  # fmt: skip
        text = f"{' and '.join(names)} {verb} required" + (f": {said}" if said else "")
        if app.examples:
            text += f"; e.g. {app.examples[0]}"
        problems.append(text)
    return problems + wrong


# ---------------------------------------------------------------------- error messages


_HYDRA_DETAIL = ("full_key:", "object_type", "reference_type", "value_type", "See https://hydra.cc")


def one_line(text: str) -> str:
    """A (Hydra / omegaconf) error message on one line: its detail lines (``full_key``,
    ``object_type``, the config search path) dropped, the key put in front, the options
    listed after a colon."""
    lines = [line.strip() for line in str(text).strip().splitlines() if line.strip()]
    key = next(
        (line.split(":", 1)[1].strip() for line in lines if line.startswith("full_key:")), None
    )
    kept, options = [], None
    for line in lines:
        if line.startswith("Config search path:") or line.startswith("provider="):
            options = None
            continue
        if line.startswith("Available options in"):
            options = []
            kept.append(line.rstrip(":") + ": ")
            continue
        if options is not None:
            options.append(line)
            kept[-1] = kept[-1].split(": ")[0] + ": " + ", ".join(options)
            continue
        if not line.startswith(_HYDRA_DETAIL):
            kept.append(line)
    message = "; ".join(kept) or str(text).strip()
    if key and not message.startswith(key):
        message = f"{key}: {message}"
    return message


def _is_user_error(err: BaseException) -> bool:
    from omegaconf.errors import OmegaConfBaseException

    user = (ValueError, FileNotFoundError, IsADirectoryError, NotADirectoryError,
            PermissionError, OmegaConfBaseException)  # fmt: skip
    if isinstance(err, user):
        return True
    if isinstance(err, OSError) and err.filename is not None:
        return True  # a file that cannot be read or written (a full disk, ulimit -f): named
    from hydra.errors import InstantiationException

    return isinstance(err, InstantiationException) and _is_user_error_cause(err)


def _is_user_error_cause(err: BaseException) -> bool:
    cause = err.__cause__
    return cause is not None and _is_user_error(cause)


def user_message(err: BaseException) -> str | None:
    """The one-line message of a user error (see the module's doc), or None for any other
    exception (a bug: its traceback is worth showing)."""
    if not _is_user_error(err):
        return None
    from hydra.errors import InstantiationException

    if isinstance(err, InstantiationException) and err.__cause__ is not None:
        key = re.search(r"full_key: (\S+)", str(err))
        cause = user_message(err.__cause__) or str(err.__cause__)
        return f"{key.group(1)}: {cause}" if key and not cause.startswith(key.group(1)) else cause
    if isinstance(err, OSError) and err.filename is not None and not isinstance(err, ValueError):
        return f"{err.filename}: {err.strerror or err}"
    return one_line(str(err)) or type(err).__name__


def _composition_message(err: BaseException, suggest: Callable[[str], list[str]]) -> str:
    """One line for an error of Hydra's composition of the command line."""
    text = str(err)
    unknown = re.match(r"Could not override '([^']+)'", text)
    if unknown:
        name = unknown.group(1)
        close = suggest(name)
        hint = f" (did you mean {' or '.join(close)}?)" if close else ""
        value = re.search(r"use \+(\S+)", text)
        new = f"; +{value.group(1)} adds it as a new key" if value and not close else ""
        return f"{name}: no such key{hint}{new}"
    deleted = re.match(r"Could not delete from config. '([^']+)' does not exist", text)
    if deleted:
        close = suggest(deleted.group(1))
        hint = f" (did you mean {' or '.join(close)}?)" if close else ""
        return f"~{deleted.group(1)}: no such key to delete{hint}"
    ambiguous = re.match(r"Ambiguous value for argument '([^'=]+)=([^']*)'", text)
    if ambiguous:
        key, value = ambiguous.groups()
        return (f"{key}={value}: a list is {key}=[{value}], a string '{key}=\"{value}\"', "
                "a sweep over the values needs -m")  # fmt: skip
    missing = re.search(r"Could not find '([^']+)/([^'/]+)'", text)
    if missing:
        group, option = missing.groups()
        listed = re.search(r"Available options in '[^']+':\n((?:\t.*\n?)*)", text)
        options = (
            ", ".join(o.strip() for o in listed.group(1).split("\n") if o.strip()) if listed else ""
        )
        return f"{group}: no option {option!r}" + (f" (options: {options})" if options else "")
    return one_line(text)


def _quote_hint(overrides: Sequence[str], index: int) -> str:
    """How to quote the override at ``index`` that Hydra cannot parse; an argument without
    ``=`` is taken as the rest of the previous one (a path the shell split at its spaces)."""
    arg = overrides[index]
    if "=" not in arg:
        start = next((i for i in range(index - 1, -1, -1) if "=" in overrides[i]), None)
        if start is not None:
            arg = " ".join(overrides[start : index + 1])
    if "=" not in arg:
        return "'key=\"a value with spaces\"'"
    key, value = arg.split("=", 1)
    value = value.strip("'\"")
    inner = "'" if '"' in value else '"'
    outer = '"' if inner == "'" else "'"
    return f"{outer}{key}={inner}{value}{inner}{outer}"


def _parse_problem(overrides: Sequence[str]) -> str | None:
    """The one-line message of the first override Hydra's grammar rejects, or None."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import OverrideParseException

    parser = OverridesParser.create()
    for index, arg in enumerate(overrides):
        try:
            parser.parse_overrides([arg])
        except OverrideParseException as err:
            reason = one_line(err.message if hasattr(err, "message") else str(err))
            split = "=" not in arg and any("=" in o for o in overrides[:index])
            why = "a value with spaces that the shell split?" if split else reason
            return (f"cannot read {arg!r} ({why}): quote a value with spaces or any of "
                    f"()[]{{}},=:'\"#$ for Hydra, and the argument for the shell, e.g. "
                    f"{_quote_hint(overrides, index)}")  # fmt: skip
    return None


def _full_error() -> bool:
    return os.environ.get("HYDRA_FULL_ERROR") == "1"


# ----------------------------------------------------------------------------- --help


def _flow(value) -> str:
    """``value`` as it is written on the command line."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list):
        return "[" + ",".join(_flow(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_flow(v)}" for k, v in value.items()) + "}"
    return str(value)


def _help_value(cfg, key: Key) -> tuple[str, str]:
    """The key as ``key=value`` for the help (a mapping of nulls as ``key.*=null``) and a
    note for its description (the mapping's keys)."""
    from omegaconf import OmegaConf

    if cfg is None or key.name not in cfg.keys():
        value = key.default
    elif OmegaConf.is_missing(cfg, key.name):
        value = MISSING
    else:
        node = cfg[key.name]
        value = OmegaConf.to_container(node, resolve=False) if OmegaConf.is_config(node) else node
    scalars = isinstance(value, dict) and not any(
        isinstance(v, (dict, list)) for v in value.values()
    )
    if scalars and len(value) > 3:  # a settings block (search): its keys, the ones set first
        set_ = [f"{k}={_flow(v)}" for k, v in value.items() if v is not None]
        unset = [k for k, v in value.items() if v is None]
        note = "; ".join(
            part for part in (", ".join(set_), "null: " + ", ".join(unset) if unset else "") if part
        )
        return f"{key.name}.KEY=VALUE", f"KEY: {note}"
    return f"{key.name}={_flow(value)}", ""


def help_text(app: AppConfig, cfg=None, choices: dict | None = None,
              options: dict[str, list[str]] | None = None) -> str:  # fmt: skip
    """The ``--help`` of ``app``: its description, usage, examples, keys (as ``cfg``, the
    composed config, sets them; default: the YAML defaults), config groups (``choices``:
    the option chosen per group; ``options``: each group's options) and Hydra's flags."""
    choices, options = choices or {}, options or {}
    prog = app.prog
    out = [f"{prog}: " + " ".join(app.description), ""]
    out.append(f"usage: {prog} [KEY=VALUE | GROUP=OPTION | +NEW.KEY=VALUE | ~KEY]... "
               "[-m] [--cfg job] [--hydra-help]")  # fmt: skip
    if app.examples:
        out += ["", "examples:", *(f"  {line}" for line in app.examples)]

    def rows(keys: list[Key]) -> list[str]:
        lines = []
        for key in keys:
            shown, note = _help_value(cfg, key)
            about = "; ".join(part for part in (key.comment, note) if part)
            lines.append(
                f"  {shown:<28} {about}".rstrip()
                if len(shown) <= 28
                else f"  {shown}  {about}".rstrip()
            )
        return lines

    own = [k for k in app.keys.values() if k.name not in app.included]
    out += ["", "keys (KEY=VALUE, the value as this command line sets it; ??? = required):",
            *rows(own)]  # fmt: skip
    for source in dict.fromkeys(app.included.values()):
        keys = [k for k in app.keys.values() if app.included.get(k.name) == source]
        out += ["", f"keys of conf/{source}.yaml (the config group pipeline sets them together):",
                *rows(keys)]  # fmt: skip
    if app.groups:
        out += ["", "config groups (GROUP=OPTION picks a config of conf/GROUP/; "
                "GROUP.KEY=VALUE sets one of its keys):"]  # fmt: skip
        for group in [*app.groups, Group("hydra/launcher", "basic", "where the jobs of -m run")]:
            shown = f"{group.name}={_flow(choices.get(group.name, group.default))}"
            listed = ", ".join(options.get(group.name, []))
            about = "; ".join(part for part in (group.comment, f"options: {listed}") if part)
            shown = f"{shown:<28}" if len(shown) <= 28 else f"{shown} "
            out.append(f"  {shown} {about}")
    out += ["", f"Hydra: {prog} --hydra-help (its flags: -m sweeps, --cfg job prints the "
            f"composed config, --info, ...); {prog} --help KEY=VALUE... shows the keys as "
            "those overrides set them."]  # fmt: skip
    return "\n".join(out) + "\n"


# ------------------------------------------------------------------------------ running


def _compose(config_name: str, overrides: list[str], groups: Sequence[str] = ()):
    """The composed config (with Hydra's node) and the options of ``groups``."""
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    with initialize_config_module(config_module=CONFIG_MODULE, version_base="1.3"):
        cfg = compose(config_name, overrides, return_hydra_config=True)
        loader = GlobalHydra.instance().config_loader()
        options = {group: sorted(loader.get_group_options(group)) for group in groups}
    return cfg, options


def _print_help(app: AppConfig, config_name: str, overrides: list[str]) -> None:
    from omegaconf import OmegaConf

    groups = [group.name for group in app.groups] + ["hydra/launcher"]
    problem = None
    try:
        cfg, options = _compose(config_name, overrides, groups)
    except Exception as err:  # the help still lists the defaults
        problem = _composition_message(err, lambda _: [])
        cfg, options = _compose(config_name, [], groups)
    choices = OmegaConf.to_container(cfg.hydra.runtime.choices)
    text = help_text(app, cfg, choices, options)
    if problem:
        text += f"\n(the values are the defaults: the overrides given do not compose: {problem})\n"
    sys.stdout.write(text)


def _suggestions(config_name: str) -> Callable[[str], list[str]]:
    """For an unknown ``a.b.key``: the close names among the keys beside it."""

    def suggest(name: str) -> list[str]:
        from omegaconf import OmegaConf

        try:
            cfg, _ = _compose(config_name, [])
        except Exception:
            return []
        parent, _, leaf = name.rpartition(".")
        node = OmegaConf.select(cfg, parent) if parent else cfg
        if not OmegaConf.is_dict(node):
            return []
        known = [str(k) for k in node if str(k) != "hydra"]
        return [
            f"{parent}.{k}" if parent else k for k in difflib.get_close_matches(leaf, known, n=2)
        ]

    return suggest


def _usage_error(prog: str, message: str, err: BaseException | None = None):
    if _full_error():
        if err is not None:
            raise err
        raise ConfigError(message)
    sys.stderr.write(f"{prog}: error: {message}\n")
    raise SystemExit(USAGE_ERROR)


def _check_command_line(app: AppConfig, config_name: str, args, outputs=None) -> None:
    """Exit with status 2 (one line) on what is wrong with the command line, before Hydra
    makes a run directory: the override syntax; in a single run also the composition, the
    required keys, the types and (``outputs``: ``cfg -> (files, folders)`` the run writes)
    a run folder holding an earlier run's outputs without ``overwrite=true`` (a sweep's
    jobs are checked each in its run)."""
    problem = _parse_problem(args.overrides)
    if problem:
        _usage_error(app.prog, problem)
    if args.multirun:
        return
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():  # inside another Hydra app: it checks
        return
    try:
        cfg, _ = _compose(config_name, list(args.overrides))
    except Exception as err:
        from hydra.errors import HydraException
        from omegaconf.errors import OmegaConfBaseException

        if not isinstance(err, (HydraException, OmegaConfBaseException, ValueError)):
            raise
        _usage_error(app.prog, _composition_message(err, _suggestions(config_name)), err)
    problems = config_problems(cfg, app)
    if problems:
        _usage_error(app.prog, "; ".join(problems))
    if outputs is not None and not cfg.get("overwrite", False):
        earlier = _earlier_run(cfg, outputs)
        if earlier:
            _usage_error(app.prog, earlier)


def _earlier_run(cfg, outputs: Callable) -> str | None:
    """The refusal of a run into a folder that holds an earlier run's outputs, told before
    Hydra writes its ``.hydra`` files there (which would then name this run beside the
    earlier run's outputs); None where the folder is new or cannot be told yet."""
    from pathlib import Path

    from mvgnn.io.run_folder import earlier_outputs, refusal

    try:
        folder = Path(str(cfg.hydra.run.dir))
    except Exception:  # an interpolation only the running job can resolve
        return None
    if not folder.is_dir():
        return None
    files, folders = outputs(cfg)
    earlier = earlier_outputs(folder, files=files, folders=folders)
    return refusal(folder, earlier) if earlier else None


def _log_to_files(prog: str, message: str, err: BaseException) -> list[str]:
    """``message`` and the traceback of ``err`` into the run's log files (Hydra's job log),
    not the console; their paths."""
    record = log.makeRecord(log.name, logging.ERROR, __file__, 0, "%s: error: %s",
                            (prog, message), (type(err), err, err.__traceback__))  # fmt: skip
    paths = []
    for handler in logging.getLogger().handlers:
        if isinstance(handler, logging.FileHandler) and record.levelno >= handler.level:
            handler.handle(record)
            handler.flush()
            paths.append(handler.baseFilename)
    return paths


def _task(app: AppConfig, function: Callable, check: bool = True):
    """The Hydra task of ``function``: the config checked first (``check``; a sweep's job has
    not been checked yet), a user error reported in one line (see :func:`run_app`)."""

    def task(cfg):
        try:
            problems = config_problems(cfg, app) if check else []
            if problems:
                raise ConfigError("; ".join(problems))
            return function(cfg)
        except Exception as err:
            message = user_message(err)
            paths = _log_to_files(app.prog, message or f"{type(err).__name__}: {err}", err)
            _mark_failed(cfg, app.prog, message or f"{type(err).__name__}: {err}", paths)
            if message is None or _full_error():
                raise
            from hydra.core.hydra_config import HydraConfig
            from hydra.types import RunMode

            if HydraConfig.get().mode == RunMode.MULTIRUN:
                # The sweep goes on with its other jobs; Hydra names the job that failed.
                raise _lazy("_JobError")(f"{app.prog}: error: {message}") from None
            sys.stderr.write(f"{app.prog}: error: {message}\n")
            if paths:
                sys.stderr.write(f"{app.prog}: the traceback is in {paths[0]}\n")
            raise SystemExit(USAGE_ERROR if isinstance(err, ConfigError) else RUN_ERROR) from None

    # Hydra names the job (and its log file: infer.log, ...) after the task's module.
    task.__module__ = function.__module__
    task.__name__ = task.__qualname__ = getattr(function, "__name__", "task")
    return task


def _mark_failed(cfg, prog: str, message: str, logs: list[str]) -> None:
    """The run folder's ``FAILED`` marker (:func:`mvgnn.io.run_folder.mark_failed`): a run
    that ended in an error says so where its outputs would be."""
    from mvgnn.io.run_folder import mark_failed

    try:
        folder = cfg.paths.output_dir
    except Exception:  # no run folder (a config without paths, or one Hydra did not resolve)
        return
    mark_failed(folder, f"{prog}: error: {message}" + (f"\nlog: {logs[0]}" if logs else ""))


def _job_error_class():
    from hydra.errors import CompactHydraException

    class JobError(CompactHydraException):
        """A user error of a sweep's job: Hydra prints its message alone."""

    JobError.__module__, JobError.__qualname__ = __name__, "_JobError"
    return JobError


def run_app(config_name: str, function: Callable, outputs: Callable | None = None) -> None:
    """``mvgnn-<config_name>``: ``function(cfg)`` as a ``@hydra.main`` app of
    ``conf/<config_name>.yaml``, with this module's ``--help``, checks and errors.

    ``outputs``: ``cfg -> (files, folders)`` the app writes into its run folder, refused
    (status 2) where the folder holds them from an earlier run and ``overwrite`` is not true.

    Exit statuses: 0 done; 2 a bad command line (a key unknown, required or of the wrong
    type, an option or an override Hydra cannot read), reported before anything runs; 1 an
    error of the run (a file that cannot be read, a bad value: one line, the traceback in
    the run's log file; any other exception: Hydra's traceback); 130 interrupted."""
    from hydra._internal.utils import get_args_parser

    app = app_config(config_name)
    args = get_args_parser().parse_args(sys.argv[1:])
    if args.help and not args.hydra_help:
        _print_help(app, config_name, list(args.overrides))
        return
    # Another config (-cn, -cp, -cd) is not the one this app's keys and types come from.
    other = bool(args.config_name or args.config_path or args.config_dir)
    hydra_only = (other, args.hydra_help, args.cfg, args.info, args.shell_completion,
                  args.experimental_rerun)  # fmt: skip
    if not any(hydra_only):
        _check_command_line(app, config_name, args, outputs)
    import hydra

    main = hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name=config_name)
    try:
        main(_task(app, function, check=not other))()
    except KeyboardInterrupt:
        if _full_error():
            raise
        sys.stderr.write(f"{app.prog}: interrupted\n")
        raise SystemExit(INTERRUPTED) from None


_LAZY_CLASSES = {"_JobError": _job_error_class}


def _lazy(name: str):
    # Built on first use (they subclass Lightning's and Hydra's classes), then module
    # attributes like any other: picklable by name.
    if name not in globals():
        globals()[name] = _LAZY_CLASSES[name]()
    return globals()[name]


def __getattr__(name: str):
    if name in _LAZY_CLASSES:
        return _lazy(name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
