"""The `owmm` command line: one entry point, a sub-command per job (docs/design.md §6).

Errors a user can cause are one line on stderr and exit code 2; a failed check or a
regression exits 1; never a traceback for a user mistake.
"""

from __future__ import annotations

import sys
from typing import Any

import typer

from owmm_cli import (
    compare,
    convert,
    demo,
    export_sft,
    layout,
    logs,
    record,
    replay,
    serve,
    synth,
    view,
)
from owmm_logs.errors import OwmmError
from owmm_logs.printable import printable

app = typer.Typer(
    name="owmm",
    help="Record, replay, inspect and synthesise data from open-world mobile manipulation "
         "(OWMM) agent episodes, kept as ROS 2 MCAP logs.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="markdown",   # docstring paragraphs re-flow to the terminal width
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _register(app: typer.Typer) -> None:
    """Every command of `owmm`, in the order `owmm --help` lists them.

    Commands that drive a source or a consumer (record, replay, view …) import it inside
    the command function, so `owmm --help` stays fast and light.
    """
    app.command("convert", help=convert.HELP)(convert.convert_cmd)
    app.command("info")(logs.info_cmd)
    app.command("check")(logs.check_cmd)
    app.command("recover")(logs.recover_cmd)
    app.command("demo")(demo.demo_cmd)
    app.command("export-sft")(export_sft.export_sft_cmd)
    app.command("record")(record.record_cmd)
    app.command("synth")(synth.synth_cmd)
    app.command("replay")(replay.replay_cmd)
    app.command("compare")(compare.compare_cmd)
    app.command("view", help=view.HELP)(view.view_cmd)
    app.command("serve", help=serve.HELP)(serve.serve_cmd)
    app.command("layout", help=layout.HELP)(layout.layout_cmd)


_register(app)


def _usage_errors() -> tuple[type[BaseException], ...]:
    # typer vendors click (typer._click) in recent releases and uses click itself in older
    # ones; its usage errors derive from TyperException / click.ClickException.
    out: list[type[BaseException]] = []
    base = getattr(getattr(typer, "exceptions", None), "TyperException", None)
    if base is not None:
        out.append(base)
    try:
        import click
        out.append(click.ClickException)
    except ImportError:  # pragma: no cover
        pass
    return tuple(out)


_USAGE_ERRORS = _usage_errors()


def usage_line(e: BaseException) -> str:
    """A usage error as one line: click's message and where to read the command's help."""
    message = e.format_message() if hasattr(e, "format_message") else str(e)
    ctx, names = getattr(e, "ctx", None), []
    while ctx is not None and ctx.parent is not None:
        names.append(ctx.info_name)
        ctx = ctx.parent
    where = f" (see '{' '.join(['owmm', *reversed(names)])} -h')" if ctx is not None else ""
    return printable(" ".join(message.split())) + where


def main(argv: list[str] | None = None) -> None:
    try:
        rv: Any = app(args=argv, standalone_mode=False)
    except typer.Exit as e:
        sys.exit(getattr(e, "exit_code", 0))
    except typer.Abort:
        typer.echo("owmm: interrupted", err=True)
        sys.exit(130)
    except _USAGE_ERRORS as e:   # bad arguments: click's message as one line, exit 2
        typer.echo(f"owmm: error: {usage_line(e)}", err=True)
        sys.exit(getattr(e, "exit_code", 2))
    except OwmmError as e:
        typer.echo(f"owmm: error: {printable(e)}", err=True)
        sys.exit(e.exit_code)
    except OSError as e:   # a path the user gave cannot be read or written
        where = e.filename if e.filename is not None else "owmm"
        typer.echo(f"owmm: error: {printable(where)}: {printable(e.strerror or e)}", err=True)
        sys.exit(2)
    except KeyboardInterrupt:
        typer.echo("owmm: interrupted", err=True)
        sys.exit(130)
    except BrokenPipeError:
        sys.exit(1)
    sys.exit(rv if isinstance(rv, int) else 0)


if __name__ == "__main__":  # pragma: no cover
    main()
