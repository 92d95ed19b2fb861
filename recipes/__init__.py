"""The recipes, one folder each (``<algo>/train.py`` + ``config.yaml``); installed as ``torchrl_irl.recipes``.

Run one with ``torchrl-irl <algo> [key=value ...]``, ``python -m torchrl_irl.recipes.<algo> ...`` or, in a
checkout, ``python recipes/<algo>/train.py ...``; ``torchrl-irl --help`` lists them.
"""
