"""What every command that takes many files shares: ``--jobs``, ``--scheduler``, the progress bar."""

import sys

import click


def batch_options(*, jobs_help, scheduler_help):
    """Add ``--jobs/-j``, ``--scheduler`` and ``--scheduler-timeout`` to a command, with its own help texts."""

    def decorate(command):
        for option in reversed(
            (
                click.option("--jobs", "-j", type=click.IntRange(1, 256), default=1, show_default=True, help=jobs_help),
                click.option("--scheduler", metavar="ADDRESS|auto", help=scheduler_help),
                click.option(
                    "--scheduler-timeout",
                    type=click.FloatRange(min=0, min_open=True),
                    default=5.0,
                    show_default=True,
                    metavar="SECONDS",
                    help="Give up reaching the scheduler after this long (exit 4).",
                ),
            )
        ):
            command = option(command)
        return command

    return decorate


def cluster_executor(scheduler, timeout, jobs, inputs, output):
    """The Dask executor of ``--scheduler``, after refusing what a cluster cannot do."""
    from rotcli.errors import UsageError
    from rotcli.ops.run.cluster import cluster_executor as dask_executor

    if "-" in inputs or output == "-":
        raise UsageError("--scheduler needs file inputs and outputs: the workers read and write paths, not '-'")
    return dask_executor(scheduler, timeout, jobs=jobs)


def progress(outcomes, total, show, label):
    """The outcomes, with a progress bar on stderr when ``show``."""
    if not show:
        yield from outcomes
        return
    with click.progressbar(outcomes, length=total, label=label, file=sys.stderr) as bar:
        yield from bar
