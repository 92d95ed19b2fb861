"""Write ``integrity.json`` (sizes + SHA-256) for every shipped expert and its demonstration set.

    python scripts/write_asset_manifests.py            # the shipped experts, assets/experts
    python scripts/write_asset_manifests.py --check    # verify only; exit 1 on any mismatch
    python scripts/write_asset_manifests.py --root ~/.local/share/torchrl_irl/experts   # another folder of experts

Run it after regenerating an asset by hand; ``recipes/expert/train.py`` writes the manifests itself.
Each set is first loaded pickle-free, so a manifest is never written over a set that does not load.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from torchrl_irl.data.experts import DEMOS_DIR, shipped_assets_dir
from torchrl_irl.integrity import IntegrityError, load_memmap_safe, verify_manifest, write_manifest

logger = logging.getLogger("write_asset_manifests")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="verify the manifests, write nothing")
    parser.add_argument("--root", type=Path, default=None, help="a folder of experts (default: the shipped ones)")
    args = parser.parse_args(argv)
    root_dir = args.root if args.root is not None else shipped_assets_dir()
    bad = 0
    experts = sorted(p for p in root_dir.iterdir() if p.is_dir()) if root_dir.is_dir() else []
    if not experts:
        logger.error("%s: no expert folders (expected <env-id>/ with metadata.json); pass --root <folder>", root_dir)
        return 1
    for expert in experts:
        for root, ignore in ((expert / DEMOS_DIR, ()), (expert, (DEMOS_DIR,))):
            try:
                if args.check:
                    verify_manifest(
                        root, fix="Run scripts/write_asset_manifests.py after checking the asset.", ignore=ignore
                    )
                else:
                    if root.name == DEMOS_DIR:
                        load_memmap_safe(root / "data")
                    write_manifest(root, ignore=ignore)
                logger.info("%s: %s", "ok" if args.check else "written", root)
            except IntegrityError as err:
                bad += 1
                logger.error("%s", err)
    return 1 if bad else 0


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    sys.exit(main())
