"""Where BlockKFold lived until 0.3: files saved then name this module."""

from rmr_sklearn._choosing.splitters import BlockKFold

__all__ = ["BlockKFold"]
