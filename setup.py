"""Package layout (the metadata is in pyproject.toml): the checkout's top-level ``recipes/`` ships as the package
``torchrl_irl.recipes`` and ``assets/experts/`` as package data ``torchrl_irl/_experts``, so that a wheel
holds the recipes (``torchrl-irl <algo>``, ``python -m torchrl_irl.recipes.<algo>``) and the shipped experts."""

from setuptools import find_packages, setup

RECIPES = sorted(f"torchrl_irl.recipes.{name}" for name in find_packages("recipes"))

setup(
    packages=[
        *find_packages(include=["torchrl_irl", "torchrl_irl.*"]),
        "torchrl_irl.recipes",
        *RECIPES,
        "torchrl_irl._experts",
    ],
    package_dir={"torchrl_irl.recipes": "recipes", "torchrl_irl._experts": "assets/experts"},
    package_data={
        "torchrl_irl.recipes": ["*/config.yaml"],
        "torchrl_irl._experts": ["**/*"],
    },
)
