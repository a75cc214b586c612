"""The ``rmr`` command: fit terrain models on point files, save them, and
predict, grid and describe them.

::

    rmr fit POINTS -o MODEL            fit RMRegressor on an x y z file, save it
    rmr predict MODEL POINTS -o OUT    predictions at a file's points
    rmr grid MODEL --spacing S -o OUT  a raster (.tif, .asc, .npy, .png)
    rmr info MODEL                     what a saved model is
    rmr demo                           fit the jacksboro DEM, report accuracy

``python -m rmr_sklearn`` with no arguments runs the demo. Models are saved
with :func:`rmr_sklearn.io.save_model` (``.skops``, or ``.pkl``); ``rmr fit``
saves the compact model (``--keep-stats`` keeps the statistics) and records
what it read in the plain attribute ``point_cloud_`` of the model, a dict of
the file's ``path``, ``format``, ``crs``, ``n_points``, ``n_dropped`` and
``spacing`` (the points' median nearest-neighbour distance), from which
``rmr grid`` takes the GeoTIFF's CRS and its default mask distance. The commands
that load a model load a pickle only with ``--allow-pickle``: loading one runs
code from the file.

A user error (a missing file, bad data, a bad option) is one line on stderr
and exit status 2; which exceptions are user errors is said in one place,
``_errors._USER_ERRORS``. Anything else is a bug and shows its traceback.

The modules: ``_parser`` (the command line), ``_commands`` (fit, predict,
info), ``_grid`` (grid: masks, regions, the standard deviations in pieces),
``_demo``, ``_steps`` (what several commands do), ``_output`` (tables and
progress), ``_errors``. Only ``_parser`` and ``_errors``
are imported to start: the commands, and numpy and scikit-learn with them,
are imported when one runs.
"""

import functools
import os
import sys
import warnings
from contextlib import suppress

from rmr_sklearn._cli._demo import demo
from rmr_sklearn._cli._errors import show_warning, user_error
from rmr_sklearn._cli._parser import TOP_LEVEL_OPTIONS, parser

__all__ = ["demo", "main"]


def main(argv=None):
    """Run the ``rmr`` command; returns its exit status.

    Parameters
    ----------
    argv : list of str, default=None
        The arguments, without the program's name; None reads ``sys.argv``.
        With none, or with options but no command, the command is ``demo``.

    Returns
    -------
    status : int
        0 on success, 2 for a user error (reported on one line of stderr).
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or (argv[0].startswith("-") and argv[0] not in TOP_LEVEL_OPTIONS):
        argv = ["demo", *argv]
    prog = "rmr"
    with warnings.catch_warnings():
        warnings.showwarning = show_warning
        try:
            args = parser(argv[0]).parse_args(argv)
            prog = args.prog
            warnings.showwarning = functools.partial(show_warning, command=args.command)
            _run(args)
        except KeyboardInterrupt:
            print(f"{prog}: interrupted", file=sys.stderr)
            return 130
        except BrokenPipeError:
            # The reader of our output left (rmr info MODEL | head -2): stop
            # as a command killed by SIGPIPE does, without a message, and
            # without a second error when Python flushes stdout at exit.
            with suppress(OSError, ValueError):  # a stdout without a file
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 128 + 13
        except Exception as exc:
            message = user_error(exc)
            if message is None:
                raise
            prog = getattr(exc, "prog", None) or prog
            print(f"{prog}: error: {message}", file=sys.stderr)
            return 2
    return 0


def _run(args):
    from rmr_sklearn._cli._commands import COMMANDS

    COMMANDS[args.command](args)
