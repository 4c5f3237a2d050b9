"""The ``rotcli`` command line: thin click commands over the library.

Each command lives in its own module (``rotcli.cli.<name>``, attribute
``command``) and is imported only when it runs, so ``rotcli matrix`` never pays
for trimesh, pyrender or OpenImageIO. This package is the only place that turns
:class:`rotcli.errors.RotcliError` into exit codes and prints to the terminal.
"""

import importlib
import os
import sys
import warnings

# rotcli's matrix products are (n, 3) @ (3, 3): BLAS threads only add start-up and
# contention (measured: GLB bake 1.10 s -> 0.57 s single-threaded on 2 busy cores).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import click

from rotcli import errors

#: Command name -> one-line summary (shown by ``rotcli --help`` without importing the command).
COMMANDS = {
    "matrix": "Print the 4x4 matrix of one or more rotation specs.",
    "explain": "Show one rotation every way: quaternion, axis-angle, Euler, ...",
    "apply": "Rotate mesh files (STL, OBJ, glTF/GLB, ...) losslessly.",
    "render": "Render a mesh before and after a rotation to an image.",
    "compare": "Compare two images like idiff (golden-image checks).",
    "info": "Report counts, bounds and manifold properties of a mesh file.",
    "doctor": "Report the versions and OpenGL support (paste it into bug reports).",
}

#: Exit code for each library error class; the first matching entry wins.
EXIT_CODES = (
    (errors.CheckFailed, 1),
    (errors.UsageError, 2),
    (errors.InputError, 3),
    (errors.OutputError, 4),
    (errors.RotcliError, 1),
)


def exit_code_for(exc):
    """The documented exit code of a library error."""
    return next(code for cls, code in EXIT_CODES if isinstance(exc, cls))


def batch_exit_code(current, exc):
    """A batch's exit code once one more file failed with ``exc``: the first failure's code stays."""
    return current or exit_code_for(exc)


class LazyGroup(click.Group):
    """A click group whose subcommands are imported on first use."""

    def list_commands(self, ctx):
        return [name for name in COMMANDS if _command_module_exists(name)]

    def get_command(self, ctx, name):
        if name not in COMMANDS or not _command_module_exists(name):
            return None
        return importlib.import_module(f"rotcli.cli.{name}").command

    def format_commands(self, ctx, formatter):
        rows = [(name, COMMANDS[name]) for name in self.list_commands(ctx)]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


def _command_module_exists(name):
    return os.path.exists(os.path.join(os.path.dirname(__file__), f"{name}.py"))


@click.group(
    cls=LazyGroup,
    invoke_without_command=True,
    no_args_is_help=True,
    context_settings={"help_option_names": ["-h", "--help"]},
)
@click.option(
    "--version",
    "show_version",
    is_flag=True,
    help="Show rotcli's version (first line: rotcli X.Y.Z), Python's and the dependencies', and exit.",
)
@click.option("--json", "as_json", is_flag=True, help="With --version: print the versions as one JSON object.")
@click.option("--debug", is_flag=True, envvar="ROTCLI_DEBUG", help="Show tracebacks for errors.")
@click.pass_context
def cli(ctx, show_version, as_json, debug):
    """Rotate mesh files losslessly and render before/after pictures.

    Angles are degrees unless suffixed (rad, turn); rotations are active, with
    column vectors (p' = M p); several specs apply first to last.

    Example:

        rotcli matrix y:90

        rotcli apply part.stl -r zup-to-yup -o part-yup.stl
    """
    ctx.obj = {"debug": debug}
    if show_version:
        # metadata only (rotcli.ops.doctor.environment imports no dependency): as fast as a bare version line
        from rotcli.ops.doctor.environment import stack_versions, version_lines

        found = stack_versions()
        if as_json:
            from rotcli.cli.output import echo_json

            echo_json(found)
        else:
            click.echo("\n".join(version_lines(found)))
        ctx.exit(0)
    if as_json:
        raise click.UsageError("--json before a command goes with --version; a command's --json follows its name")
    if ctx.invoked_subcommand is None:
        raise click.UsageError("Missing command.")


def main(argv=None):
    """Run the CLI and return its exit code (never raises for user errors).

    Standard output goes through :func:`rotcli.cli.output.checked_stdout`;
    a reader that goes away ends the run with 141 (128 + SIGPIPE) and nothing
    on stderr, like ``cat``; SIGINT, SIGTERM, SIGHUP and SIGQUIT remove
    temporary files and end it with 128 + N (:mod:`rotcli.interrupt`).
    """
    from rotcli.cli.output import StdoutClosed, checked_stdout
    from rotcli.interrupt import Interrupted, raising_on_signals

    args = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in args or os.environ.get("ROTCLI_DEBUG") not in (None, "", "0")
    with warnings.catch_warnings(), raising_on_signals():
        warnings.simplefilter("always", errors.RotcliWarning)
        if not debug:
            # numpy's floating-point notes (a NaN cast, an overflow) are not messages for users:
            # stderr holds only rotcli: lines, and bad values are refused as input errors
            warnings.simplefilter("ignore", RuntimeWarning)
        warnings.showwarning = _show_warning
        try:
            with checked_stdout():
                result = cli.main(args, prog_name="rotcli", standalone_mode=False)
        except click.exceptions.Exit as exc:
            return exc.exit_code
        except (StdoutClosed, BrokenPipeError):
            # the reader went away (`| head`): stop at once and quietly, like other Unix tools
            _silence_stdout()
            return 141
        except Interrupted as exc:
            _remove_temporaries()
            _print_error(str(exc))
            return exc.exit_code
        except (click.exceptions.Abort, KeyboardInterrupt):
            _remove_temporaries()
            _print_error("interrupted by SIGINT")
            return 130
        except click.ClickException as exc:
            _print_error(_click_message(exc))
            return exc.exit_code
        except errors.RotcliError as exc:
            if debug:
                import traceback

                traceback.print_exc()
            _print_error(str(exc))
            return exit_code_for(exc)
        except Exception as exc:  # a bug: still one line unless --debug
            if debug:
                raise
            _print_error(f"internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback)")
            return 70
    return result if isinstance(result, int) else 0


def _silence_stdout():
    """Point standard output at /dev/null, so that no later flush (at interpreter exit) can fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (AttributeError, OSError, ValueError):
        pass


def _remove_temporaries():
    """Remove temporaries an interrupted write left (only if :mod:`rotcli.atomic` was ever used)."""
    atomic = sys.modules.get("rotcli.atomic")
    if atomic is not None:
        atomic.remove_temporaries()


def _click_message(exc):
    message = exc.format_message()
    ctx = getattr(exc, "ctx", None)
    if isinstance(exc, click.UsageError) and ctx is not None:
        message += f" (see '{ctx.command_path} --help')"
    return message


def _print_error(message):
    text = " ".join(str(message).split("\n"))
    click.echo(f"rotcli: error: {text}", err=True)


def _show_warning(message, category, filename, lineno, file=None, line=None):
    if issubclass(category, errors.RotcliWarning):
        text = " ".join(str(message).split("\n"))
        click.echo(f"rotcli: warning: {text}", err=True)
    else:
        (file or sys.stderr).write(warnings.formatwarning(message, category, filename, lineno, line))
