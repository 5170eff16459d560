"""Figures of a report, drawn with matplotlib (Agg, no pyplot state).

Each drawing function takes a :class:`Canvas` (a rectangle of a matplotlib figure) and the
``data`` mapping of a :class:`reports.Figure`; :data:`DRAWERS` maps figure kinds to
them.  One style (:data:`STYLE`) for every figure, sized for print (A4 text width
is about 7 in).  Dense series are decimated by a min/max envelope so that the
figures stay small without hiding peaks; statistics are always computed on the
full series elsewhere.
"""

from __future__ import annotations

import io
import warnings
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from kinematics import POSE_UNITS

DOF_LABELS: tuple[str, ...] = ("x", "y", "z", "α", "β", "γ")
DOF_NAMES: tuple[str, ...] = ("x", "y", "z", "alpha", "beta", "gamma")
MAX_LINE_POINTS = 1000

STYLE: dict[str, Any] = {
    "font.size": 7.5,
    "axes.titlesize": 8,
    "axes.labelsize": 7.5,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "legend.fontsize": 7,
    "lines.linewidth": 0.9,
    "axes.grid": True,
    "grid.linewidth": 0.4,
    "grid.alpha": 0.5,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.formatter.useoffset": False,
    "axes.formatter.limits": (-4, 5),
    "figure.dpi": 100,
    "svg.fonttype": "none",
    "pdf.fonttype": 42,
    "font.family": "DejaVu Sans",
    "svg.hashsalt": "metro",
}

SERIES_COLORS: dict[str, str] = {
    "commanded": "#222222",
    "measured": "#1f77b4",
    "error": "#1f77b4",
    "predicted": "#ff7f0e",
    "before": "#d62728",
    "after": "#2ca02c",
    "truth": "#7f7f7f",
}


def _color(label: str, index: int) -> str:
    for key, color in SERIES_COLORS.items():
        if label.lower().startswith(key):
            return color
    return f"C{index % 10}"


def decimate(time_s: np.ndarray, values: np.ndarray, max_points: int = MAX_LINE_POINTS) -> tuple[
        np.ndarray, np.ndarray]:
    """Min/max envelope decimation of a 1-D series for plotting.

    Parameters
    ----------
    time_s : numpy.ndarray, shape (F,)
    values : numpy.ndarray, shape (F,)
    max_points : int

    Returns
    -------
    tuple of numpy.ndarray
        The kept times and values, at most about ``max_points`` of them, including
        every bucket's minimum and maximum.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(10000.0); y = np.sin(t / 100.0); y[5000] = 9.0
    >>> tt, yy = decimate(t, y, 500)
    >>> len(tt) <= 500, float(yy.max())
    (True, 9.0)
    """
    n = values.shape[0]
    if n <= max_points:
        return time_s, values
    buckets = max_points // 2
    size = int(np.ceil(n / buckets))
    pad = buckets * size - n
    padded = np.concatenate([values, np.full(pad, np.nan)]).reshape(buckets, size)   # -> (B, k)
    filled_lo = np.where(np.isnan(padded), np.inf, padded)
    filled_hi = np.where(np.isnan(padded), -np.inf, padded)
    base = np.arange(buckets) * size
    idx = np.sort(np.stack([base + filled_lo.argmin(axis=1), base + filled_hi.argmax(axis=1)], axis=1),
                  axis=1).reshape(-1)
    idx = np.unique(np.minimum(idx, n - 1))
    return time_s[idx], values[idx]


