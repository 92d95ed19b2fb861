"""Write (or, with ``--check``, compare) every recipe's ``config.yaml`` from its typed config class.

python -m torchrl_irl.config            # rewrite recipes/*/config.yaml
python -m torchrl_irl.config --check    # exit 1 listing the files that differ from their render
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from torchrl_irl.config.render import recipe_yaml, typed_recipes


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m torchrl_irl.config", description=__doc__.splitlines()[0])
    parser.add_argument("--recipes", type=Path, default=Path("recipes"), help="the recipes directory")
    parser.add_argument("--check", action="store_true", help="compare instead of writing")
    args = parser.parse_args(argv)
    stale = []
    for train in typed_recipes(args.recipes):
        path = train.with_name("config.yaml")
        text = recipe_yaml(train)
        if path.exists() and path.read_text() == text:
            continue
        if args.check:
            stale.append(str(path))
        else:
            path.write_text(text)
            sys.stdout.write(f"wrote {path}\n")
    if stale:
        sys.stderr.write("config.yaml differs from its config class: " + ", ".join(stale) + "\n")
        sys.stderr.write("Fix: python -m torchrl_irl.config\n")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
