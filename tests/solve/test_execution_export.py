"""tocopt export: the ROS, CSV and Parquet files read back against Solution.sample."""

import csv
import json

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

import tocopt
from tocopt.cli import main
from tocopt.execution.feedback import gains_for


@pytest.fixture(scope="module")
def result_file(mk2_result, tmp_path_factory):
    return mk2_result.save(tmp_path_factory.mktemp("export") / "result.json")


@pytest.fixture(scope="module")
def samples(mk2_result):
    return mk2_result.sample(1000)


@pytest.mark.parametrize("name, reader", [("traj.yaml", yaml.safe_load), ("traj.json", json.loads)])
def test_ros_file_reads_back_as_the_samples(result_file, samples, mk2_result, tmp_path, name, reader):
    out = tmp_path / name
    assert main(["export", str(result_file), "--rate", "1000", "--format", "ros", "--out", str(out)]) == 0
    msg = reader(out.read_text())
    assert set(msg) == {"header", "joint_names", "points"}
    assert msg["joint_names"] == mk2_result.problem.robot.joint_names
    points = msg["points"]
    assert len(points) == samples.t.shape[0]
    sec = np.array([p["time_from_start"]["sec"] for p in points])
    nsec = np.array([p["time_from_start"]["nanosec"] for p in points])
    assert np.all((0 <= nsec) & (nsec < 10**9)) and sec.dtype.kind == "i"
    total = sec * 10**9 + nsec
    assert np.all(np.diff(total) > 0)  # strictly monotone in nanoseconds
    np.testing.assert_allclose(total * 1e-9, samples.t, atol=0.51e-9, rtol=0)
    assert total[-1] == round(mk2_result.t_final * 1e9)
    for key, arr in (("positions", samples.q), ("velocities", samples.v),
                     ("accelerations", samples.a), ("effort", samples.tau)):
        np.testing.assert_array_equal(np.array([p[key] for p in points]), arr)


def test_csv_and_parquet_have_named_columns_with_units(result_file, samples, mk2_result, tmp_path):
    names = mk2_result.problem.robot.joint_names
    expected = (["t [s]"] + [f"q_{j} [rad]" for j in names] + [f"v_{j} [rad/s]" for j in names]
                + [f"a_{j} [rad/s^2]" for j in names] + [f"tau_{j} [N m]" for j in names])
    for fmt in ("csv", "parquet"):
        out = tmp_path / f"m.{fmt}"
        assert main(["export", str(result_file), "--rate", "1000", "--format", fmt, "--out", str(out)]) == 0
        if fmt == "csv":
            rows = list(csv.reader(out.open()))
            header, data = rows[0], np.array(rows[1:], dtype=float)
        else:
            table = pq.read_table(out)
            header, data = table.column_names, np.column_stack([table[c].to_numpy() for c in table.column_names])
        assert header == expected
        assert data.shape == (samples.t.shape[0], 1 + 4 * 5)
        np.testing.assert_array_equal(data[:, 0], samples.t)
        np.testing.assert_array_equal(data[:, 1:6], samples.q)
        np.testing.assert_array_equal(data[:, 16:21], samples.tau)


def test_gains_are_written_beside_at_the_control_rate(result_file, mk2_result, tmp_path):
    out = tmp_path / "m.csv"
    assert main(["export", str(result_file), "--rate", "500", "--format", "csv", "--with-gains",
                 "--out", str(out)]) == 0
    rows = list(csv.reader((tmp_path / "m.gains.csv").open()))
    data = np.array(rows[1:], dtype=float)
    N = mk2_result.problem.N
    assert data.shape == (N, 2 + 5 * 10)
    np.testing.assert_allclose(data[:, 0], mk2_result.dt * np.arange(N), rtol=1e-15)
    K = gains_for(mk2_result.problem, mk2_result.controls, mk2_result.dt).K
    np.testing.assert_array_equal(data[:, 2:].reshape(N, 5, 10), K)
    assert rows[0][2] == f"K_{mk2_result.problem.robot.joint_names[0]}_q_{mk2_result.problem.robot.joint_names[0]} [N m/rad]"


def _refused(argv, capsys, folder):
    before = sorted(p.name for p in folder.iterdir())
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("tocopt: error: ") and err.count("\n") == 1
    assert sorted(p.name for p in folder.iterdir()) == before  # nothing written, no temp file
    return err


@pytest.mark.parametrize("rate", ["0", "-5", "2e6", "nan"])
def test_bad_rates_are_refused(result_file, tmp_path, capsys, rate):
    err = _refused(["export", str(result_file), "--rate", rate, "--format", "csv",
                    "--out", str(tmp_path / "m.csv")], capsys, tmp_path)
    assert "sample rate" in err


def test_unwritable_targets_are_refused(result_file, tmp_path, capsys):
    (tmp_path / "a_file").write_text("x")
    for out, what in ((tmp_path, "is a folder"), (tmp_path / "a_file" / "m.csv", "not a folder")):
        err = _refused(["export", str(result_file), "--rate", "100", "--format", "ros",
                        "--out", str(out)], capsys, tmp_path)
        assert what in err
    err = _refused(["export", str(tmp_path / "missing.json"), "--rate", "100", "--format", "csv",
                    "--out", str(tmp_path / "m.csv")], capsys, tmp_path)
    assert "not found" in err
    _refused(["export", str(result_file), "--rate", "100", "--format", "xml",
              "--out", str(tmp_path / "m.xml")], capsys, tmp_path)


def test_a_result_not_converged_needs_force(mk2, tmp_path, capsys):
    problem = tocopt.TimeOptimalProblem(mk2, np.zeros(5), np.radians([90, -90, 90, 0, 0]), N=6)
    sol = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=1))
    assert not sol.converged
    path = sol.save(tmp_path / "r.json")
    out = tmp_path / "m.yaml"
    err = _refused(["export", str(path), "--rate", "100", "--format", "ros", "--out", str(out)],
                   capsys, tmp_path)
    assert "not converged" in err and "--force" in err
    assert main(["export", str(path), "--rate", "100", "--format", "ros", "--force", "--out", str(out)]) == 0
    assert len(yaml.safe_load(out.read_text())["points"]) == sol.sample(100).t.shape[0]
