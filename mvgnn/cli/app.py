"""The run of a console script (:func:`run_app`): ``--help`` answered, the command line
checked before a run directory exists (status 2), the app run as a ``@hydra.main`` app, a user
error of the run told in one line with the traceback in the run's log file (status 1) and the
run folder marked ``FAILED``, an interrupt told (status 130)."""

from __future__ import annotations

import difflib
import logging
import sys
from collections.abc import Callable, Sequence

from mvgnn.cli.configs import (
    CONFIG_MODULE,
    CONFIG_PATH,
    AppConfig,
    ConfigError,
    app_config,
    config_problems,
)
from mvgnn.cli.errors import _composition_message, _full_error, _parse_problem, user_message
from mvgnn.cli.help import help_text

# The name the runs' log files have always shown for the errors logged here.
log = logging.getLogger("mvgnn.cli")

#: Exit statuses: a bad command line (nothing ran), an error of the run.
USAGE_ERROR, RUN_ERROR, INTERRUPTED = 2, 1, 130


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
    record = log.makeRecord(
        log.name,
        logging.ERROR,
        __file__,
        0,
        "%s: error: %s",
        (prog, message),
        (type(err), err, err.__traceback__),
    )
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
    hydra_only = (
        other,
        args.hydra_help,
        args.cfg,
        args.info,
        args.shell_completion,
        args.experimental_rerun,
    )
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
