"""``qft shape``: interactive loop shaping in the browser (Bokeh server, optional extra ``[shape]``).

The model (:mod:`qft.shape.model`: edits -> loop -> guidance) needs no Bokeh;
the page (:mod:`qft.shape.app`) and the server (:mod:`qft.shape.server`)
import Bokeh when they are used, so ``import qft`` never does.

From Jupyter, one call shows the same page in the notebook::

    import qft.shape
    qft.shape.notebook("specs/pitch.yaml")
"""

from __future__ import annotations

from typing import Any

__all__ = ["notebook"]


def notebook(spec: str, notebook_url: str = "localhost:8888", **kw: Any) -> Any:
    """Show the shaping page for ``spec`` inside a Jupyter notebook (the same app as ``qft shape``).

    Parameters
    ----------
    spec : str
        Path of the spec file.
    notebook_url : str
        Where the notebook server runs (host:port), allowed as the websocket origin.
    **kw
        Passed to :func:`qft.shape.app.make_application` (``out``: the save target).
    """
    from .server import show_in_notebook

    return show_in_notebook(spec, notebook_url=notebook_url, **kw)
