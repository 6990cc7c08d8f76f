"""The ``trackan`` command: a thin typer shell over the library (one module per command)."""

from __future__ import annotations

import sys

import typer

from trackan._version import __version__
from trackan.cli import _batch, _identify, _io, _replay, _report, _sweep

__all__ = ["app", "main"]

app = typer.Typer(
    name="trackan",
    help="Analyse tracked-robot field logs and replay AITSM/SMC/PID drive controllers offline.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"trackan {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """trackan: field-log analysis and controller replay for tracked robots."""


app.command("replay")(_replay.replay_cmd)
app.command("identify")(_identify.identify_cmd)
app.command("sweep")(_sweep.sweep_cmd)
app.command("batch")(_batch.batch_cmd)
app.command("report")(_report.report_cmd)
app.command("info")(_io.info_cmd)
app.command("import")(_io.import_cmd)
app.command("simulate")(_io.simulate_cmd)


def main() -> None:
    """Entry point of the ``trackan`` console script and ``python -m trackan``."""
    app(prog_name="trackan")


if __name__ == "__main__":  # pragma: no cover
    main()
    sys.exit(0)
