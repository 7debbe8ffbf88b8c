"""mvgnn's Hydra configuration tree, installed as the package ``mvgnn.conf`` (see
pyproject.toml) so that console scripts find it as ``pkg://mvgnn.conf`` from anywhere.

The typed nodes of the tree register in Hydra's ConfigStore here, so that every compose of
it (``@hydra.main`` with ``pkg://mvgnn.conf``, ``initialize_config_module("mvgnn.conf")``)
finds them: ``search/settings`` (:class:`mvgnn.models.search.SearchSettings`)."""

from mvgnn.models.search.settings import register_configs

register_configs()
