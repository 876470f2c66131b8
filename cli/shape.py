"""``qft shape``: the interactive loop-shaping page (needs the ``[shape]`` extra: Bokeh)."""

from __future__ import annotations

import click

__all__ = ["shape"]


@click.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option("--port", type=click.IntRange(0, 65535), default=0, show_default=True,
              help="TCP port on 127.0.0.1 (0: a free one).")
@click.option("--no-browser", "no_browser", is_flag=True, help="Print the URL only; do not open a browser.")
@click.option("--out", "out", type=click.Path(dir_okay=False), default=None, metavar="FILE",
              help="Where 'save' writes the spec (default: a name typed in the page, inside the spec's folder).")
def shape(spec, port, no_browser, out):
    """Shape the loop interactively in the browser: bounds, loop, margins, checks, save.

    Serves http://127.0.0.1:PORT/shape until Ctrl-C (or SIGTERM); exit 0 then.
    """
    import os

    try:
        import bokeh  # noqa: F401
    except ImportError:
        raise click.UsageError("qft shape needs Bokeh: pip install 'qft-toolkit[shape]'") from None
    from qft.outdir import check_output_file
    from qft.shape.server import serve

    from .main import _say

    if out is not None:
        check_output_file(out, option="--out")
        out = os.path.abspath(out)
    try:
        serve(spec, port=port, open_browser=not no_browser, out=out, echo=_say)
    except OSError as exc:          # the port is taken (or not ours to bind): a usage error, not a bug
        if exc.errno is None or getattr(exc, "filename", None):
            raise
        raise click.BadParameter(f"cannot listen on 127.0.0.1:{port}: {exc.strerror}", param_hint="--port") from None
