# mypy: disable-error-code="attr-defined,arg-type,list-item"
# (bokeh.models builds its classes at import time; its type stubs list neither them nor their property types)
"""The ``qft shape`` page: a Bokeh document over a :class:`qft.shape.model.ShapeModel`.

Every widget callback runs one model edit inside :meth:`ShapePage.guard`: an
edit the model refuses (a bad value, a pole on a design frequency, an
expression the whitelist parser rejects) shows its message in the page's
status line and changes nothing; no exception reaches the server.  Slow work
(the auto design, the box certificate) runs in a worker thread and reports
back through ``doc.add_next_tick_callback``.

Bokeh is imported here (and only when the page is built).
"""

from __future__ import annotations

import html
import math
import os
import threading
import time
import traceback
from collections.abc import Callable
from contextlib import contextmanager
from typing import Any

import numpy as np
from bokeh.layouts import column, row
from bokeh.models import (
    Button,
    ColumnDataSource,
    Div,
    HoverTool,
    LabelSet,
    Legend,
    LegendItem,
    PointDrawTool,
    Range1d,
    Select,
    Slider,
    TabPanel,
    Tabs,
    TextInput,
)
from bokeh.plotting import figure

from ..chartgeom import bound_polylines, colour, label_anchors, m_circles
from ..errors import QFTError
from ..realize import ROLLOFFS
from .chart import forbidden_quads
from .elements import KINDS, POSITIVE_FIELDS, ShapeEditError, fields
from .model import CONTROLLER, PREFILTER, ShapeModel, step_response

__all__ = ["ShapePage", "build_document", "CONTROLLER_ROWS", "PREFILTER_ROWS"]

#: Editing rows made for the controller and the prefilter (more elements are edited as an expression).
CONTROLLER_ROWS, PREFILTER_ROWS = 12, 8
#: Most fields of one element (pidd2: k2, k1, k0, ki).
MAX_FIELDS = 4
#: Pause (ms) after an edit before the dense check's exact stability count is computed ahead.
IDLE_MS = 400
#: How far (dB) above and below each design-frequency point the admissible gain band is drawn.
BAND_DRAWN_DB = 12.0

_CSS_TABLE = ("<style>table.qft{border-collapse:collapse;font:12px monospace}"
              "table.qft td,table.qft th{border-bottom:1px solid #ddd;padding:2px 4px;text-align:right;font-size:11px}"
              "td.bad{color:#c00;font-weight:bold}td.ok{color:#070}</style>")


def _fmt_db(x: float | None, plus: bool = True) -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and math.isnan(x):
        return "none allowed"
    if x == math.inf:
        return "inf"
    if x == -math.inf:
        return "-inf"
    return f"{x:+.2f}" if plus else f"{x:.2f}"


def _fmt_needed(x: float | None) -> str:
    return "none allowed" if x is None else _fmt_db(x)


def _fmt_num(x: Any) -> str:
    if isinstance(x, int):
        return str(x)
    return f"{float(x):.6g}"