class Canvas:
    """A rectangle of a matplotlib figure that one report figure draws into.

    The whole figure for a standalone SVG, a slot of an A4 page for the PDF; the
    axes of one report figure come from one grid spec, laid out (``finish``) with
    :meth:`matplotlib.gridspec.GridSpec.tight_layout` inside the rectangle only.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    rect : tuple of float
        ``(left, bottom, right, top)`` in figure fractions.
    """

    def __init__(self, fig, rect: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0),
                 layout: dict[str, float] | None = None) -> None:
        self.fig = fig
        self.rect = rect
        self.layout = layout
        self._grid = None
        self._legend_room = 0.0

    def subplots(self, nrows: int = 1, ncols: int = 1, **kwargs):
        """Axes on a grid inside the rectangle, always as a 2-D array."""
        left, bottom, right, top = self.rect
        self._grid = self.fig.add_gridspec(nrows, ncols, left=left, right=right, bottom=bottom, top=top)
        return self._grid.subplots(squeeze=False, **kwargs)

    def _place_axes(self) -> None:
        # GridSpec.update only repositions axes of pyplot-managed figures; these are not
        for ax in self.fig.axes:
            spec = ax.get_subplotspec()
            if spec is not None and spec.get_topmost_subplotspec().get_gridspec() is self._grid:
                ax.set_position(spec.get_position(self.fig))

    def legend(self, handles, labels) -> None:
        """One legend for the whole figure, centred above the axes."""
        left, _, right, top = self.rect
        self.fig.legend(handles, labels, loc="upper center", ncol=min(4, len(labels)), frameon=False,
                        bbox_to_anchor=((left + right) / 2.0, top))
        height_in = self.fig.get_size_inches()[1]
        self._legend_room = 0.28 / height_in

    def finish(self, h_pad: float = 0.4, w_pad: float = 1.0) -> None:
        """Lay the axes out inside the rectangle (below the legend, if any).

        With a ``layout`` (margins in inches measured on a figure of the same size,
        see :meth:`measured_layout`) the tight-layout pass is skipped: the same
        figure drawn for the HTML and for the PDF is laid out once.
        """
        left, bottom, right, top = self.rect
        fig_w, fig_h = self.fig.get_size_inches()
        if self.layout is not None:
            lay = self.layout
            self._grid.update(left=left + lay["left_in"] / fig_w, right=right - lay["right_in"] / fig_w,
                              bottom=bottom + lay["bottom_in"] / fig_h, top=top - lay["top_in"] / fig_h,
                              wspace=lay["wspace"], hspace=lay["hspace"])
            self._place_axes()
            return
        with warnings.catch_warnings():
            # other report figures on the same PDF page have their own grid specs: ignored here
            warnings.filterwarnings("ignore", "This figure includes Axes that are not compatible")
            self._grid.tight_layout(self.fig, rect=(left, bottom, right, top - self._legend_room),
                                    pad=0.3, h_pad=h_pad, w_pad=w_pad)
        self._place_axes()

    def measured_layout(self) -> dict[str, float]:
        """Return the grid margins in inches from the rectangle edges, and its spacings."""
        left, bottom, right, top = self.rect
        fig_w, fig_h = self.fig.get_size_inches()
        params = self._grid.get_subplot_params(self.fig)
        return {"left_in": (params.left - left) * fig_w, "right_in": (right - params.right) * fig_w,
                "bottom_in": (params.bottom - bottom) * fig_h, "top_in": (top - params.top) * fig_h,
                "wspace": params.wspace, "hspace": params.hspace}


def _tidy(ax, x_bins: int = 6, y_bins: int = 4) -> None:
    """Few ticks: readable at print size, and cheap to draw."""
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(x_bins))
    ax.yaxis.set_major_locator(MaxNLocator(y_bins))


