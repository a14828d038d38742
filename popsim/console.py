"""The command line's process: every error in one line that names the option or argument as
the user wrote it, popsim's warnings as one line each, Ctrl-C and SIGTERM that keep what is
saved, and output streams that can print popsim's units."""

from __future__ import annotations

import os
import re
import signal
import sys
import traceback
import warnings
from pathlib import Path

import typer


def _click_exception(name: str) -> type[Exception]:
    """A click exception class, found through typer's public BadParameter (typer carries its
    own copy of click, so the public click package's classes are not the ones it raises)."""
    return next(cls for cls in typer.BadParameter.__mro__ if cls.__name__ == name)


USAGE_ERROR = _click_exception("UsageError")
NO_ARGS_IS_HELP = ("NoArgsIsHelpError", "NoArgsIsHelp")  # click's name for "show the help"
DEBUG_VARIABLE = "POPSIM_DEBUG"  # set (to anything but 0) to see tracebacks
# the library's names for what the command line takes under another name
PYTHON_NAMES = {"sets": "set", "wide": "results", "prostheses": "prosthesis"}
debug = os.environ.get(DEBUG_VARIABLE, "0") not in ("", "0")


def fail(message: str, code: int = 2) -> None:
    print(f"popsim: error: {message}", file=sys.stderr)
    sys.exit(code)


def show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """popsim's own warnings as one line each; the rest of the libraries' stay quiet unless
    --debug is given."""
    from popsim.errors import PopsimWarning
    if issubclass(category, PopsimWarning):
        print(f"popsim: warning: {message}", file=sys.stderr)
    elif debug:
        print(warnings.formatwarning(message, category, filename, lineno, line),
              file=sys.stderr, end="")


INTERRUPTED = 130  # the exit code of a run ended by Ctrl-C or SIGTERM


def interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def say_interrupted(out: Path, what: str, dataset: bool = False) -> None:
    """What an interrupted run leaves: its finished chunks to resume, or nothing yet."""
    if dataset:
        from popsim.cluster.dataset import DatasetStore as Store
    else:
        from popsim.io.chunks import ChunkStore as Store
    progress_saved = Store.saved_parts(out)
    if progress_saved:
        print(f"\ninterrupted: the {len(progress_saved)} finished {what} are kept in "
              f"{out}.parts; rerun the same command with --resume to complete it",
              file=sys.stderr)
    else:
        import shutil
        from popsim.io.chunks import parts_directory
        shutil.rmtree(parts_directory(out), ignore_errors=True)  # its manifest only
        print(f"\ninterrupted before any of the {what} was finished: nothing was saved (rerun "
              "the same command to start again)", file=sys.stderr)
    end_interrupted()


def end_interrupted() -> None:
    """Exit 130. A kernel call the signal cut short runs on in a thread of its own
    (popsim.solver.call_interruptibly); whatever was saved is saved and the locks are
    released by now, so the process ends at once rather than wait for it."""
    solver = sys.modules.get("popsim.solver")
    if solver is not None and solver.kernel_running():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(INTERRUPTED)
    sys.exit(INTERRUPTED)


def fail_interrupted() -> None:
    print("popsim: error: interrupted", file=sys.stderr)
    end_interrupted()


def invoked_command(command, argv: list[str]):
    """The (sub)command of the click ``command`` the arguments name: it, a group or a
    command."""
    node = command
    for arg in argv:
        if arg.startswith("-"):
            continue
        sub = getattr(node, "commands", {}).get(arg)
        if sub is None:
            break
        node = sub
    return node


def field_name(command, field: str, argv: list[str]) -> str:
    """How the user wrote the argument a library error names: the invoked command's option
    (``steady_tol`` -> --steady-tol, ``sets`` -> --set) or argument (``results`` -> argument
    RESULTS), from typer's own parameters; the field itself where no parameter takes it."""
    wanted = field.lower().replace("-", "_")
    wanted = PYTHON_NAMES.get(wanted, wanted)
    for param in getattr(invoked_command(command, argv), "params", ()):
        if param.name in (wanted, wanted + "_", wanted.removesuffix("s")):
            if param.param_type_name == "argument":
                return f"argument {param.metavar or param.name.upper()}"
            return max(param.opts, key=len)
    return field