class ShapePage:
    """The widgets and plots of one browser session, bound to one :class:`ShapeModel`.

    Parameters
    ----------
    model : ShapeModel
    out : str, optional
        The save target (``--out``); else a name typed in the page, inside the spec's folder.
    on_saved : callable, optional
        Called with the path after each save (the CLI prints it).
    """

    def __init__(self, model: ShapeModel, out: str | None = None,
                 on_saved: Callable[[str], None] | None = None):
        self.model = model
        self.out = out
        self.on_saved = on_saved
        self._busy = False                 # a programmatic widget update is in progress
        self._worker: threading.Thread | None = None
        self._cancel = threading.Event()
        self.doc: Any = None
        self._pool: dict[str, list] = {}
        self.auto_budget_s = 20.0          # the Auto button's search budget (s)
        self._idle_token: object = None
        self.last_verdict: str | None = None
        self.timings_ms: dict[str, float] = {}
        self._build()

    # ------------------------------------------------------------------ helpers
    @contextmanager
    def guard(self, what: str):
        """Run one edit: a refused edit or any error becomes the status message; the server never stops."""
        try:
            yield
        except (ShapeEditError, QFTError, ValueError, ArithmeticError) as exc:
            self.message(f"{what}: {exc}", error=True)
        except Exception as exc:   # noqa: BLE001 - a bug must not stop the server: say it in the page
            traceback.print_exc()
            self.message(f"{what}: internal error ({type(exc).__name__}: {exc})", error=True)

    def message(self, text: str, error: bool = False) -> None:
        colour = "#b00" if error else "#333"
        self.status.text = f'<span style="color:{colour}">{html.escape(text)}</span>'

    def edit(self, what: str, fn: Callable[[], Any], structural: bool = False) -> None:
        """Apply ``fn`` (a model edit) and refresh the page; errors become messages."""
        if self._busy:
            return
        t0 = time.perf_counter()
        ok = False
        with self.guard(what):
            fn()
            ok = True
        if ok:
            self.refresh(structural=structural)
            self.message(f"{what}: ok")
        else:
            self.refresh()                      # put the widgets back to the state's values
        self.timings_ms["edit"] = 1e3 * (time.perf_counter() - t0)

    # ------------------------------------------------------------------- build
    def _build(self) -> None:
        m = self.model
        p = m.problem
        self.status = Div(text="", css_classes=["qft-status"], width=900)
        self.verdict = Div(text="<b>check:</b> not run", css_classes=["qft-verdict"], width=900)
        title = Div(text=f"<h2 style='margin:4px 0'>qft shape: {html.escape(p.name)}</h2>"
                         f"<span style='color:#666'>{html.escape(m.source or '')}</span>", width=900)

        # toolbar
        self.undo_btn = Button(label="Undo", width=70, css_classes=["qft-undo"])
        self.redo_btn = Button(label="Redo", width=70, css_classes=["qft-redo"])
        self.dense_btn = Button(label="Dense check", width=110, button_type="primary", css_classes=["qft-dense"])
        self.cert_btn = Button(label="Certify (qft check --certify)", width=210, css_classes=["qft-certify"])
        self.auto_btn = Button(label="Auto", width=70, css_classes=["qft-auto"])
        self.cancel_btn = Button(label="Cancel", width=70, disabled=True, css_classes=["qft-cancel"])
        default_name = "" if self.out else os.path.basename(m.save_path(None))
        self.save_name = TextInput(value=self.out or default_name, width=230, css_classes=["qft-save-name"],
                                   disabled=self.out is not None)
        self.save_btn = Button(label="Save", width=70, button_type="success", css_classes=["qft-save"])
        self.undo_btn.on_click(lambda: self.edit("undo", m.undo, True))
        self.redo_btn.on_click(lambda: self.edit("redo", m.redo, True))
        self.dense_btn.on_click(self.run_dense_check)
        self.cert_btn.on_click(self.run_certify)
        self.auto_btn.on_click(self.run_auto)
        self.cancel_btn.on_click(self._cancel.set)
        self.save_btn.on_click(self.run_save)
        toolbar = row(self.undo_btn, self.redo_btn, self.dense_btn, self.cert_btn, self.auto_btn, self.cancel_btn,
                      self.save_name, self.save_btn)

        # element editors
        self.lists = {t: column(*self._build_pool(t, n), css_classes=[f"qft-{t}-list"])
                      for t, n in ((CONTROLLER, CONTROLLER_ROWS), (PREFILTER, PREFILTER_ROWS))}
        self.overflow = {t: Div(text="", css_classes=[f"qft-{t}-overflow"]) for t in (CONTROLLER, PREFILTER)}
        self.add_kind = {t: Select(value="real_zero", options=list(KINDS), width=130,
                                   css_classes=[f"qft-add-kind-{t}"]) for t in (CONTROLLER, PREFILTER)}
        self.add_btn = {t: Button(label="Add", width=60, css_classes=[f"qft-add-{t}"]) for t in (CONTROLLER, PREFILTER)}
        for t in (CONTROLLER, PREFILTER):
            self.add_btn[t].on_click(lambda t=t: self.edit(f"add {self.add_kind[t].value}",
                                                         lambda: m.add_element(t, self.add_kind[t].value), True))
        self.expr_input = {t: TextInput(title=f"{t} as an expression in s (Enter to set)", width=400,
                                        css_classes=[f"qft-expr-{t}"]) for t in (CONTROLLER, PREFILTER)}
        for t in (CONTROLLER, PREFILTER):
            self.expr_input[t].on_change("value", lambda attr, old, new, t=t: self.edit(
                f"{t} expression", lambda: m.set_expression(t, new), True))
        self.rolloff = Select(title="realization roll-off", value=(m.state.realization.rolloff
                                                                   if m.state.realization else "none"),
                              options=list(ROLLOFFS), width=150, css_classes=["qft-rolloff"])
        self.rolloff_wf = TextInput(title="wf (rad/s)", width=110, css_classes=["qft-rolloff-wf"],
                                    value=_fmt_num(m.state.realization.wf_rad_s) if m.state.realization
                                    and m.state.realization.wf_rad_s else "")
        self.rolloff.on_change("value", lambda a, o, n: self.edit("roll-off", lambda: m.set_realization(
            n, self.rolloff_wf.value)))
        self.rolloff_wf.on_change("value", lambda a, o, n: self.edit("roll-off wf", lambda: m.set_realization(
            self.rolloff.value if self.rolloff.value != "none" else "double_pole", n)))
        self.summary = Div(text="", css_classes=["qft-summary"], width=420)
        self.margins = Div(text="", css_classes=["qft-margins"], width=540)

        # Nichols chart
        self.freq_select = Select(title="bounds at", value="all",
                                  options=["all"] + [f"{w:g}" for w in p.frequencies], width=110,
                                  css_classes=["qft-freq"])
        self.spec_select = Select(title="spec", value="all", options=list(m.bounds.labels[-1:])
                                  + list(m.bounds.labels[:-1]), width=150, css_classes=["qft-spec"])
        self.freq_select.on_change("value", lambda a, o, n: self._safe_draw_bounds())
        self.spec_select.on_change("value", lambda a, o, n: self._safe_draw_bounds())
        self.nichols = figure(width=680, height=600, x_range=Range1d(-360, 0), y_range=Range1d(-60, 80),
                              x_axis_label="open-loop phase (deg)", y_axis_label="open-loop gain (dB)",
                              tools="pan,wheel_zoom,box_zoom,reset,save", active_scroll="wheel_zoom",
                              title="Nichols chart: bounds (solid: stay above, dashed: stay below), nominal loop",
                              css_classes=["qft-nichols"], output_backend="canvas", name="nichols")
        # few renderers: every model of the document is walked when a row of widgets is added
        mx, my, mlx, mly, mlt = [], [], [], [], []
        for mc in m_circles():
            for ph, mag in mc.branches:
                mx.append(list(map(float, ph)))
                my.append(list(map(float, mag)))
            mlx.append(mc.label_at[0])
            mly.append(mc.label_at[1])
            mlt.append(f"|T| {mc.text}")
        rm = self.nichols.multi_line(mx, my, color="#bbbbbb", line_dash="dotted", line_width=1)
        self.nichols.text(mlx, mly, text=mlt, text_font_size="7pt", text_color="#999999", x_offset=2)
        self.quads = ColumnDataSource(dict(left=[], right=[], bottom=[], top=[]))
        self.nichols.quad(source=self.quads, left="left", right="right", bottom="bottom", top="top",
                          fill_color="#d62728", fill_alpha=0.18, line_alpha=0)
        self.bounds_above = ColumnDataSource(dict(xs=[], ys=[], colour=[]))
        self.bounds_below = ColumnDataSource(dict(xs=[], ys=[], colour=[]))
        self.bound_labels = ColumnDataSource(dict(x=[], y=[], text=[], colour=[]))
        r1 = self.nichols.multi_line("xs", "ys", source=self.bounds_above, color="colour", line_width=2)
        r2 = self.nichols.multi_line("xs", "ys", source=self.bounds_below, color="colour", line_width=2,
                                     line_dash="dashed")
        self.nichols.text("x", "y", text="text", source=self.bound_labels, text_color="colour", text_font_size="8pt",
                          text_align="left", text_baseline="middle")
        items = [LegendItem(label="bound: stay above", renderers=[r1]),
                 LegendItem(label="bound: stay below", renderers=[r2]),
                 LegendItem(label="|T| contours", renderers=[rm])]
        self.band = ColumnDataSource(dict(x0=[], y0=[], x1=[], y1=[]))
        rb = self.nichols.segment("x0", "y0", "x1", "y1", source=self.band, line_color="#2ca02c", line_width=7,
                                  line_alpha=0.35)
        self.band_loops = ColumnDataSource(dict(xs=[], ys=[]))
        rbl = self.nichols.multi_line("xs", "ys", source=self.band_loops, color="#2ca02c", line_dash="dashdot",
                                      line_width=1.5)
        self.loop_src = ColumnDataSource(dict(x=[], y=[]), name="loop")
        rl = self.nichols.line("x", "y", source=self.loop_src, color="black", line_width=2)
        items += [LegendItem(label="nominal L0", renderers=[rl]),
                  LegendItem(label="admissible gain", renderers=[rb, rbl])]
        legend = Legend(items=items, click_policy="hide", label_text_font_size="8pt", spacing=0, padding=4,
                        location="bottom_left")
        self.nichols.add_layout(legend)
        self.points = ColumnDataSource(dict(x=[], y=[], label=[], colour=[], needed=[]), name="points")
        pts = self.nichols.scatter("x", "y", source=self.points, size=8, color="colour", line_color="black")
        self.nichols.add_layout(LabelSet(x="x", y="y", text="label", source=self.points, x_offset=6, y_offset=2,
                                         text_font_size="8pt"))
        self.nichols.add_tools(HoverTool(renderers=[pts], tooltips=[("omega", "@label"), ("needed dB", "@needed")]))
        self.worst = ColumnDataSource(dict(x=[], y=[], label=[]))
        self.nichols.scatter("x", "y", source=self.worst, marker="x", size=16, line_width=3, color="#d62728")
        self.nichols.add_layout(LabelSet(x="x", y="y", text="label", source=self.worst, x_offset=8, y_offset=-14,
                                         text_font_size="8pt", text_color="#d62728"))
        self.handles = ColumnDataSource(dict(x=[], y=[], label=[], index=[]), name="handles")
        hr = self.nichols.scatter("x", "y", source=self.handles, marker="square", size=11, fill_color="#ff7f0e",
                                  line_color="black", fill_alpha=0.8)
        self.nichols.add_layout(LabelSet(x="x", y="y", text="label", source=self.handles, x_offset=-6, y_offset=8,
                                         text_font_size="8pt", text_color="#ff7f0e"))
        drag = PointDrawTool(renderers=[hr], add=False, drag=True, description="drag an element's marker")
        self.nichols.add_tools(drag)
        self.nichols.toolbar.active_tap = drag
        self.nichols.toolbar.active_drag = drag        # dragging moves markers; pan from the toolbar or zoom
        self.handles.on_change("data", self._on_drag)

        # Bode and step panes
        self.bode = figure(width=540, height=300, x_axis_type="log", x_axis_label="omega (rad/s)",
                           y_axis_label="|L0| (dB)", title="Bode magnitude of the nominal loop",
                           tools="pan,wheel_zoom,box_zoom,reset", css_classes=["qft-bode"])
        self.bode_src = ColumnDataSource(dict(w=[], mag=[]))
        self.bode.line("w", "mag", source=self.bode_src, color="black", line_width=2)
        self.bode_pts = ColumnDataSource(dict(w=[], mag=[]))
        self.bode.scatter("w", "mag", source=self.bode_pts, size=6, color="#1f77b4")
        self.bode.line([float(self.model.omega_dense[0]), float(self.model.omega_dense[-1])], [0, 0], color="#999",
                       line_dash="dashed")
        self.step = figure(width=540, height=300, x_axis_label="t (s)", y_axis_label="y",
                           title="step responses F T of every plant against TL, TU",
                           tools="pan,wheel_zoom,box_zoom,reset", css_classes=["qft-step"])
        self.step_src = ColumnDataSource(dict(xs=[], ys=[]))
        self.step.multi_line("xs", "ys", source=self.step_src, color="#1f77b4", alpha=0.35)
        self.step_env = ColumnDataSource(dict(t=[], lo=[], up=[]))
        self.step.line("t", "lo", source=self.step_env, color="#d62728", line_width=2, line_dash="dashed")
        self.step.line("t", "up", source=self.step_env, color="#d62728", line_width=2, line_dash="dashed")
        self.step_note = Div(text="", width=560, css_classes=["qft-step-note"])
        self.pref = figure(width=540, height=300, x_axis_type="log", x_axis_label="omega (rad/s)",
                           y_axis_label="dB", title="|F T| of the plant family (band) against TL, TU",
                           tools="pan,wheel_zoom,box_zoom,reset", css_classes=["qft-prefilter-plot"])
        self.pref_src = ColumnDataSource(dict(w=[], lo=[], hi=[], tl=[], tu=[]))
        self.pref.varea("w", "lo", "hi", source=self.pref_src, fill_color="#1f77b4", fill_alpha=0.35,
                        legend_label="min..max |F T|")
        self.pref.line("w", "tl", source=self.pref_src, color="#d62728", line_dash="dashed", legend_label="TL")
        self.pref.line("w", "tu", source=self.pref_src, color="#d62728", legend_label="TU")
        self.pref.legend.location = "bottom_left"
        self.synth_btn = Button(label="Synthesize prefilter", width=170, css_classes=["qft-synthesize"])
        self.synth_btn.on_click(lambda: self.edit("synthesize prefilter", m.synthesize_prefilter, True))
        self.pref_note = Div(text="", width=560, css_classes=["qft-prefilter-note"])
        pref_panel = column(self.pref, self.pref_note, row(self.add_kind[PREFILTER], self.add_btn[PREFILTER],
                                                          self.synth_btn),
                            self.lists[PREFILTER], self.overflow[PREFILTER], self.expr_input[PREFILTER])
        self.tabs = Tabs(tabs=[TabPanel(child=column(self.margins), title="Margins"),
                               TabPanel(child=self.bode, title="Bode"),
                               TabPanel(child=column(self.step, self.step_note), title="Step"),
                               TabPanel(child=pref_panel, title="Prefilter")], css_classes=["qft-tabs"])
        self.tabs.on_change("active", lambda a, o, n: self._safe_secondary())

        left = column(Div(text="<b>Controller elements</b> (type a value, Enter; or slide; or drag the orange "
                               "markers on the chart)", width=420),
                      self.lists[CONTROLLER], self.overflow[CONTROLLER],
                      row(self.add_kind[CONTROLLER], self.add_btn[CONTROLLER]),
                      self.expr_input[CONTROLLER], row(self.rolloff, self.rolloff_wf), self.summary, width=420)
        centre = column(row(self.freq_select, self.spec_select), self.nichols)
        self.root = column(title, toolbar, self.status, self.verdict, row(left, centre, self.tabs))
        self._draw_bounds()
        self.refresh(structural=True)

    # ------------------------------------------------------------ element lists
    def _build_pool(self, target: str, n: int) -> list[Any]:
        """``n`` rows of editing widgets made once and relabelled per element (no model is made by an edit:
        adding models to a live document makes Bokeh walk every model, ~100 ms here)."""
        rows = []
        for i in range(n):
            head = Div(text="", width=105)
            inputs = []
            for j in range(MAX_FIELDS):
                ti = TextInput(value="", title="", width=80, visible=False,
                               css_classes=[f"qft-{target}-{i}-f{j}", f"qft-{target}-field"])
                ti.on_change("value", lambda a, o, n, i=i, j=j, target=target: self._field_typed(target, i, j, n))
                inputs.append(ti)
            sl = Slider(start=-2, end=2, value=0, step=0.005, title="log10", width=150, show_value=False,
                        visible=False, css_classes=[f"qft-{target}-{i}-slider"])
            sl.on_change("value", lambda a, o, n, i=i, target=target: self._slid(target, i, n))
            rm = Button(label="x", width=30, css_classes=[f"qft-{target}-{i}-remove"])
            rm.on_click(lambda i=i, target=target: self.edit(f"remove {target}[{i}]",
                                                           lambda: self.model.remove_element(target, i), True))
            r = row(head, *inputs, sl, rm, visible=False, css_classes=[f"qft-{target}-row"])
            rows.append(r)
            self._pool.setdefault(target, []).append((head, inputs, sl))
        return rows

    def _elements_of(self, target: str) -> tuple:
        m = self.model
        return m.state.elements(target) if (target == CONTROLLER or m.state.prefilter is not None) else ()

    def _field_typed(self, target: str, i: int, j: int, text: str) -> None:
        elems = self._elements_of(target)
        if self._busy or i >= len(elems) or j >= len(fields(elems[i].kind)):
            return
        self.edit(f"{target}[{i}] {fields(elems[i].kind)[j]}", lambda: self.model.set_field(target, i, j, text))

    def _slid(self, target: str, i: int, x: float) -> None:
        elems = self._elements_of(target)
        if self._busy or i >= len(elems):
            return
        j = self._slider_field(elems[i])
        if j is not None:
            self.edit(f"{target}[{i}] slider", lambda: self.model.set_field(target, i, j, 10 ** x, gesture=True))

    @staticmethod
    def _slider_field(e: Any) -> int | None:
        """The field a log slider drives: the first frequency, or a positive gain."""
        if e.kind == "gain":
            return 0 if float(e.values[0]) > 0 else None
        return next((j for j, f in enumerate(fields(e.kind)) if f in POSITIVE_FIELDS), None)

    def _sync_rows(self, target: str) -> None:
        """Show the state's elements in the pool's rows (relabelled, the rest hidden)."""
        elems = self._elements_of(target)
        rows = self.lists[target].children
        for i, r in enumerate(rows):
            head, inputs, sl = self._pool[target][i]
            if i >= len(elems):
                if r.visible:
                    r.visible = False
                continue
            e = elems[i]
            names = fields(e.kind)
            head.text = f"<b>{i}</b> {html.escape(e.kind)}"
            for j, ti in enumerate(inputs):
                if j < len(names):
                    v = e.values[j]
                    ti.title = names[j]
                    ti.width = 240 if names[j] == "text" else 80
                    ti.value = str(v) if isinstance(v, str) else _fmt_num(v)
                    ti.visible = True
                else:
                    ti.visible = False
            k = self._slider_field(e)
            if k is None:
                sl.visible = False
            else:
                x = math.log10(float(e.values[k]))
                if not (sl.start <= x <= sl.end) or sl.title != f"log10 {names[k]}":
                    sl.start, sl.end = round(x - 2, 3), round(x + 2, 3)
                sl.title = f"log10 {names[k]}"
                sl.value = x
                sl.visible = True
            r.visible = True
        self.overflow[target].text = (f"{len(elems) - len(rows)} more elements not shown: edit them as an expression"
                                      if len(elems) > len(rows) else "")

    # ------------------------------------------------------------------ refresh
    def refresh(self, structural: bool = False) -> None:
        """Push the current state to every widget and plot (numbers and loop first, the secondary panes next tick)."""
        t0 = time.perf_counter()
        m = self.model
        v = m.view()
        self._busy = True
        try:
            for t in (CONTROLLER, PREFILTER):
                self._sync_rows(t)
            st = m.state
            self.rolloff.value = st.realization.rolloff if st.realization else "none"
            if st.realization and st.realization.wf_rad_s:
                self.rolloff_wf.value = _fmt_num(st.realization.wf_rad_s)
            self.undo_btn.disabled = not m.can_undo
            self.redo_btn.disabled = not m.can_redo
        finally:
            self._busy = False
        self.loop_src.data = dict(x=v.phase_deg, y=v.mag_db)
        colours = ["#2ca02c" if r.margin_db >= -1e-6 else "#d62728" for r in v.rows]
        self.points.data = dict(x=[r.phase_deg for r in v.rows], y=[r.mag_db for r in v.rows],
                                label=[f"{r.omega:g}" + (f" ({_fmt_needed(r.needed_db)} dB)"
                                                         if r.needed_db != 0 else "") for r in v.rows],
                                colour=colours,
                                needed=[_fmt_needed(r.needed_db) for r in v.rows])
        # the admissible gain band: at each design frequency the magnitudes the gain may move |L0| to (within
        # BAND_DRAWN_DB of the point), and the loop at the edges of the band piece nearest the current gain
        piece = _nearest_piece(v.gain_band)
        bx0, by0, by1, exs, eys = [], [], [], [], []
        if piece is not None:
            lo, hi = piece
            dlo = 20 * math.log10(lo) if lo > 0 else -math.inf
            dhi = 20 * math.log10(hi) if math.isfinite(hi) else math.inf
            for r in v.rows:
                a, b = max(r.mag_db + dlo, r.mag_db - BAND_DRAWN_DB), min(r.mag_db + dhi, r.mag_db + BAND_DRAWN_DB)
                if b > a:
                    bx0.append(r.phase_deg)
                    by0.append(a)
                    by1.append(b)
            for d in (dlo, dhi):
                if math.isfinite(d) and abs(d) > 1e-9:
                    exs.append(v.phase_deg)
                    eys.append(v.mag_db + d)
        self.band.data = dict(x0=bx0, y0=by0, x1=bx0, y1=by1)
        self.band_loops.data = dict(xs=exs, ys=eys)
        self._update_handles(v)
        self.margins.text = self._margins_html(v)
        self.summary.text = self._summary_html(v)
        self.bode_src.data = dict(w=v.omega, mag=v.mag_db)
        self.bode_pts.data = dict(w=[r.omega for r in v.rows], mag=[r.mag_db for r in v.rows])
        self.worst.data = dict(x=[], y=[], label=[])
        self.timings_ms["refresh"] = 1e3 * (time.perf_counter() - t0)
        if self.doc is not None:
            self.doc.add_next_tick_callback(self._safe_secondary)
            # the exact stability count of the dense check, computed once the user pauses
            self._idle_token = token = object()
            self.doc.add_timeout_callback(lambda: self._when_idle(token), IDLE_MS)
        else:
            self._safe_secondary()

    def _when_idle(self, token: object) -> None:
        if token is self._idle_token:
            with self.guard("stability"):
                self.model.exact_stability()

    def _update_handles(self, v) -> None:
        xs, ys, labels, idx = [], [], [], []
        for i, e in enumerate(self.model.state.controller):
            a = self.model.element_anchor(v, CONTROLLER, i)
            if a is None:
                continue
            xs.append(a[0])
            ys.append(a[1])
            labels.append(f"{i}:{e.kind}")
            idx.append(i)
        self._busy = True
        try:
            self.handles.data = dict(x=xs, y=ys, label=labels, index=idx)
        finally:
            self._busy = False
        self._handle_state = (list(xs), list(ys), list(idx))

    def _on_drag(self, attr, old, new) -> None:
        if self._busy:
            return
        xs0, ys0, idx0 = self._handle_state
        xs, ys = list(new.get("x", [])), list(new.get("y", []))
        if len(xs) != len(xs0):
            self.refresh()
            return
        moved = [k for k in range(len(xs)) if abs(xs[k] - xs0[k]) > 1e-9 or abs(ys[k] - ys0[k]) > 1e-9]
        if not moved:
            return
        k = moved[0]
        i = idx0[k]
        self.edit(f"drag controller[{i}]", lambda: self.model.move_along_loop(CONTROLLER, i, xs[k], ys[k]))

    def _margins_html(self, v) -> str:
        labels = [s.label for s in self.model.problem.specs]
        head = "".join(f"<th>{html.escape(s)}</th>" for s in labels)
        rows = []
        for r in v.rows:
            cls = "ok" if r.margin_db >= -1e-6 else "bad"
            spec = "".join(f"<td>{_fmt_db(r.spec_margins_db.get(s))}</td>" for s in labels)
            rows.append(f"<tr data-omega='{r.omega:g}'><td>{r.omega:g}</td><td>{r.mag_db:.2f}</td>"
                        f"<td>{r.phase_deg:.1f}</td><td class='{cls} margin'>{_fmt_db(r.margin_db)}</td>"
                        f"<td class='needed'>{_fmt_needed(r.needed_db)}</td>{spec}</tr>")
        return (_CSS_TABLE + "<b>Design frequencies</b> (margin: signed distance from the bounds at the loop's "
                "phase; needed: change of |L0| reaching the nearest allowed magnitude)"
                "<table class='qft' id='margins'><tr><th>omega</th><th>|L0| dB</th><th>phase</th><th>margin dB</th>"
                f"<th>needed dB</th>{head}</tr>" + "".join(rows) + "</table>")

    def _summary_html(self, v) -> str:
        if v.gain_band:
            band = ", ".join(f"[{lo:.4g}, {hi:.4g}]" for lo, hi in v.gain_band)
            band_db = ", ".join(f"[{_fmt_db(20 * math.log10(lo)) if lo > 0 else '-inf'}, "
                                f"{_fmt_db(20 * math.log10(hi)) if math.isfinite(hi) else 'inf'}] dB"
                                for lo, hi in v.gain_band)
        else:
            band, band_db = "none", v.gain_band_note or ""
        which = "; ".join(", ".join(f"{k}={x:.4g}" for k, x in p.items()) for p in v.unstable_plants)
        stab = (f"<span style='color:#070'>all {v.n_plants} plants stable</span>" if v.stable else
                f"<span style='color:#c00'>{v.n_unstable} of {v.n_plants} plants unstable</span> "
                f"({html.escape(which)}{' ...' if v.n_unstable > len(v.unstable_plants) else ''})")
        hf = "-" if v.hf_gain is None else f"{v.hf_gain:.6g} ({20 * math.log10(abs(v.hf_gain)):.2f} dB), " \
                                           f"relative degree {v.relative_degree}"
        df = ("<span style='color:#070'>every design frequency passes</span>" if v.design_frequencies_passed
              else "<span style='color:#c00'>a design frequency fails</span>")
        return (f"<div class='qft-summary-body'><b>C(s)</b> = <code id='controller-text'>"
                f"{html.escape(v.controller_text)}</code><br><b>closed-loop stability</b>: "
                f"<span id='stability'>{stab}</span> (largest pole real part "
                f"{v.max_pole_real:.4g})<br><b>admissible gain factors</b>: <span id='gain-band'>{band}</span> "
                f"{html.escape(band_db)}<br><b>high-frequency gain</b> lim s^r C(s): <span id='hf-gain'>{hf}</span>"
                f"<br>{df}</div>")

    # --------------------------------------------------------- bounds drawing
    def _safe_draw_bounds(self) -> None:
        with self.guard("bounds"):
            self._draw_bounds()

    def _draw_bounds(self) -> None:
        """Bounds of the chosen spec at every (or one) design frequency, labelled with omega at their right end."""
        b = self.model.bounds
        label = self.spec_select.value
        sel = self.freq_select.value
        one = None if sel == "all" else [f"{w:g}" for w in b.omega].index(sel)
        data: dict[str, dict[str, list]] = {k: dict(xs=[], ys=[], colour=[]) for k in ("above", "below")}
        lab: dict[str, list] = dict(x=[], y=[], text=[], colour=[])
        lines = []
        for j in range(b.omega.size):
            if one is None or j == one:
                lines += bound_polylines(*b.select(label, j), omega_index=j)
        for pl in lines:
            data[pl.side]["xs"].append(list(map(float, pl.phase_deg)))
            data[pl.side]["ys"].append(list(map(float, pl.mag_db)))
            data[pl.side]["colour"].append(colour(pl.omega_index))
        xr, yr = self.nichols.x_range, self.nichols.y_range
        texts = [f"{w:g}" for w in b.omega]
        for an in label_anchors(lines, texts, (xr.start, xr.end), (yr.start, yr.end)):
            lab["x"].append(an.phase_deg)
            lab["y"].append(an.mag_db)
            lab["text"].append(an.text)
            lab["colour"].append(colour(an.omega_index))
        self.bounds_above.data = data["above"]
        self.bounds_below.data = data["below"]
        self.bound_labels.data = lab
        self.quads.data = dict(forbidden_quads(b, label, one)) if one is not None else \
            dict(left=[], right=[], bottom=[], top=[])

    # -------------------------------------------------------- secondary panes
    def _safe_secondary(self) -> None:
        with self.guard("panes"):
            active = self.tabs.active
            if active == 2:
                self._draw_step()
            elif active == 3:
                self._draw_prefilter()

    def _draw_prefilter(self) -> None:
        m = self.model
        tracking = [s for s in m.problem.specs if s.type == "tracking"]
        if not tracking:
            self.pref_note.text = "no tracking spec: no prefilter to shape"
            return
        spec = tracking[0]
        f = np.asarray(spec.frequencies if spec.frequencies is not None else m.problem.frequencies)
        w = np.geomspace(f.min(), f.max(), 300)
        loop = m.loop()
        P = m.problem.plant.freqresp(w)
        C = loop.controller_response(w)[None, :]
        T = np.abs(C * P / (1 + C * P))
        F = loop.prefilter_response(w)
        FT = T * (np.abs(F)[None, :] if F is not None else 1.0)
        with np.errstate(divide="ignore"):
            db = 20 * np.log10(FT)
            tl = 20 * np.log10(np.abs(spec.lower.freqresp(w)))
            tu = 20 * np.log10(np.abs(spec.upper.freqresp(w)))
        self.pref_src.data = dict(w=w, lo=db.min(axis=0), hi=db.max(axis=0), tl=tl, tu=tu)
        over = np.maximum(db.max(axis=0) - tu, tl - db.min(axis=0))
        k = int(np.argmax(over))
        pf = m.state.prefilter_text
        self.pref_note.text = (f"F(s) = <code>{html.escape(pf or 'none')}</code>; worst: "
                               + (f"<span style='color:#c00'>outside by {over[k]:.2f} dB at {w[k]:.4g} rad/s</span>"
                                  if over[k] > 1e-6 else f"inside, closest {-over[k]:.2f} dB at {w[k]:.4g} rad/s"))

    def _draw_step(self) -> None:
        m = self.model
        tracking = [s for s in m.problem.specs if s.type == "tracking"]
        if not tracking or m.state.prefilter is None:
            self.step_note.text = "the step envelope needs a tracking spec and a prefilter"
            self.step_src.data, self.step_env.data = dict(xs=[], ys=[]), dict(t=[], lo=[], up=[])
            return
        spec = tracking[0]
        d = m.state.design()
        assert d.realized_controller is not None and d.prefilter is not None
        Cr = d.realized_controller.rational()
        Fr = d.prefilter.rational()
        tl, tu = spec.lower.rational(), spec.upper.rational()
        if Cr.delay or Fr.delay or m._has_delay:
            self.step_note.text = "a dead time: the step envelope is not drawn here (qft check --time)"
            return
        poles = np.r_[np.roots(tl.den), np.roots(tu.den)]
        slow = np.abs(poles.real[poles.real < 0]).min() if np.any(poles.real < 0) else 1.0
        t = np.linspace(0, 8.0 / slow, 400)
        lo, up = step_response(tl.num, tl.den, t), step_response(tu.num, tu.den, t)
        xs, ys, worst = [], [], -math.inf
        for n, dd, _ in m._plant_polys:
            num = np.convolve(np.convolve(Fr.num, Cr.num), n)
            den = np.convolve(Fr.den, np.polyadd(np.convolve(Cr.den, dd), np.convolve(Cr.num, n)))
            try:
                y = step_response(num, den, t)
            except (ValueError, np.linalg.LinAlgError):
                continue
            xs.append(t)
            ys.append(y)
            worst = max(worst, float(np.max(np.maximum(y - up, lo - y))))
        self.step_src.data = dict(xs=xs, ys=ys)
        self.step_env.data = dict(t=t, lo=lo, up=up)
        self.step_note.text = (f"worst excursion outside the TL/TU step envelope: {worst:.4g}" if worst > 1e-9
                               else "every step response lies inside the TL/TU step envelope")

    # ------------------------------------------------------------------ checks
    def run_dense_check(self) -> None:
        t0 = time.perf_counter()
        with self.guard("dense check"):
            rep = self.model.dense_check()
            self.timings_ms["dense_check"] = 1e3 * (time.perf_counter() - t0)
            self._show_report(rep, "dense check (dense grid, every plant; qft check adds the whole-axis "
                                   "certificate)")

    def _show_report(self, rep, what: str) -> None:
        verdict = "PASS" if rep.passed else "FAIL"
        self.last_verdict = verdict
        colour = "#070" if rep.passed else "#c00"
        lines = []
        wx, wy, wl = [], [], []
        m = self.model
        for s in rep.specs:
            wp = s.worst
            ok = "pass" if s.passed else "FAIL"
            where = html.escape(", ".join(f"{k}={x:.4g}" for k, x in wp.parameters.items()))
            lines.append(f"<li>{html.escape(s.label)}: <b>{ok}</b>, worst margin {wp.margin_db:+.2f} dB at "
                         f"{wp.omega:.4g} rad/s ({where})</li>")
            if math.isfinite(wp.omega) and wp.omega > 0:
                L = complex(m.loop().controller_response(np.array([wp.omega]))[0]
                            * m.problem.plant.freqresp(wp.omega)[0, 0])
                wx.append(float(-np.mod(-np.degrees(np.angle(L)), 360.0)))
                wy.append(float(20 * math.log10(abs(L))))
                wl.append(f"{s.label} {wp.omega:.3g} rad/s {wp.margin_db:+.2f} dB")
        st = rep.stability
        lines.append(f"<li>closed-loop stability: <b>{'pass' if st.passed else 'FAIL'}</b> "
                     f"({len(st.unstable_plants)} of {st.n_plants} plants unstable)</li>")
        self.verdict.text = (f"<b>{html.escape(what)}:</b> <span id='verdict' style='color:{colour};font-weight:bold'>"
                             f"{verdict}</span><ul style='margin:2px'>{''.join(lines)}</ul>")
        self.worst.data = dict(x=wx, y=wy, label=wl)

    def _in_worker(self, what: str, work: Callable[[], Any], done: Callable[[Any], None]) -> None:
        """Run ``work`` in a thread; ``done(result)`` on the document's thread; one worker at a time."""
        if self._worker is not None and self._worker.is_alive():
            self.message(f"{what}: busy with an earlier job (Cancel stops the auto design)", error=True)
            return
        self._cancel.clear()
        self.cancel_btn.disabled = False
        doc = self.doc

        def body():
            try:
                result, err = work(), None
            except Exception as exc:   # noqa: BLE001 - reported in the page
                result, err = None, exc

            def finish():
                self.cancel_btn.disabled = True
                if err is not None:
                    if isinstance(err, _CancelledError):
                        self.message(f"{what}: cancelled")
                    else:
                        self.message(f"{what}: {err}", error=True)
                    return
                with self.guard(what):
                    done(result)

            if doc is not None:
                doc.add_next_tick_callback(finish)
            else:
                finish()

        self._worker = threading.Thread(target=body, name=f"qft-shape-{what}", daemon=True)
        self._worker.start()

    def run_certify(self) -> None:
        m = self.model
        snapshot = m.state
        self.message("certify: running qft check (whole axis), then the parameter-box certificate ...")

        def work():
            report = m.qft_check()
            cert = m.certify(20.0)
            return report, cert

        def done(res):
            report, cert = res
            if m.state != snapshot:
                self.message("certify: the design changed meanwhile; run it again", error=True)
                return
            self._show_report(report, "qft check (dense grid and whole axis)")
            self.verdict.text += ("<div><b>parameter box (qft check --certify):</b> <span id='certificate'>"
                                  f"{html.escape(cert.status.upper())}</span><pre style='margin:0'>"
                                  + html.escape("\n".join(cert.lines())) + "</pre></div>")
            self.message(f"certify: done ({cert.elapsed_s:.1f} s)")

        self._in_worker("certify", work, done)

    def run_auto(self) -> None:
        from ..autodesign import auto_design

        m = self.model
        with self.guard("auto"):
            design = m.auto_structure()
            self.message("auto: searching (design --auto from the current structure, corners within a decade) ...")
            cancel = self._cancel
            doc = self.doc

            def progress(frac):
                if cancel.is_set():
                    raise _CancelledError()
                if doc is not None:
                    doc.add_next_tick_callback(lambda: self.message(f"auto: {100 * frac:.0f} % of the time budget"))

            def work():
                return auto_design(m.problem, design, time_budget_s=self.auto_budget_s, seed=0, progress=progress)

            def done(res):
                m.load_design(res.design)
                self.refresh(structural=True)
                self.message(f"auto: loaded: {res.lines[0]}")

            self._in_worker("auto", work, done)

    def run_save(self) -> None:
        m = self.model
        with self.guard("save"):
            path = m.save_path(None if self.out else self.save_name.value, self.out)
            m.save(path)
            if self.on_saved is not None:
                self.on_saved(path)
            # what `qft check` will say about the saved file: the same loader and checker
            from ..check import check_problem
            from ..spec import load

            problem, design = load(path)
            report = check_problem(problem, design)[0]
            verdict = "PASS" if report.passed else "FAIL"
            self.verdict.text += (f"<div>saved <code>{html.escape(path)}</code>; <b>qft check</b> on it: "
                                  f"<span id='saved-verdict'>{verdict}</span> (exit {0 if report.passed else 1})</div>")
            self.message(f"saved {path}")


def _nearest_piece(band) -> tuple[float, float] | None:
    """The band piece holding the current gain (factor 1), else the one nearest to it in dB."""
    best, dist = None, math.inf
    for lo, hi in band:
        if lo <= 1.0 <= hi:
            return lo, hi
        d = abs(math.log(lo)) if lo > 1.0 else abs(math.log(hi)) if hi > 0 else math.inf
        if d < dist:
            best, dist = (lo, hi), d
    return best


class _CancelledError(Exception):
    """Raised from the auto design's progress callback when Cancel was pressed."""


def build_document(doc, model_factory: Callable[[], ShapeModel], out: str | None = None,
                   on_saved: Callable[[str], None] | None = None) -> ShapePage:
    """Fill a Bokeh ``doc`` with the shaping page (the Bokeh application's handler)."""
    page = ShapePage(model_factory(), out=out, on_saved=on_saved)
    page.doc = doc
    doc.title = f"qft shape: {page.model.problem.name}"
    doc.add_root(page.root)
    return page
