"""report.html: parsed with html.parser, its inline PNGs decoded with matplotlib.image."""

from __future__ import annotations

import base64
import io
from html.parser import HTMLParser

import matplotlib.image as mpimg
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fusecli.io import report_html as rh
from fusecli.io import series as sv
from fusecli.results import RunResult, SensorStats
from tests.io.test_rerun_writer import make_result

pytestmark = pytest.mark.real_plots


class Page(HTMLParser):
    """Figures (id → decoded image), captions, table cells and headings of a page."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.images: dict[str, np.ndarray] = {}
        self.png_bytes: dict[str, bytes] = {}
        self.captions: list[str] = []
        self.cells: list[str] = []
        self.headings: list[str] = []
        self.external: list[str] = []
        self._figure: str | None = None
        self._in: str | None = None
        self.feed(text)
        self.close()

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "figure":
            self._figure = a.get("id")
        elif tag == "img":
            src = a.get("src") or ""
            assert src.startswith("data:image/png;base64,"), src[:40]
            png = base64.b64decode(src.split(",", 1)[1], validate=True)
            assert self._figure is not None
            self.png_bytes[self._figure] = png
            self.images[self._figure] = mpimg.imread(io.BytesIO(png), format="png")
        elif tag in ("script", "link", "iframe") or (tag != "img" and a.get("src")):
            self.external.append(tag)
        self._in = tag

    def handle_endtag(self, tag: str) -> None:
        self._in = None
        if tag == "figure":
            self._figure = None

    def handle_data(self, data: str) -> None:
        if self._in == "figcaption":
            self.captions.append(data)
        elif self._in in ("td", "th"):
            self.cells.append(data.strip())
        elif self._in in ("h1", "h2"):
            self.headings.append(data)


def _check_image(img: np.ndarray, rows: int | None = None) -> None:
    """A decoded figure: the width fuse draws, the height of its rows, not blank."""
    h, w = img.shape[:2]
    assert w == round(rh._W * rh.DPI)
    if rows is not None:
        assert h == round((0.7 + rh.ROW_IN * rows) * rh.DPI)
    rgb = img[..., :3]
    drawn = (rgb < 0.95).any(axis=2)  # anything not white
    assert 0.01 < drawn.mean() < 0.95, drawn.mean()
    colours = np.unique((rgb[drawn] * 15).round(), axis=0)
    assert len(colours) > 10  # lines in several colours, text, grid: not a flat fill


def test_every_part_of_a_result_becomes_a_figure(tmp_path):
    r = make_result(150)
    r.report.update({"model": "test", "reference_orientation": {
        "stream": "ori", "samples": 10, "rms_total_deg": 3.5, "rms_heading_deg": 3.0,
        "rms_inclination_deg": 1.5, "note": "difference to the device's own estimate"}})
    path = tmp_path / "report.html"
    rh.write_report_html(r, path, title="cfg.yaml")
    page = Page(path.read_text())
    assert page.external == []  # self-contained: the images are the only sources, inline
    assert set(page.images) == {"attitude", "path", "states", "nis", "biases", "rests"}
    _check_image(page.images["attitude"], rows=3)
    _check_image(page.images["nis"], rows=2)  # acc and mag
    _check_image(page.images["biases"], rows=1)
    for fid in ("path", "states", "rests"):
        _check_image(page.images[fid])
    assert all(p.startswith(b"\x89PNG\r\n\x1a\n") for p in page.png_bytes.values())
    assert "Sensors" in page.headings and "Warnings" in page.headings
    assert "Reference orientation" in page.headings
    # the sensor table: acc's counts and its gate as probability and χ² value
    i = page.cells.index("acc")
    acc = r.sensors["acc"]
    assert page.cells[i + 1] == str(acc.t_ns.size)
    assert page.cells[i + 2] == str(int(acc.rejected.sum()))
    assert float(page.cells[i + 4]) == pytest.approx(0.95, abs=1e-3)  # χ²₃ 7.81 → p = 0.95
    assert float(page.cells[i + 5]) == pytest.approx(7.81)
    assert any("rest interval(s)" in c for c in page.captions)


def test_planar_result_has_the_heading_only_and_nothing_it_lacks(tmp_path):
    n = 300
    t = np.arange(n, dtype=np.int64) * 10_000_000
    psi = np.linspace(0, 3, n)
    q = np.column_stack([np.cos(psi / 2), np.zeros(n), np.zeros(n), np.sin(psi / 2)])
    x = np.column_stack([np.cumsum(np.cos(psi)), np.cumsum(np.sin(psi))])
    r = RunResult(t_ns=t, state_names=("px", "py"), x=x, std=np.full((n, 2), 0.5),
                  quaternion=q, position=np.column_stack([x, np.zeros(n)]))
    page = Page(rh.render_html(r))
    assert set(page.images) == {"attitude", "path"}  # no sensors, biases, rests
    _check_image(page.images["attitude"], rows=1)  # yaw only
    empty = RunResult(t_ns=np.zeros(0, np.int64), state_names=("px",), x=np.zeros((0, 1)),
                      std=np.zeros((0, 1)))
    assert Page(rh.render_html(empty)).images == {}


def test_long_series_are_thinned_but_keep_their_spikes():
    n = 1_000_000
    rng = np.random.default_rng(0)
    y = rng.normal(size=n)
    y[123_457] = 50.0
    y[876_543] = -40.0
    y[5:9] = np.nan
    c, lo, hi = sv.block_extremes(y, y, 1000)
    assert c.size <= 1001 and np.nanmax(hi) == 50.0 and np.nanmin(lo) == -40.0
    k = sv.envelope_rows(y, 1000)
    assert k.size <= 2000 and {123_457, 876_543} <= set(k.tolist())
    # a NIS figure of a 1 M-update sensor draws at most 2·BINS vertices per series
    t = np.arange(n, dtype=np.int64) * 2_500_000
    nis = rng.chisquare(3, n)
    r = RunResult(t_ns=t[::10], state_names=("v",), x=np.zeros((n // 10, 1)),
                  std=np.ones((n // 10, 1)),
                  sensors={"acc": SensorStats("acc", t, nis, nis > 7.81, 7.81, 3)})
    fig, _ = rh._fig_nis(r, rh._Time(r))
    ax = fig.axes[0]
    vertices = sum(len(p.vertices) for coll in ax.collections for p in coll.get_paths())
    assert vertices <= 2 * (2 * rh.BINS + 4)
    markers = [ln for ln in ax.lines if ln.get_marker() == "x"]
    assert len(markers) == 1 and len(markers[0].get_xdata()) <= rh.MAX_MARKERS


def test_euler_sigma_is_the_first_order_map_of_the_world_attitude_error():
    rng = np.random.default_rng(5)
    q = Rotation.random(50, random_state=3)
    q = q[np.abs(q.as_euler("xyz")[:, 1]) < 1.2]  # away from gimbal lock
    qw = q.as_quat()[:, [3, 0, 1, 2]]
    sig = rng.uniform(1e-4, 1e-3, (len(qw), 3))
    got = sv.euler_std_deg(qw, sig[:, 0], sig[:, 1], sig[:, 2])
    # numerically: J⁻¹ by finite differences of Euler(Exp(δ) ⊗ q), then σ² = Σ J⁻¹² σ²
    h = 1e-7
    e0 = q.as_euler("xyz")
    want = np.zeros_like(got)
    for axis in range(3):
        d = np.zeros(3)
        d[axis] = h
        de = ((Rotation.from_rotvec(d) * q).as_euler("xyz") - e0) / h
        want += (de * sig[:, [axis]]) ** 2
    np.testing.assert_allclose(got, np.degrees(np.sqrt(want)), rtol=1e-4)
    fast = sv.roll_pitch_yaw(qw)
    np.testing.assert_allclose(fast, e0, atol=1e-12)


def test_lone_states_named_alike_share_a_row():
    n = 50
    names = ("v", "h", "kfl", "kfr", "krl", "krr")
    r = RunResult(t_ns=np.arange(n, dtype=np.int64) * 10_000_000, state_names=names,
                  x=np.random.default_rng(1).normal(size=(n, 6)), std=np.full((n, 6), 0.1))
    groups = rh._other_groups(r)
    assert list(groups) == ["v", "h", "kfl kfr krl krr"]
    fig, _ = rh._fig_states(r, rh._Time(r))
    assert len(fig.axes) == 3
    assert [t.get_text() for t in fig.axes[2].get_legend().get_texts()] == list(names[2:])
