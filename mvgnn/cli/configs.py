"""What the console scripts know of their configs: the key types (:class:`Kind`, a key's type
from its YAML default or :data:`NULL_DEFAULT_TYPES`), the reading of ``conf/<app>.yaml`` and
the root configs it includes into an :class:`AppConfig` (keys, comments, groups, examples;
:func:`app_config`), and the type check of a composed config (:func:`config_problems`)."""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from typing import Any

CONFIG_MODULE = "mvgnn.conf"
CONFIG_PATH = f"pkg://{CONFIG_MODULE}"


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


#: A default's Python type -> its key's kind; bool before int, which it subclasses.
_SCALAR_KINDS = ((bool, BOOLEAN), (int, INTEGER), (float, NUMBER), (str, STRING), (dict, MAPPING))


def _kind_of(default) -> Kind | None:
    if default is None:
        return None
    for python_type, kind in _SCALAR_KINDS:
        if isinstance(default, python_type):
            return kind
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
                add(
                    key,
                    default,
                    sub_comments.get(key, ""),
                    f"{entry}.yaml",
                    entry not in CHECKED_ELSEWHERE,
                )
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
        said = "; ".join(
            f"{k.name}: {k.comment}" if len(missing) > 1 else k.comment
            for k in missing
            if k.comment
        )
        text = f"{' and '.join(names)} {verb} required" + (f": {said}" if said else "")
        if app.examples:
            text += f"; e.g. {app.examples[0]}"
        problems.append(text)
    return problems + wrong
