"""mvgnn's Hydra configuration tree, installed as the package ``mvgnn.conf`` (see
pyproject.toml) so that console scripts find it as ``pkg://mvgnn.conf`` from anywhere."""
