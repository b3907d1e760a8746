"""Task tables against hostile input: deep nesting, numbers of thousands of digits, a
CSV cell beyond the csv module's limit, a map grid beyond the cap; and a property test:
whatever a table holds, the reader gives valid tasks or one InputError, nothing else."""

from __future__ import annotations

import json
import math
import string

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tocopt
from tocopt.batch import read_tasks, tasks_from_records
from tocopt.batch.cluster import WORKER_MEMORY, WORKERS_PER_CORE, worker_cap
from tocopt.batch.script_guard import guarded
from tocopt.batch.tasks import MAX_CELL_CHARS, MAX_MAP_CELLS, Task, map_tasks


def _one_line_error(path, m=2):
    with pytest.raises(tocopt.InputError) as info:
        read_tasks(path, m)
    message = str(info.value)
    assert "\n" not in message and len(message) < 2000, message[:300]
    return message


def test_deeply_nested_jsonl_is_a_bad_row(tmp_path):
    path = tmp_path / "t.jsonl"
    path.write_text('{"q0": [0, 0], "qf": [1, 0]}\n' + "[" * 100_000 + "]" * 100_000 + "\n")
    message = _one_line_error(path)
    assert "row 2 (line 2): JSON nested too deep" in message


def test_a_5000_digit_number_is_a_bad_row(tmp_path):
    path = tmp_path / "t.jsonl"
    path.write_text('{"q0": [0, 0], "qf": [1, 0], "N": ' + "9" * 5000 + "}\n")
    message = _one_line_error(path)
    assert "row 1 (line 1): not a usable JSON value" in message and "digits" in message
    # 400 digits parse as an int, but no float holds them
    path.write_text('{"q0": [0, 0], "qf": [1, 0], "N": ' + "9" * 400 + "}\n"
                    '{"q0": [0, ' + "9" * 400 + '], "qf": [1, 0]}\n')
    message = _one_line_error(path)
    assert "row 1 (line 1): N must be a whole number >= 1" in message
    assert "row 2 (line 2): q0 must be 2 numbers" in message


def test_a_csv_cell_over_the_limit(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("id,q0,qf\na,0 0,1 0\nb,0 0," + "1 " * (MAX_CELL_CHARS // 2 + 10) + "\n")
    message = _one_line_error(path)
    assert "line 3: not a readable CSV row" in message
    assert f"at most {MAX_CELL_CHARS:,} characters" in message


def test_map_grid_capped_before_anything_is_built():
    robot = tocopt.problem.paper_cases.example_robot("2dof")
    side = math.isqrt(MAX_MAP_CELLS)
    with pytest.raises(tocopt.InputError, match=r"100000 x 100000 goals is 10,000,000,000 tasks"):
        map_tasks(robot, (0, 1), 100_000, [0.0, 0.0])
    with pytest.raises(tocopt.InputError, match="at most 100,000"):
        map_tasks(robot, (0, 1), side + 1, [0.0, 0.0])
    assert len(map_tasks(robot, (0, 1), 3, [0.0, 0.0])) == 9


def test_worker_cap():
    assert worker_cap(2, None) == 2 * WORKERS_PER_CORE
    assert worker_cap(2, 3 * WORKER_MEMORY + 1) == 3  # memory binds first
    assert worker_cap(64, 10**15) == 64 * WORKERS_PER_CORE
    assert worker_cap(2, 0) == 1


def test_guard_found_in_the_script_source():
    source = ("import tocopt\n"                       # 1
              "def main():\n"                         # 2
              "    tocopt.solve_many([])\n"           # 3
              "main()\n"                              # 4
              "if __name__ == '__main__':\n"          # 5
              "    try:\n"                            # 6
              "        main()\n"                      # 7
              "    finally:\n"                        # 8
              "        pass\n"                        # 9
              "else:\n"                               # 10
              "    main()\n"                          # 11
              "if '__main__' == __name__: main()\n")  # 12
    assert [guarded(source, n) for n in range(1, 13)] == [
        False, False, False, False, False, True, True, True, True, False, False, True]
    assert guarded("if __name__ != '__main__':\n    main()\n", 2) is False


# ------------------------------------------------------------------ property tests
_json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True)
    | st.text(max_size=20),
    lambda children: st.lists(children, max_size=4)
    | st.dictionaries(st.text(max_size=8), children, max_size=4),
    max_leaves=12,
)
_keys = st.sampled_from(["id", "q0", "qf", "N", "dt_min", "dt_max", "u_max", "u_lower",
                         "u_upper", "preset", "max_iterations", "settings", "dt_bounds", "x"])
_records = st.dictionaries(_keys, _json_values | st.lists(st.floats(-4, 4), min_size=2, max_size=2),
                           max_size=8)


def _valid(task: Task, m: int) -> None:
    assert len(task.q0) == len(task.qf) == m
    assert all(math.isfinite(x) for x in (*task.q0, *task.qf))
    assert isinstance(task.N, int) and task.N >= 1
    assert 0 < task.dt_bounds[0] <= task.dt_bounds[1]
    assert task.preset in ("default", "paper")
    if task.control_bounds is not None:
        lo, hi = task.control_bounds
        assert all(a < b for a, b in zip(lo, hi))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(_records | _json_values, min_size=0, max_size=5))
def test_any_records_give_valid_tasks_or_an_input_error(records):
    try:
        tasks = tasks_from_records([(i + 1, i + 1, r) for i, r in enumerate(records)], 2)
    except tocopt.InputError:
        return
    assert len(tasks) == len(records) and len({t.id for t in tasks}) == len(tasks)
    for task in tasks:
        _valid(task, 2)


_printable = st.text(alphabet=string.printable + "\x00\u2028é[]{}\"", max_size=200)


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(text=_printable, suffix=st.sampled_from([".csv", ".jsonl"]),
       header=st.booleans())
def test_any_file_gives_valid_tasks_or_an_input_error(tmp_path, text, suffix, header):
    if header and suffix == ".csv":
        text = "id,q0,qf,N\n" + text
    path = tmp_path / f"t{suffix}"
    path.write_text(text, encoding="utf-8", newline="")
    try:
        tasks = read_tasks(path, 2)
    except tocopt.InputError as exc:
        assert str(exc)
        return
    for task in tasks:
        _valid(task, 2)


def test_write_read_round_trip_of_a_jsonl_line():
    line = json.dumps({"id": "r", "q0": [0, 0], "qf": [0.5, -0.5], "N": 7})
    [task] = tasks_from_records([(1, 1, json.loads(line))], 2)
    assert task == Task("r", (0.0, 0.0), (0.5, -0.5), 7)
