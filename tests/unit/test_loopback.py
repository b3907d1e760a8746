"""The live viewer's address: loopback or refused (tocopt.viz.meshcat_replay.loopback_host)."""

from __future__ import annotations

import pytest

import tocopt
from tocopt.viz.meshcat_replay import loopback_host


@pytest.mark.parametrize("host", ["127.0.0.1", "127.0.0.2", "127.255.0.9", "::1", "localhost",
                                  "LocalHost"])
def test_loopback_addresses_are_taken(host):
    assert loopback_host(host) == host


@pytest.mark.parametrize("host", ["0.0.0.0", "::", "0:0:0:0:0:0:0:0", "10.0.0.1", "192.168.1.10",
                                  "::ffff:192.168.1.10", "128.0.0.1", "example.org",
                                  "localhost.example.org", "127.0.0.1 ", "", None, 1])
def test_anything_else_is_refused_saying_what_would_do(host):
    with pytest.raises(tocopt.InputError) as info:
        loopback_host(host)
    message = str(info.value)
    assert "loopback" in message and "127.0.0.1" in message and "ssh -L" in message