def printable_streams() -> None:
    """Standard output and error that cannot encode popsim's units and signs (an ASCII
    terminal: LC_ALL=C without UTF-8 mode) write them as escapes instead of failing."""
    for stream in (sys.stdout, sys.stderr):
        try:
            "\u00b1\u00b5\u00b2\u2013".encode(stream.encoding or "ascii")
        except (UnicodeEncodeError, LookupError):
            try:
                stream.reconfigure(errors="backslashreplace")
            except (AttributeError, ValueError):  # not a text stream popsim can reconfigure
                pass


def matplotlib_config_quietly() -> None:
    """Where matplotlib's configuration folder cannot be created (an unwritable or missing
    home), point MPLCONFIGDIR at a temporary folder, as matplotlib would itself, so that its
    two warning lines about it do not precede popsim's output."""
    if os.environ.get("MPLCONFIGDIR"):
        return
    try:
        base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
        folder = Path(os.path.abspath(Path(base) / "matplotlib"))
        while not folder.exists() and folder != folder.parent:  # what matplotlib would create
            folder = folder.parent
        if folder.is_dir() and os.access(folder, os.W_OK | os.X_OK):
            return
    except (OSError, RuntimeError):  # RuntimeError: no home directory at all
        pass
    import atexit
    import shutil
    import tempfile
    os.environ["MPLCONFIGDIR"] = tempfile.mkdtemp(prefix="popsim-matplotlib-")
    atexit.register(shutil.rmtree, os.environ["MPLCONFIGDIR"], ignore_errors=True)


CHOICE_ERROR = re.compile(r"Invalid value for '([^']+)': (?:Value error, )?'(.*?)' is not "
                          r"one of (.*?)\.?$")


def choice_message(err) -> str | None:
    """A bad choice (--grade sever) in popsim's words, with the nearest choice; None for
    other usage errors."""
    from popsim.errors import did_you_mean
    found = CHOICE_ERROR.match(err.format_message().strip())
    if found is None:
        return None
    option, given, listed = found.groups()
    names = re.findall(r"'([^']*)'", listed)
    return (f"{option} must be one of {', '.join(names)} (got {given!r}"
            f"{did_you_mean(given, names)})")


def run_app(app: typer.Typer, argv: list[str] | None = None) -> None:
    """Run the typer ``app``: bad input ends in one line and exit code 2 (naming the option or
    argument as the user wrote it), a run that cannot give its result in one line and exit
    code 1, Ctrl-C or SIGTERM in exit code 130; --debug (or POPSIM_DEBUG=1) shows the
    traceback of anything unexpected."""
    from popsim.errors import InputError, RunFailed

    printable_streams()
    matplotlib_config_quietly()
    global debug
    debug = os.environ.get(DEBUG_VARIABLE, "0") not in ("", "0")
    command = typer.main.get_command(app)
    previous = warnings.showwarning
    warnings.showwarning = show_warning
    if signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:  # a kill ends as Ctrl-C does:
        signal.signal(signal.SIGTERM, interrupt)          # what is saved stays, locks go
    try:
        code = command.main(args=argv, prog_name="popsim", standalone_mode=False)
        if code == INTERRUPTED:  # typer turns a KeyboardInterrupt into a returned 130
            raise KeyboardInterrupt
    except InputError as err:
        got = "" if err.got is None else f" (got {err.got!r})"
        name = field_name(command, err.field, sys.argv[1:] if argv is None else argv)
        fail(f"{name} must be {err.allowed}{got}")
    except USAGE_ERROR as err:
        if type(err).__name__ in NO_ARGS_IS_HELP:
            command.main(args=["--help"], prog_name="popsim", standalone_mode=False)
            sys.exit(0)
        fail(choice_message(err) or err.format_message().replace("\n", " "))
    except (typer.Abort, KeyboardInterrupt):
        fail_interrupted()
    except RunFailed as err:
        fail(str(err), 1)
    except MemoryError:
        if debug:
            raise
        fail("out of memory (a smaller --n or --chunk-size needs less)", 1)
    except Exception as err:  # anything else is popsim's fault: one line, the traceback on ask
        if debug:
            raise
        where = traceback.extract_tb(err.__traceback__)[-1]
        first = str(err).splitlines()[0] if str(err) else ""
        fail(f"internal error, {type(err).__name__}: {first}"
              f" (at {Path(where.filename).name}:{where.lineno}; {DEBUG_VARIABLE}=1 shows the "
              "traceback)", 1)
    finally:
        warnings.showwarning = previous
