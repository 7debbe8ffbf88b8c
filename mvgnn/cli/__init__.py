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

This package imports neither torch nor Lightning: ``--help`` answers in well under a second.
"""

from mvgnn.cli.app import run_app
from mvgnn.cli.configs import (
    NULL_DEFAULT_TYPES,
    AppConfig,
    ConfigError,
    Key,
    Kind,
    app_config,
    config_problems,
    split_comment,
    yaml_comments,
)
from mvgnn.cli.errors import user_message
from mvgnn.cli.help import help_text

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
    "yaml_comments",
]
