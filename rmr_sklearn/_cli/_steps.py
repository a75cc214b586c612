"""The steps that several commands take: checking paths, reading points,
loading a model, building the regressor."""

import os
from pathlib import Path

from rmr_sklearn._base import RMRBase
from rmr_sklearn._cli._errors import UsageError
from rmr_sklearn._regressor import RMRegressor
from rmr_sklearn.io import load_model, read_points

MODEL_SUFFIXES = (".skops", ".pkl", ".pickle")
_PICKLE_SUFFIXES = (".pkl", ".pickle")
_TEXT_POINT_SUFFIXES = (".xyz", ".txt", ".csv")


def regressor(args, **params):
    """The RMRegressor of a command's model options (``--n-components``,
    ``--weight-scale``, ``--alpha``), its threads and seed, and ``params``."""
    return RMRegressor(
        n_components=args.n_components,
        weight_scale=args.weight_scale,
        alpha=args.alpha,
        n_jobs=args.n_jobs,
        random_state=args.seed,
        **params,
    )


def check_suffix(path, suffixes, what):
    suffix = Path(path).suffix.lower()
    if suffix not in suffixes:
        raise UsageError(
            f"{str(path)!r} has the extension {suffix or '(none)'!r}; {what} must "
            f"end in {', '.join(suffixes[:-1])} or {suffixes[-1]}."
        )


def check_outputs(outputs, inputs, *, force):
    """Refuse, before any work, to write into a missing folder, over one of the
    command's inputs, or over an existing file without ``force`` (``--force``)."""
    for output in outputs:
        folder = Path(output).resolve().parent
        if not folder.is_dir():
            raise UsageError(
                f"cannot write {str(output)!r}: there is no folder {str(folder)!r}."
            )
        for source in inputs:
            if _same_file(output, source):
                raise UsageError(
                    f"{str(output)!r} is the input {str(source)!r}: writing it "
                    "would destroy what the command reads; choose another output."
                )
        if os.path.lexists(output) and not force:
            raise UsageError(
                f"{str(output)!r} exists; pass --force to replace it, or choose "
                "another output."
            )


def _same_file(a, b):
    try:
        return os.path.samefile(a, b)  # also through links
    except OSError:  # one of them is not there (yet)
        return os.path.realpath(a) == os.path.realpath(b)


def read(args, path):
    """The point file ``path``, read with the command's reading options."""
    kwargs = {"drop_nan": args.drop_nan}
    if args.columns is not None:
        if Path(path).suffix.lower() not in _TEXT_POINT_SUFFIXES:
            raise UsageError(
                "--columns applies to text point files "
                f"({', '.join(_TEXT_POINT_SUFFIXES)}); {path!r} is not one."
            )
        kwargs["columns"] = args.columns
    return read_points(path, **kwargs)


def load(path, *, allow_pickle):
    """A fitted rmr_sklearn model from a model file; a pickle only when
    ``allow_pickle`` (``--allow-pickle``)."""
    check_suffix(path, MODEL_SUFFIXES, "a model file")
    if Path(path).suffix.lower() in _PICKLE_SUFFIXES and not allow_pickle:
        raise UsageError(
            f"{path} is a pickle, and loading a pickle runs code from the file; "
            "pass --allow-pickle if you trust its source, or use a .skops model "
            "(skops' safe format: rmr fit POINTS -o MODEL.skops)."
        )
    model = load_model(path)
    if not isinstance(model, RMRBase):
        raise UsageError(
            f"{path} holds a {type(model).__name__}, not an rmr_sklearn model "
            "(RMRegressor, RMRegressorCV or BaggedRMR)."
        )
    if not hasattr(model, "coef_"):
        raise UsageError(f"{path} holds an unfitted {type(model).__name__}.")
    return model


def is_compact(model):
    """Whether ``model`` is an RMRegressor whose statistics compact() dropped."""
    return (
        isinstance(model, RMRegressor)
        and model.solver != "sgd"
        and not hasattr(model, "stats_")
    )


def check_std(model, path):
    if is_compact(model):
        raise UsageError(
            f"{path} is a compact model (saved by rmr fit --compact): it has none "
            "of the statistics that --std needs; refit it without --compact."
        )


def set_threads(model, n_jobs):
    if "n_jobs" in model.get_params():
        model.set_params(n_jobs=n_jobs)
