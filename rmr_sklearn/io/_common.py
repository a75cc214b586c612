"""What the readers, writers and model files share: optional packages, the
choice of format by extension, and the GeoTIFF keys that LAS files reuse."""

import importlib
import os
from pathlib import Path

# GeoTIFF keys (OGC GeoTIFF 1.1) and the EPSG codes that fit them; LAS files
# hold the same keys in their GeoKeyDirectory record.
GT_MODEL_TYPE, GT_RASTER_TYPE = 1024, 1025
GEOGRAPHIC_TYPE, PROJECTED_CS_TYPE = 2048, 3072
MODEL_PROJECTED, MODEL_GEOGRAPHIC, RASTER_PIXEL_IS_AREA = 1, 2, 1


def is_epsg_key(code):
    """Whether a GeoTIFF key value is an EPSG code."""
    # GeoTIFF 1.1: key values 1024 to 32766 are EPSG codes; 32767 is
    # "user-defined".
    return isinstance(code, int) and 1024 <= code <= 32766


def require(module, extra, caller):
    """Import an optional package, or say which extra installs it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ImportError(
            f"{caller} needs {module}; install it with "
            f'pip install "rmr_sklearn[{extra}]".'
        ) from exc


def dispatch(path, table, kind):
    """The entry of ``table`` for the extension of ``path``, in any case."""
    suffix = Path(os.fspath(path)).suffix.lower()
    if suffix not in table:
        raise ValueError(
            f"Unknown {kind} extension {suffix!r} in {os.fspath(path)!r}; the "
            f"supported ones are {', '.join(table)}."
        )
    return table[suffix]
