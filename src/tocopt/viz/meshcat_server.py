"""The meshcat server of a live replay, run as ``python -m tocopt.viz.meshcat_server``.

meshcat 0.3.2's own server (``meshcat.servers.zmqserver``) passes tornado a port and no
address, which tornado takes as every interface. This one is the same bridge with two
changes:

- the web server listens on ``--host`` only, a loopback address (127.0.0.1 unless asked
  otherwise; any other is refused with exit code 2), and the ZMQ command socket always on
  127.0.0.1 (it accepts scene commands from anyone who can reach it);
- it dies with its parent: it watches its stdin, a pipe whose other end only the parent
  holds, and exits when that pipe closes (the parent exited, was killed or crashed), so no
  orphaned server stays listening.

It prints ``zmq_url=...`` and ``web_url=...`` on stdout, as meshcat's server does.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import warnings


def _exit_when_parent_goes() -> None:
    """Block on stdin until EOF (the parent's end of the pipe closed), then exit."""
    try:
        while sys.stdin.buffer.read(1 << 12):
            pass
    finally:
        os._exit(0)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m tocopt.viz.meshcat_server")
    parser.add_argument("--host", default="127.0.0.1", help="address of the web page")
    args = parser.parse_args(argv)
    from tocopt.viz.meshcat_replay import loopback_host
    from tocopt.errors import InputError

    try:
        host = loopback_host(args.host)
    except InputError as exc:
        parser.error(str(exc))

    threading.Thread(target=_exit_when_parent_goes, daemon=True).start()
    with warnings.catch_warnings():  # meshcat 0.3.2 imports zmq.eventloop.ioloop (deprecated)
        warnings.simplefilter("ignore", DeprecationWarning)
        import tornado.web
        from meshcat.servers import zmqserver

    class _Application(tornado.web.Application):
        def listen(self, port, address=None, **kwargs):  # noqa: D401 - tornado's API
            return super().listen(port, address=host, **kwargs)

    class _Bridge(zmqserver.ZMQWebSocketBridge):
        def make_app(self):
            return _Application([
                (r"/static/(.*)", zmqserver.StaticFileHandlerNoCache,
                 {"path": zmqserver.VIEWER_ROOT, "default_filename": zmqserver.VIEWER_HTML}),
                (r"/", zmqserver.WebSocketHandler, {"bridge": self}),
            ])

    # host="127.0.0.1" is where the ZMQ socket binds; the web page's address is `host`
    bridge = _Bridge(host="127.0.0.1")
    display = f"[{host}]" if ":" in host else host
    bridge.web_url = f"http://{display}:{bridge.fileserver_port}/static/"
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    bridge.run()


if __name__ == "__main__":
    main()
