"""tocopt robustness and tocopt solve --torque-margin on the command line."""

import json

import numpy as np
import pytest

from tocopt.cli import main


@pytest.fixture(scope="module")
def result_file(mk2_result, tmp_path_factory):
    return mk2_result.save(tmp_path_factory.mktemp("rob") / "result.json")


def test_robustness_writes_its_report_and_plot_reproducibly(result_file, tmp_path, capsys):
    args = ["robustness", str(result_file), "--samples", "3", "--seed", "4", "--workers", "1"]
    assert main(args + ["--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert "open loop: final error median" in out and "feedback" in out
    assert main(args + ["--out", str(tmp_path / "b")]) == 0
    a = json.loads((tmp_path / "a" / "robustness.json").read_text())
    b = json.loads((tmp_path / "b" / "robustness.json").read_text())
    assert a == b
    assert a["samples"] == 3 and len(a["feedback"]["final_error"]) == 3
    assert a["open_loop"]["worst"] == max(a["open_loop"]["final_error"])
    png = (tmp_path / "a" / "robustness.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("extra, match", [
    (["--samples", "0"], "samples"), (["--mass-error", "1.5"], "mass_error"),
    (["--friction-error", "-1"], "friction_error"), (["--feedback-rate", "0"], "sample rate"),
])
def test_robustness_refuses_bad_arguments(result_file, tmp_path, capsys, extra, match):
    assert main(["robustness", str(result_file), "--workers", "1"] + extra) == 2
    err = capsys.readouterr().err
    assert err.startswith("tocopt: error: ") and match in err and err.count("\n") == 1


@pytest.mark.parametrize("margin", ["1", "-0.2", "1.5"])
def test_solve_refuses_a_bad_torque_margin(tmp_path, capsys, margin):
    assert main(["solve", "--example", "mk2", "--torque-margin", margin, "--no-replay",
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "torque_margin must be in [0, 1)" in err
    assert not (tmp_path / "o" / "result.json").exists()


def test_the_robustness_figure_shows_both_controllers(mk2_result):
    from tocopt.execution.robustness import robustness
    from tocopt.viz.robustness import plot_robustness

    r = robustness(mk2_result, samples=2, workers=1)
    fig = plot_robustness(r)
    top = fig.axes[0]
    ys = [line.get_ydata() for line in top.lines if line.get_linestyle() == "None"]
    np.testing.assert_array_equal(ys[0], r.open_loop.final_error)
    np.testing.assert_array_equal(ys[1], r.feedback.final_error)
    assert len(fig.axes) == 3


def test_solve_with_a_torque_margin_plans_inside_and_costs_time(mk2_result, tmp_path, capsys):
    import tocopt

    assert main(["solve", "--example", "mk2", "--torque-margin", "0.1", "--no-replay",
                 "--out", str(tmp_path)]) == 0
    sol = tocopt.load(tmp_path / "result.json")
    p = sol.problem
    assert p.torque_margin == 0.1
    np.testing.assert_allclose(p.u_upper, 0.9 * p.u_upper_physical, rtol=1e-15)
    assert np.all(np.abs(sol.controls) <= p.u_upper * (1 + 1e-12))
    assert np.any(np.isclose(np.abs(sol.controls), p.u_upper, rtol=1e-6))  # it uses them
    assert sol.t_final > mk2_result.t_final  # less torque, a slower motion
