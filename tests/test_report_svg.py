"""Plot primitives of the report: min/max decimation, the zoom window, ticks, escaping."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from testbench.report.figures import fmt_value, zoom_window
from testbench.report.svg import Line, Panel, decimate_minmax, nice_ticks, render_figure


def test_decimation_keeps_min_and_max_of_every_bucket():
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 10.0, 20001)
    y = np.sin(3 * t) + 0.3 * rng.standard_normal(t.size)
    buckets = 400
    td, yd = decimate_minmax(t, y, buckets)
    assert td.size <= 2 * buckets
    assert np.all(np.diff(td) > 0), "decimated samples must stay in time order"
    b = np.clip(((t - t[0]) / (t[-1] - t[0]) * buckets).astype(int), 0, buckets - 1)
    bd = np.clip(((td - t[0]) / (t[-1] - t[0]) * buckets).astype(int), 0, buckets - 1)
    for k in range(buckets):
        sel, seld = b == k, bd == k
        assert yd[seld].max() == y[sel].max() and yd[seld].min() == y[sel].min()
    # every kept sample is an original sample
    idx = np.searchsorted(t, td)
    np.testing.assert_array_equal(y[idx], yd)


def test_decimation_keeps_a_single_sample_spike():
    t = np.arange(100_000) * 1e-3
    y = np.zeros_like(t)
    y[54_321] = 1e4
    td, yd = decimate_minmax(t, y, 300)
    assert yd.max() == 1e4 and td[np.argmax(yd)] == t[54_321]


def test_decimation_short_input_unchanged_and_nonfinite_dropped():
    t = np.arange(10.0)
    y = t.copy()
    y[3] = np.nan
    td, yd = decimate_minmax(t, y, 100)
    np.testing.assert_array_equal(td, np.delete(t, 3))
    np.testing.assert_array_equal(yd, np.delete(y, 3))


def test_decimation_bad_input():
    with pytest.raises(
        ValueError,
        match=r"t and y must be 1-D of equal length; got shapes "
        r"\(3,\) and \(2,\)",
    ):
        decimate_minmax(np.zeros(3), np.zeros(2), 10)
    with pytest.raises(ValueError, match=r"buckets must be >= 1; got 0"):
        decimate_minmax(np.zeros(3), np.zeros(3), 0)


def test_zoom_window_centres_on_the_fastest_change():
    t = np.arange(0, 10, 1e-3)
    fx = np.column_stack([100 + 500 / (1 + np.exp(-(t - 6.4) / 0.02)), 80 + 400 / (1 + np.exp(-(t - 6.4) / 0.02))])
    fx[:50] += np.linspace(300, 0, 50)[:, None]  # a start-up transient, ignored
    w = zoom_window(t, fx)
    assert w.t0 < 6.4 < w.t1
    assert w.t1 - w.t0 == pytest.approx(0.12 * (t[-1] - t[0]), rel=1e-9)
    assert (6.4 - w.t0) == pytest.approx((w.t1 - w.t0) / 3, abs=2e-3)
    assert w.source.startswith("largest |dFx/dt| at t = 6.4")


def test_zoom_window_from_metadata_and_clipping():
    t = np.arange(0, 5, 1e-3)
    fx = np.zeros_like(t)
    assert (zoom_window(t, fx, [1.0, 2.0]).t0, zoom_window(t, fx, [1.0, 2.0]).t1) == (1.0, 2.0)
    w = zoom_window(t, fx, [4.95])  # event near the end: window clipped
    assert w.t1 == pytest.approx(t[-1]) and w.t1 - w.t0 == pytest.approx(0.12 * t[-1], rel=1e-9)
    assert w.source == "scenario event at t = 4.95 s"
    assert zoom_window(t, fx).source == "middle of the run (Fx constant)"


@pytest.mark.parametrize("lo, hi", [(0, 1), (-16, 16), (0.9412, 0.9971), (-3e4, 2.5e5), (1.78, 2.14)])
def test_nice_ticks(lo, hi):
    ticks = nice_ticks(lo, hi, 3)
    assert len(ticks) >= 3
    assert all(lo - 1e-12 <= v <= hi + 1e-12 for v in ticks)
    steps = np.diff(ticks)
    np.testing.assert_allclose(steps, steps[0], rtol=1e-9)
    mantissa = steps[0] / 10 ** np.floor(np.log10(steps[0]))
    assert any(np.isclose(mantissa, m) for m in (1, 2, 2.5, 5))


def test_svg_text_and_attributes_are_escaped():
    t = np.linspace(0, 1, 50)
    panel = Panel(
        60, 40, 300, 100, (0.0, 1.0), (-1.0, 1.0), [Line('a"<b>&', t, np.sin(t), '#123" onload="x')], title="<i>t</i>"
    )
    svg = render_figure([panel], 400, 200, 'id"x', "label <script>", [("<b>", "#000", None)])
    root = ET.fromstring(svg)  # well-formed despite the markup
    assert root.get("aria-label") == "label <script>"
    assert "<script>" not in svg and "<i>" not in svg and 'onload="x' not in svg
    path = root.find(".//{http://www.w3.org/2000/svg}path")
    assert path.get("stroke") == '#123" onload="x'  # stays inside the attribute value


@pytest.mark.parametrize(
    "v, text",
    [(1.23456, "1.235"), (12345.6, "12346"), (0.012345, "0.01235"), (0.0, "0"), (2.5e7, "2.500e+07"), (None, "–")],
)
def test_fmt_value(v, text):
    assert fmt_value(v) == text
