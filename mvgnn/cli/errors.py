"""The one-line messages of the console scripts' errors: a user error of the run
(:func:`user_message`), a Hydra / omegaconf message on one line, a composition error of the
command line (with the close key names), an override Hydra cannot parse (told how to quote),
and whether ``HYDRA_FULL_ERROR=1`` asks for the tracebacks instead."""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Sequence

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

    user = (
        ValueError,
        FileNotFoundError,
        IsADirectoryError,
        NotADirectoryError,
        PermissionError,
        OmegaConfBaseException,
    )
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
        return (
            f"{key}={value}: a list is {key}=[{value}], a string '{key}=\"{value}\"', "
            "a sweep over the values needs -m"
        )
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
            return (
                f"cannot read {arg!r} ({why}): quote a value with spaces or any of "
                f"()[]{{}},=:'\"#$ for Hydra, and the argument for the shell, e.g. "
                f"{_quote_hint(overrides, index)}"
            )
    return None


def _full_error() -> bool:
    return os.environ.get("HYDRA_FULL_ERROR") == "1"
