"""Reference paths: the paper's equations, user callables and CSV files with their errors."""

from __future__ import annotations

import numpy as np
import pytest

from mecanum_sim.errors import PathError
from mecanum_sim.task.paths import Path, get_path


def test_paper_paths_match_equations_and_settings():
    t = np.linspace(0, 30, 61)
    w = 2 * np.pi / 30
    circle = get_path("circle")
    np.testing.assert_allclose(
        circle.sample(t), np.c_[2.5 * np.sin(w * t), 3.5 - 2.5 * np.cos(w * t), np.full_like(t, 0.5)]
    )
    assert circle.start_pose == (0.0, 0.0, 0.0) and circle.default_q == 25 and circle.q_range == (13, 50)
    assert circle.default_disturbance_m == 0.2
    inf = get_path("infinity")
    np.testing.assert_allclose(inf.sample(t)[:, 1], 0.9 + 0.7 * np.sin(2 * w * t))
    assert inf.start_pose == (1.1, 0.6, 0.0) and inf.default_q == 15 and inf.q_range == (9, 15)
    assert inf.default_disturbance_m == 0.1


@pytest.mark.parametrize("name", ["circle", "infinity"])
def test_analytic_velocity_is_the_derivative(name):
    path = get_path(name)
    t = np.linspace(0.1, 29.9, 50)
    h = 1e-5
    fd = (path.sample(t + h) - path.sample(t - h)) / (2 * h)
    np.testing.assert_allclose(path.velocity(t), fd, atol=1e-6)


def test_callable_path_velocity_by_differences():
    path = Path.from_callable(lambda t: [np.cos(t), np.sin(t), 0.3 * t])
    t = np.array([0.5, 1.0, 2.0])
    np.testing.assert_allclose(path.velocity(t), np.c_[-np.sin(t), np.cos(t), np.full(3, 0.3)], atol=1e-6)
    assert path.start_pose == pytest.approx((1.0, 0.0, 0.0))


def test_callable_path_heading_crossing_pi_has_finite_rate():
    path = Path.from_callable(lambda t: [0, 0, (np.pi - 0.01 + t + np.pi) % (2 * np.pi) - np.pi])
    assert path.velocity([0.01])[0, 2] == pytest.approx(1.0, abs=1e-6)


def test_bad_callable_is_reported():
    with pytest.raises(PathError, match="3 finite numbers"):
        Path.from_callable(lambda t: [t, 0])
    with pytest.raises(PathError, match="ZeroDivisionError"):
        Path.from_callable(lambda t: [1 / t, 0, 0])


def test_csv_path_interpolates_smoothly(tmp_path):
    ref = get_path("circle")
    t = np.arange(0, 30.01, 0.5)
    poses = ref.sample(t)
    file = tmp_path / "circle.csv"
    np.savetxt(file, np.c_[t, poses], delimiter=",", header="t,x,y,phi", comments="")
    path = get_path(str(file))
    tq = np.linspace(1, 29, 37)
    np.testing.assert_allclose(path.sample(tq), ref.sample(tq), atol=2e-4)
    np.testing.assert_allclose(path.velocity(tq), ref.velocity(tq), atol=2e-3)
    assert path.name == "circle"
    # Outside the file's time range the pose holds and the velocity is zero.
    np.testing.assert_allclose(path.sample([40.0])[0], poses[-1], atol=1e-12)
    np.testing.assert_allclose(path.velocity([40.0])[0], 0.0)


def test_csv_heading_wraps_through_pi(tmp_path):
    t = np.arange(8) * 0.5
    phi = (3.0 + 0.2 * t + np.pi) % (2 * np.pi) - np.pi  # crosses +pi -> -pi between rows
    path = Path.from_csv(_write(tmp_path / "spin.csv", "t,x,y,phi", np.c_[t, t, 0 * t, phi]))
    np.testing.assert_allclose(path.velocity(np.linspace(0.2, 3.3, 20))[:, 2], 0.2, atol=1e-6)
    assert np.all(np.abs(path.sample(np.linspace(0, 3.5, 30))[:, 2]) <= np.pi)


def test_csv_columns_are_read_by_name(tmp_path):
    t = np.arange(5.0)
    path = Path.from_csv(_write(tmp_path / "cols.csv", "phi,extra,y,x,t", np.c_[0.1 * t, 9 + t, 2 * t, t, t]))
    np.testing.assert_allclose(path.sample([2.0])[0], [2.0, 4.0, 0.2], atol=1e-12)


def _write(file, header, rows):
    lines = [header] + [",".join(f"{v:.12g}" for v in r) for r in rows]
    file.write_text("\n".join(lines) + "\n")
    return file


@pytest.mark.parametrize(
    "header, rows, message",
    [
        ("t,x,y", [[0, 0, 0]] * 5, r"lacks column\(s\) phi"),
        ("t,x,y,phi", [[0, 0, 0, 0], [1, 0, 0, 0], [1, 1, 0, 0], [2, 0, 0, 0]], "row 4: t = 1 is not greater"),
        (
            "t,x,y,phi",
            [[0, 0, 0, 0], [1, float("nan"), 0, 0], [2, 0, 0, 0], [3, 0, 0, 0]],
            "row 3: 'nan' is not a finite",
        ),
        (
            "t,x,y,phi",
            [[0, 0, 0, 0], [1, float("inf"), 0, 0], [2, 0, 0, 0], [3, 0, 0, 0]],
            "row 3: 'inf' is not a finite",
        ),
        (
            "t,x,y,phi,t",
            [[0, 0, 0, 0, 0], [1, 0, 0, 0, 0], [2, 0, 0, 0, 0], [3, 0, 0, 0, 0]],
            "column.s. t more than once",
        ),
        (
            "t,x,Y,phi,y",
            [[0, 0, 0, 0, 0], [1, 0, 0, 0, 0], [2, 0, 0, 0, 0], [3, 0, 0, 0, 0]],
            "column.s. y more than once",
        ),
        ("t,x,y,phi", [[0, 0, 0, 0], [1, 0, 0, 0], [2, 0, 0, 0]], "3 data row"),
    ],
)
def test_bad_csv_names_file_and_row(tmp_path, header, rows, message):
    file = _write(tmp_path / "bad.csv", header, rows)
    with pytest.raises(PathError, match=message) as err:
        get_path(str(file))
    assert "bad.csv" in str(err.value)


def test_missing_csv_and_unknown_name():
    with pytest.raises(PathError, match="does not exist"):
        get_path("no/such/file.csv")
    with pytest.raises(PathError, match="valid: circle, infinity"):
        get_path("square")


def test_csv_numbers_are_parsed_strictly(tmp_path):
    """Python's float() reads '1_000' as 1000 and ' inf' as infinity; a path CSV accepts plain decimals only."""
    file = tmp_path / "under.csv"
    file.write_text("t,x,y,phi\n0,0,0,0\n1,1_000,0,0\n2,0,0,0\n3,0,0,0\n")
    with pytest.raises(PathError, match=r"row 3: '1_000' is not a finite decimal number"):
        get_path(str(file))
    file.write_text("t,x,y,phi\n0,+0,0,0\n1, .5 ,1e-3,-2.\n2,5.,2E+1,0\n3,0,0,0\n")
    np.testing.assert_allclose(Path.from_csv(file).sample([1.0])[0], [0.5, 1e-3, -2.0], atol=1e-12)
