"""Contact CSV reading and building a contact map on the 83 Hz tick grid."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tacplan.config import DEFAULT
from tacplan.errors import ContactCsvError, InputError
from tacplan.maps.build import build_from_contacts, read_contacts_csv


def csv_file(tmp_path, text, name="c.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, needle", [
    ("", "empty file"),
    ("t_s,x_m\n0,1\n", "missing column(s) y_m"),
    ("time,x,y\n0,1,2\n", "missing column(s) t_s, x_m, y_m"),
    ("t_s,x_m,y_m\n0,1,abc\n", "line 2: column y_m = 'abc' is not a number"),
    ("t_s,x_m,y_m\n0,1,2\n1,nan,2\n", "line 3: column x_m = 'nan' is not finite"),
    ("t_s,x_m,y_m\n0,1,2\ninf,1,2\n", "line 3: column t_s = 'inf' is not finite"),
    ("t_s,x_m,y_m,force_n\n0,1,2\n", "line 2: 3 fields, header has 4"),
    ("t_s,x_m,y_m,force_n\n0,1,2,-3\n", "force_n = -3.0 is negative"),
])
def test_csv_errors_name_file_line_column(tmp_path, text, needle):
    p = csv_file(tmp_path, text)
    with pytest.raises(ContactCsvError) as exc:
        read_contacts_csv(p)
    assert str(p) in str(exc.value) and needle in str(exc.value)


def test_csv_sorted_optional_force_extra_columns(tmp_path):
    p = csv_file(tmp_path, "note,y_m,x_m,t_s\na,1,2,5\nb,3,4,1\n\n")
    t = read_contacts_csv(p)
    assert t.t_s.tolist() == [1.0, 5.0] and t.x_m.tolist() == [4.0, 2.0]
    assert t.force_n.tolist() == [0.0, 0.0]


def naive_memory(t, x, y, geom, half_life, alpha, tick_hz, at):
    """Tick by tick: multiply the whole grid, then add alpha once per contacted cell."""
    m = np.zeros(geom.shape)
    dt = 1.0 / tick_hz
    t0 = t[0]
    ticks = np.ceil((t - t0) / dt - 1e-9).astype(int)
    f = 2.0 ** (-dt / half_life)
    cur = 0
    last = max(ticks) if len(ticks) else 0
    for k in range(last + 1):
        if k > 0:
            m *= f
        cur = t0 + k * dt
        sel = ticks == k
        ix, iy = geom.world_to_cell(x[sel], y[sel])
        ok = geom.in_bounds(ix, iy)
        for cx, cy in set(zip(ix[ok].tolist(), iy[ok].tolist(), strict=True)):
            m[cy, cx] += alpha
    m *= 2.0 ** (-(at - cur) / half_life)
    return m


def test_build_matches_naive_tick_simulation():
    rng = np.random.default_rng(7)
    n = 400
    t = np.sort(rng.random(n) * 20.0)
    x = rng.random(n) * 2.0
    y = rng.random(n) * 1.0
    # a burst of repeated contacts on one cell within one tick must count once
    t = np.concatenate([t, [10.0, 10.001, 10.002]])
    x = np.concatenate([x, [1.01, 1.011, 1.012]])
    y = np.concatenate([y, [0.5, 0.501, 0.502]])
    order = np.argsort(t)
    t, x, y = t[order], x[order], y[order]
    from tacplan.maps.build import ContactTable

    cfg = DEFAULT.replace("memory", half_life_s=3.0, alpha=2.0)
    cmap, rep = build_from_contacts(ContactTable(t, x, y, np.ones(len(t))), cfg,
                                    bounds=(0.0, 0.0, 2.0, 1.0), at_s=25.0)
    want = naive_memory(t, x, y, cmap.geometry, 3.0, 2.0, 83.0, 25.0)
    np.testing.assert_allclose(cmap.memory, want, rtol=1e-9, atol=1e-300)
    assert rep.applied == len(t) and rep.dropped_outside == 0
    assert cmap.time_s == 25.0


def test_outside_contacts_counted_and_dropped_and_future_ones_left_out(tmp_path):
    p = csv_file(tmp_path, "t_s,x_m,y_m\n0,0.5,0.5\n1,5,5\n2,0.6,0.6\n3,0.7,0.7\n")
    table = read_contacts_csv(p)
    cmap, rep = build_from_contacts(table, DEFAULT, bounds=(0, 0, 1, 1), at_s=2.5)
    assert rep.dropped_outside == 1
    assert rep.after_report_time == 1
    assert rep.applied == 2
    assert len(cmap.contacts) == 2
    assert cmap.time_s == 2.5


def test_default_bounds_cover_contacts_with_margin(tmp_path):
    p = csv_file(tmp_path, "t_s,x_m,y_m\n0,1,2\n1,3,2\n")
    cmap, _ = build_from_contacts(read_contacts_csv(p), DEFAULT)
    x0, y0, x1, y1 = cmap.geometry.bounds
    m = DEFAULT.grid.margin_m
    assert x0 == pytest.approx(1 - m) and y0 == pytest.approx(2 - m)
    assert x1 >= 3 + m - 1e-9 and y1 >= 2 + m - 1e-9
    # memory reported at the last contact: the first contact decayed by 1 s (on ticks)
    q0 = cmap.query(1.0, 2.0)["memory"]
    q1 = cmap.query(3.0, 2.0)["memory"]
    assert q1 == pytest.approx(1.0)
    assert q0 == pytest.approx(2.0 ** (-math.ceil(83 - 1e-9) / 83 / 10.0), rel=1e-12)


def test_no_contacts_needs_bounds(tmp_path):
    p = csv_file(tmp_path, "t_s,x_m,y_m\n")
    with pytest.raises(InputError, match="no contacts"):
        build_from_contacts(read_contacts_csv(p), DEFAULT)
    cmap, rep = build_from_contacts(read_contacts_csv(p), DEFAULT, bounds=(0, 0, 1, 1))
    assert rep.applied == 0 and cmap.memory.max() == 0.0
