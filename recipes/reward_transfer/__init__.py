"""The reward_transfer recipe: ``train.py`` (read it top to bottom) and its ``config.yaml``."""
