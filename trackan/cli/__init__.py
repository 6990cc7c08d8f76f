"""The ``trackan`` command: a thin typer shell over the library (one module per command)."""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import typer

from trackan._version import __version__
from trackan.cli import _batch, _compare, _identify, _io, _replay, _report, _sweep
from trackan.cli._common import CONTEXT_SETTINGS, check_output, outputs_checked

__all__ = ["app", "main"]

app = typer.Typer(
    name="trackan",
    help="Analyse tracked-robot field logs and replay AITSM/SMC/PID drive controllers offline.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # plain help text: rich markup would eat bracketed content such as [s] or [aitsm]
    rich_markup_mode=None,
    context_settings=CONTEXT_SETTINGS,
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
app.command("compare")(_compare.compare_cmd)
#: ROS 2 formats of ``simulate`` write a bag folder at ``-o``.
_FOLDER_FORMATS = ("ros2", "ros2-mcap")


def _import_outputs(opts: Mapping[str, Any]) -> None:
    check_output(opts.get("out"), "-o")


def _simulate_outputs(opts: Mapping[str, Any]) -> None:
    """A bag folder is written over only when it is one (the writer replaces it whole)."""
    out = opts.get("out")
    folder = opts.get("fmt") in _FOLDER_FORMATS
    check_output(out, "-o", folder=folder)
    if folder and isinstance(out, Path) and out.is_dir() and not (out / "metadata.yaml"
                                                                  ).is_file():
        # lazy: the command loads the library when it runs (start-up)
        from trackan.errors import OutputError

        raise OutputError(f"-o {out}: is a folder that is not a ROS 2 bag; not replaced")


app.command("info")(_io.info_cmd)
app.command("map")(outputs_checked(_io.map_cmd, lambda o: check_output(o.get("out"), "-o")))
# `import` and `simulate` live in _io.py; their outputs are checked here, before they run
app.command("import")(outputs_checked(_io.import_cmd, _import_outputs))
app.command("simulate")(outputs_checked(_io.simulate_cmd, _simulate_outputs))


def main() -> None:
    """Entry point of the ``trackan`` console script and ``python -m trackan``."""
    app(prog_name="trackan")


if __name__ == "__main__":  # pragma: no cover
    main()
    sys.exit(0)