def draw_dof_series(canvas: Canvas, data: Mapping[str, Any]) -> None:
    """Panels per DOF of one or more series against time.

    All six DOFs give a 3 x 2 grid (positions left, orientations right); a subset
    (``dofs``) gives one row.

    ``data``: ``time_s`` (F,), ``series`` list of ``(label, (F, 6) array)``,
    ``quantity`` (axis label prefix, e.g. "error"), optional ``flagged`` (F,) bool,
    optional ``dofs`` (indices of the DOFs to show).
    """
    time_s = np.asarray(data["time_s"])
    quantity = data.get("quantity", "")
    dofs = list(data.get("dofs", range(6)))
    if len(dofs) == 6:
        grid = canvas.subplots(3, 2, sharex=True)
        panels = [grid[d % 3, d // 3] for d in range(6)]       # positions left, orientations right
        bottom_row = grid[-1]
    else:
        grid = canvas.subplots(1, len(dofs))
        panels = list(grid[0])
        bottom_row = grid[0]
    flagged = data.get("flagged")
    flagged = None if flagged is None or not np.any(flagged) else np.asarray(flagged, dtype=bool)
    for ax, d in zip(panels, dofs, strict=True):
        for i, (label, values) in enumerate(data["series"]):
            values = np.asarray(values)[:, d]
            if flagged is not None:
                # excluded frames break the line instead of stretching the axis with outliers
                values = np.where(flagged, np.nan, values)
            tt, yy = decimate(time_s, values)
            ax.plot(tt, yy, color=_color(label, i), label=label,
                    linestyle="--" if label.lower().startswith("commanded") else "-")
        if flagged is not None:
            # a rug along the bottom edge: where the excluded frames are, without their values
            ax.plot(time_s[flagged], np.zeros(int(flagged.sum())), "|", color="#d62728", markersize=5,
                    transform=ax.get_xaxis_transform(), label="excluded frame", clip_on=False)
        prefix = f"{DOF_LABELS[d]} {quantity}".strip()
        ax.set_ylabel(f"{prefix} ({POSE_UNITS[d]})")
        _tidy(ax)
    for ax in bottom_row:
        ax.set_xlabel("time (s)")
    handles, labels = panels[0].get_legend_handles_labels()
    if handles:
        canvas.legend(handles, labels)
    canvas.finish()
    if len(dofs) == 6:
        canvas.fig.align_ylabels(grid[:, 0])
        canvas.fig.align_ylabels(grid[:, 1])


def draw_xy_path(canvas: Canvas, data: Mapping[str, Any]) -> None:
    """Commanded vs measured xy path with the error magnified.

    ``data``: ``commanded_xy`` (F, 2), ``measured_xy`` (F, 2), ``magnification`` float.
    """
    commanded = np.asarray(data["commanded_xy"])
    measured = np.asarray(data["measured_xy"])
    factor = float(data["magnification"])
    shown = commanded + factor * (measured - commanded)
    ax = canvas.subplots()[0, 0]
    step = max(1, commanded.shape[0] // MAX_LINE_POINTS)
    ax.plot(commanded[::step, 0], commanded[::step, 1], "--", color=SERIES_COLORS["commanded"],
            label="commanded")
    ax.plot(shown[::step, 0], shown[::step, 1], color=SERIES_COLORS["measured"],
            label=f"measured, error × {factor:g}" if factor > 1 else "measured")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.legend(loc="upper right", frameon=False)
    canvas.finish()


def draw_spectrum(canvas: Canvas, data: Mapping[str, Any]) -> None:
    """Amplitude spectrum of the error: positions (mm) and orientations (deg).

    ``data``: ``frequency_hz`` (K,), ``amplitude`` (K, 6), ``max_hz`` float.
    """
    freq = np.asarray(data["frequency_hz"])
    amp = np.asarray(data["amplitude"])
    keep = freq <= float(data.get("max_hz", freq.max() if freq.size else 1.0))
    axes = canvas.subplots(1, 2)[0]
    for group, ax in enumerate(axes):
        for d in range(3 * group, 3 * group + 3):
            ax.plot(freq[keep], amp[keep, d], label=DOF_LABELS[d], color=f"C{d % 3}")
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("amplitude (mm)" if group == 0 else "amplitude (deg)")
        ax.legend(frameon=False, loc="upper right")
        _tidy(ax, 6, 4)
    canvas.finish(w_pad=2.0)


def draw_histograms(canvas: Canvas, data: Mapping[str, Any]) -> None:
    """Histograms of the error: positions (mm) and orientations (deg), DOFs overlaid.

    ``data``: ``error`` (F, 6) usable frames only.
    """
    error = np.asarray(data["error"])
    axes = canvas.subplots(1, 2)[0]
    for group, ax in enumerate(axes):
        for d in range(3 * group, 3 * group + 3):
            values = error[:, d]
            ax.hist(values[np.isfinite(values)], bins=50, color=f"C{d % 3}", histtype="step",
                    linewidth=1.0, label=DOF_LABELS[d])
        ax.set_xlabel("error (mm)" if group == 0 else "error (deg)")
        ax.set_ylabel("frames (count)")
        ax.legend(frameon=False, loc="upper right")
        _tidy(ax, 5, 4)
    canvas.finish(w_pad=2.0)


def draw_scatter(canvas: Canvas, data: Mapping[str, Any]) -> None:
    """Predicted against measured error, positions and orientations, with the identity line.

    ``data``: ``measured`` (F, 6), ``predicted`` (F, 6), ``model`` str.
    """
    measured = np.asarray(data["measured"])
    predicted = np.asarray(data["predicted"])
    step = max(1, measured.shape[0] // 800)
    axes = canvas.subplots(1, 2)[0]
    for group, ax in enumerate(axes):
        lo, hi = np.inf, -np.inf
        for d in range(3 * group, 3 * group + 3):
            x, y = measured[::step, d], predicted[::step, d]
            ax.plot(x, y, ".", markersize=1.5, color=f"C{d % 3}", label=DOF_LABELS[d])
            finite = np.isfinite(x) & np.isfinite(y)
            if finite.any():
                lo = min(lo, float(x[finite].min()), float(y[finite].min()))
                hi = max(hi, float(x[finite].max()), float(y[finite].max()))
        if np.isfinite(lo):
            ax.plot([lo, hi], [lo, hi], "-", color="#444444", linewidth=0.6, label="identity")
        unit = "mm" if group == 0 else "deg"
        ax.set_xlabel(f"measured error ({unit})")
        ax.set_ylabel(f"predicted error ({unit})")
        ax.legend(frameon=False, loc="upper left", markerscale=4)
        _tidy(ax, 5, 5)
    canvas.finish(w_pad=2.0)


def draw_training(canvas: Canvas, data: Mapping[str, Any]) -> None:
    """Training and validation loss per epoch, one panel per model.

    ``data``: ``histories`` list of ``(model, epochs, train, validation or None, loss_name)``.
    """
    histories = data["histories"]
    axes = canvas.subplots(1, len(histories))[0]
    for ax, (model, epochs, train, validation, loss_name) in zip(axes, histories, strict=True):
        ax.plot(epochs, train, color="C0", label="training")
        if validation is not None:
            ax.plot(epochs, validation, color="C1", label="validation")
        if np.all(np.asarray(train) > 0):
            from matplotlib.ticker import NullFormatter

            ax.set_yscale("log")
            ax.yaxis.set_minor_formatter(NullFormatter())       # decades only: readable at print size
        ax.set_title(model)
        ax.set_xlabel("epoch (count)")
        ax.set_ylabel(loss_name)
        ax.legend(frameon=False)
    canvas.finish(w_pad=2.0)


def draw_path_points(canvas: Canvas, data: Mapping[str, Any]) -> None:
    """AT and RT contributions along the path (per path point, against phase).

    ``data``: ``phase`` (m,), ``at_point_mm`` (m,), ``rt_point_mm`` (m,).
    """
    ax = canvas.subplots()[0, 0]
    phase = np.asarray(data["phase"])
    ax.plot(phase, data["at_point_mm"], color="C3", label="|c − barycentre| (AT_p = its maximum)")
    ax.plot(phase, data["rt_point_mm"], color="C0", label="mean(l) + 3·S_l (RT_p = its maximum)")
    ax.set_xlabel("phase in cycle (1)")
    ax.set_ylabel("distance (mm)")
    _tidy(ax, 6, 5)
    handles, labels = ax.get_legend_handles_labels()
    canvas.legend(handles, labels)
    canvas.finish()


DRAWERS: dict[str, Callable[[Canvas, Mapping[str, Any]], None]] = {
    "dof_series": draw_dof_series,
    "xy_path": draw_xy_path,
    "spectrum": draw_spectrum,
    "histograms": draw_histograms,
    "scatter": draw_scatter,
    "training": draw_training,
    "path_points": draw_path_points,
}


def draw(spec, canvas: Canvas) -> None:
    """Draw a :class:`reports.Figure` onto ``canvas`` in the report style.

    Parameters
    ----------
    spec : reports.Figure
    canvas : Canvas
    """
    import matplotlib as mpl

    with mpl.rc_context(STYLE):
        DRAWERS[spec.kind](canvas, spec.data)


def make_figure(spec):
    """Draw a :class:`reports.Figure` into a new matplotlib figure of its own size.

    Parameters
    ----------
    spec : reports.Figure

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib as mpl
    from matplotlib.figure import Figure as MplFigure

    with mpl.rc_context(STYLE):
        fig = MplFigure(figsize=spec.size_in)
        draw(spec, Canvas(fig))
    return fig


def svg_of(spec, layouts: dict[str, dict[str, float]] | None = None) -> str:
    """Render a figure as an inline SVG element (text kept as text).

    Parameters
    ----------
    spec : reports.Figure
    layouts : dict, optional
        Filled with the figure's measured layout under ``spec.key``, for the PDF
        renderer to reuse.

    Returns
    -------
    str
        ``<svg ...>...</svg>`` without the XML prolog.
    """
    import matplotlib as mpl
    from matplotlib.figure import Figure as MplFigure

    with mpl.rc_context(STYLE):
        fig = MplFigure(figsize=spec.size_in)
        canvas = Canvas(fig)
        DRAWERS[spec.kind](canvas, spec.data)
        if layouts is not None:
            layouts[spec.key] = canvas.measured_layout()
        buffer = io.StringIO()
        fig.savefig(buffer, format="svg", metadata={"Date": None})
    text = buffer.getvalue()
    return text[text.index("<svg"):]
