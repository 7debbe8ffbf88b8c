"""The ``--help`` of a console script (:func:`help_text`), built from its :class:`AppConfig`:
its description, usage, examples, its keys as the command line sets them, its config groups
and their options, and Hydra's flags."""

from __future__ import annotations

from mvgnn.cli.configs import MISSING, AppConfig, Group, Key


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


def help_text(
    app: AppConfig,
    cfg=None,
    choices: dict | None = None,
    options: dict[str, list[str]] | None = None,
) -> str:
    """The ``--help`` of ``app``: its description, usage, examples, keys (as ``cfg``, the
    composed config, sets them; default: the YAML defaults), config groups (``choices``:
    the option chosen per group; ``options``: each group's options) and Hydra's flags."""
    choices, options = choices or {}, options or {}
    prog = app.prog
    out = [f"{prog}: " + " ".join(app.description), ""]
    out.append(
        f"usage: {prog} [KEY=VALUE | GROUP=OPTION | +NEW.KEY=VALUE | ~KEY]... "
        "[-m] [--cfg job] [--hydra-help]"
    )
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
    out += [
        "",
        "keys (KEY=VALUE, the value as this command line sets it; ??? = required):",
        *rows(own),
    ]
    for source in dict.fromkeys(app.included.values()):
        keys = [k for k in app.keys.values() if app.included.get(k.name) == source]
        out += [
            "",
            f"keys of conf/{source}.yaml (the config group pipeline sets them together):",
            *rows(keys),
        ]
    if app.groups:
        out += [
            "",
            "config groups (GROUP=OPTION picks a config of conf/GROUP/; "
            "GROUP.KEY=VALUE sets one of its keys):",
        ]
        for group in [*app.groups, Group("hydra/launcher", "basic", "where the jobs of -m run")]:
            shown = f"{group.name}={_flow(choices.get(group.name, group.default))}"
            listed = ", ".join(options.get(group.name, []))
            about = "; ".join(part for part in (group.comment, f"options: {listed}") if part)
            shown = f"{shown:<28}" if len(shown) <= 28 else f"{shown} "
            out.append(f"  {shown} {about}")
    out += [
        "",
        f"Hydra: {prog} --hydra-help (its flags: -m sweeps, --cfg job prints the "
        f"composed config, --info, ...); {prog} --help KEY=VALUE... shows the keys as "
        "those overrides set them.",
    ]
    return "\n".join(out) + "\n"
