"""The replay exposes nothing: the page is written without any server, the live viewer
listens on loopback only (checked on the server process's own listening sockets), and the
server dies with the process that started it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import psutil
import pytest

import tocopt
import tocopt.viz
from fixtures import tocopt_command

LOOPBACK = {"127.0.0.1", "::1"}


def _listening(pid: int) -> list[tuple[str, int]]:
    conns = psutil.Process(pid).net_connections(kind="inet")
    return sorted((c.laddr.ip, c.laddr.port) for c in conns if c.status == psutil.CONN_LISTEN)


def _wait_gone(pid: int, seconds: float = 15.0) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            if psutil.Process(pid).status() == psutil.STATUS_ZOMBIE:
                return True
        except psutil.NoSuchProcess:
            return True
        time.sleep(0.1)
    return False


def test_replay_page_starts_no_process_and_opens_no_socket(mk2_result, tmp_path, monkeypatch):
    def no_process(*args, **kwargs):
        raise AssertionError("to_html started a process")

    monkeypatch.setattr(subprocess, "Popen", no_process)
    me = psutil.Process()
    before = _listening(me.pid)
    # earlier tests may have left helpers of their own (multiprocessing's resource
    # tracker after a Dask cluster): only new children count
    children = {p.pid for p in me.children()}
    path = tocopt.viz.to_html(mk2_result, tmp_path / "replay.html")
    assert _listening(me.pid) == before
    assert {p.pid for p in me.children()} == children
    html = path.read_text(encoding="utf-8")
    assert html.lstrip().lower().startswith("<!doctype html>")
    # the scene and the animation are in the page: one command per message, several
    assert html.count("viewer.handle_command_bytearray") > 10


def test_live_viewer_listens_on_loopback_only(mk2_result):
    replay = tocopt.viz.play(mk2_result)
    try:
        server = replay.viewer.window.server_proc.pid
        sockets = _listening(server)
        assert len(sockets) >= 2, sockets  # the web page and the ZMQ command socket
        assert {ip for ip, _ in sockets} <= LOOPBACK, sockets
        # and nothing of ours listens elsewhere either
        assert {ip for ip, _ in _listening(os.getpid())} <= LOOPBACK
    finally:
        replay.close()
    assert _wait_gone(server)


@pytest.mark.parametrize("host", ["0.0.0.0", "::", "192.168.1.10", "example.org", "", None])
def test_a_host_beyond_loopback_is_refused_before_any_server(mk2_result, monkeypatch, host):
    def no_process(*args, **kwargs):
        raise AssertionError("play started a process for a refused host")

    monkeypatch.setattr(subprocess, "Popen", no_process)
    with pytest.raises(tocopt.InputError, match="loopback"):
        tocopt.viz.play(mk2_result, host=host)


def test_replay_command_refuses_a_host_beyond_loopback(mk2_result, tmp_path):
    result = mk2_result.save(tmp_path / "result.json")
    proc = subprocess.run(tocopt_command() + ["replay", str(result), "--host", "0.0.0.0"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("tocopt: error: host must be a loopback address"), proc.stderr
    assert "ssh -L" in proc.stderr and proc.stdout == ""


def test_the_server_module_itself_refuses_a_host_beyond_loopback():
    proc = subprocess.run([sys.executable, "-m", "tocopt.viz.meshcat_server", "--host", "0.0.0.0"],
                          stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "loopback" in proc.stderr and proc.stdout == ""


def test_another_loopback_address_is_served_there_only(mk2_result):
    replay = tocopt.viz.play(mk2_result, host="127.0.0.2")
    try:
        ips = {ip for ip, _ in _listening(replay.viewer.window.server_proc.pid)}
        assert "127.0.0.2" in ips and ips <= {"127.0.0.1", "127.0.0.2"}, ips
        assert replay.url.startswith("http://127.0.0.2:")
    finally:
        replay.close()


def test_viewer_server_dies_when_its_parent_is_killed(mk2_result, tmp_path):
    result = mk2_result.save(tmp_path / "result.json")
    script = textwrap.dedent(f"""
        import sys, time, tocopt, tocopt.viz
        replay = tocopt.viz.play(tocopt.load({str(result)!r}))
        print(replay.viewer.window.server_proc.pid, flush=True)
        time.sleep(600)
    """)
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        server = int(parent.stdout.readline())
        assert psutil.pid_exists(server)
        parent.kill()  # SIGKILL: no handler, no atexit runs
        parent.wait(timeout=30)
    finally:
        if parent.poll() is None:
            parent.kill()
    assert _wait_gone(server), "the meshcat server outlived its parent"


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_terminated_replay_command_stops_its_server(mk2_result, tmp_path, sig, code):
    result = mk2_result.save(tmp_path / "result.json")
    proc = subprocess.Popen(tocopt_command() + ["replay", str(result)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("meshcat viewer: http://127.0.0.1:"), line + proc.stderr.read()
        servers = [c.pid for c in psutil.Process(proc.pid).children()]
        assert servers
        for pid in servers:
            assert {ip for ip, _ in _listening(pid)} <= LOOPBACK
        proc.send_signal(sig)
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code
    assert all(_wait_gone(pid) for pid in servers)
