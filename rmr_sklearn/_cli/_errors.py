"""Which exceptions are the user's to fix, and how the command words them."""

import os
import re
import sys


class UsageError(Exception):
    """A mistake in the command line, found by argparse or by a command."""

    def __init__(self, message, prog=None):
        super().__init__(message)
        self.prog = prog


def _raised_in(*packages):
    """Whether an exception was raised by the code of ``packages`` (the
    innermost frame of its traceback is theirs)."""

    def test(exc):
        tb = exc.__traceback__
        while tb is not None and tb.tb_next is not None:
            tb = tb.tb_next
        module = "" if tb is None else tb.tb_frame.f_globals.get("__name__", "")
        return module.split(".", 1)[0] in packages

    return test


def _any(exc):
    return True


def _install_hint(exc):
    # Raised by our code to say what to install; an import statement that
    # fails (a bug) sets ``name``.
    return exc.name is None and _raised_in("rmr_sklearn")(exc)


# Which exceptions are the user's to fix (exit status 2, one line on stderr),
# by type and by who raised them. Anything else, such as a ValueError raised
# inside numpy, is a bug and keeps its traceback (exit status 1).
_USER_ERRORS = (
    (UsageError, _any),  # the command line
    (OSError, _any),  # a missing, unreadable or unwritable file or folder
    # bad data or parameters, as our readers, estimators and model loader and
    # scikit-learn's validation of the estimators' parameters word them
    (ValueError, _raised_in("rmr_sklearn", "sklearn")),
    (ImportError, _install_hint),  # an optional package our code needs
    # our refusal of work that cannot fit in memory (it names the fix)
    (MemoryError, _raised_in("rmr_sklearn")),
)

# The Python API's words in our messages, and the command's for them.
_OPTION_WORDS = {
    "drop_nan=True": "--drop-nan",
    "columns=(x, y, z)": "--columns X Y Z",
    "columns must ": "--columns must ",
    # (the command has no option for the folds: more points is its other fix)
    "smaller blocks (spacing, shape) or fewer folds": "a smaller --block-size, or "
    "more points",
    "smaller blocks (spacing, shape)": "a smaller --block-size",
    "Reduce n_components.": "Use a smaller --n-components.",
}


def user_error(exc):
    """The one-line message of a user error, or None for a bug."""
    if not any(isinstance(exc, kind) and ours(exc) for kind, ours in _USER_ERRORS):
        return None
    if isinstance(exc, OSError) and exc.strerror and exc.filename:
        message = f"{exc.strerror}: {os.fspath(exc.filename)!r}"
    else:
        message = str(exc)
    for words, option in _OPTION_WORDS.items():
        message = message.replace(words, option)
    return " ".join(message.split()) or type(exc).__name__


def show_warning(
    message, category, filename, lineno, file=None, line=None, *, command=None
):
    """Show a warning as one line, ``rmr: warning: ...``, in the words of
    ``command`` (the one running) where the Python API's would point
    elsewhere."""
    text = " ".join(str(message).split())
    if category.__name__ == "OutsideDomainWarning":  # without importing numpy
        text = _outside_domain(text, command)
    print(f"rmr: warning: {text}", file=sys.stderr)


def _outside_domain(text, command):
    """The outside-domain warning for the command line: how many points, and
    what to do about them with ``command``."""
    match = re.match(r"(\d+) of the (\d+) points", text)
    if match is None:
        return text
    far, total = match.groups()
    if command == "grid":
        # It warns only without a mask (predict_grid masks them silently).
        fix = (
            "; rmr grid leaves such cells empty with --mask-distance auto (the "
            "default) or D."
        )
    else:
        fix = ", so their predictions are guesses (rmr info MODEL shows domain_)."
    return (
        f"{far} of {total} points lie outside the training domain, where the "
        f"model follows no data{fix}"
    )
