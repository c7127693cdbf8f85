"""Parts: manifests (geometry + material + scan range), loading and validation."""

from stripescan.parts.manifest import (
    SAMPLE_PARTS_DIR,
    Part,
    PartDirs,
    PartError,
    TurntableSpec,
    list_parts,
    load_part,
    parse_manifest,
    part_dirs,
    read_manifest,
)
from stripescan.parts.material import PRESETS, Material

__all__ = [
    "PRESETS",
    "SAMPLE_PARTS_DIR",
    "Material",
    "Part",
    "PartDirs",
    "PartError",
    "TurntableSpec",
    "list_parts",
    "load_part",
    "parse_manifest",
    "part_dirs",
    "read_manifest",
]
