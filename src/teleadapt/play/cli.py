"""``teleadapt play [--scenario NAME_OR_FILE] [--host 127.0.0.1] [--port 8000]``: the browser playground.

The scenario file is checked first (an error ends the command at once); then the server starts and prints
its address, and the session is prepared in the background (:class:`~teleadapt.play.warmup.Warmup`: a
minute of compiling the first time), the page saying so meanwhile.  ``ready`` on the terminal, with the
compute time per sample, once tabs get a session; a scenario that cannot be played ends the command.
"""

from __future__ import annotations

import ipaddress
import socket
import sys
import time

__all__ = ["add_parser", "public_address"]

#: Host names that serve this machine only.
_LOOPBACK = ("localhost", "127.0.0.1", "::1")
#: Host names that serve every network interface.
_EVERY = ("0.0.0.0", "", "::")


def add_parser(subparsers) -> None:
    """Register the ``play`` sub-command on an ``argparse`` subparsers object."""
    p = subparsers.add_parser(
        "play",
        help="a browser playground: drag the master with the mouse, watch the slave follow and adapt",
        description="Start a local web server and print its address.  The page's mouse is the operator's hand; "
        "the teleoperator runs on the server at its control rate (1 kHz) in real time with the compiled engine.",
    )
    p.add_argument(
        "--scenario",
        default=None,
        metavar="NAME_OR_FILE",
        help="a built-in scenario or a TOML file (default: the playground's two arms and a wall)",
    )
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to listen on (default 127.0.0.1: this machine only; 0.0.0.0: every network interface, "
        "so that anyone who can reach this machine can open sessions)",
    )
    p.add_argument("--port", type=int, default=8000, help="TCP port (default 8000; 0: any free port)")
    p.add_argument("--max-sessions", type=int, default=4, help="tabs served at once (default 4)")
    p.set_defaults(func=_play)


def _say(text: str, err: bool = False) -> None:
    print(f"teleadapt play: {text}", file=sys.stderr if err else sys.stdout, flush=True)


def _play(args) -> int:
    try:
        import uvicorn

        from .server import PROGRESS_PERIOD_S, create_app
    except ImportError as exc:
        _say(f"needs the play extra: pip install 'teleadapt[play]' ({exc})", err=True)
        return 2
    from ..scenarios.schema import ScenarioError
    from .session import load_play_scenario
    from .warmup import Warmup

    if not 0 <= args.port <= 65535:
        _say(f"--port must be in [0, 65535], got {args.port}", err=True)
        return 2
    if args.max_sessions < 1:
        _say(f"--max-sessions must be >= 1, got {args.max_sessions}", err=True)
        return 2
    try:
        sc = load_play_scenario(args.scenario)
    except (ScenarioError, ValueError) as exc:
        _say(str(exc), err=True)
        return 2
    server: uvicorn.Server | None = None

    def finished(warm: Warmup) -> None:
        if warm.error is not None:  # the command ends, once the pages waiting have been told
            _say(warm.error, err=True)
            time.sleep(2 * PROGRESS_PERIOD_S)
            if server is not None:
                server.should_exit = True
            return
        assert warm.pace is not None
        us, dt = warm.pace
        verdict = "keeps pace" if us * 1e-6 < 0.5 * dt else "CANNOT keep pace"
        _say(f"ready: {sc.name}, {us:.1f} us of compute per {dt * 1e3:g} ms sample: {verdict}")

    warmup = Warmup(sc, report=_say, finished=finished)
    app = create_app(warmup.make_session, max_sessions=args.max_sessions, warmup=warmup)
    config = uvicorn.Config(
        app, host=args.host, port=args.port, log_level="warning", ws="websockets-sansio", ws_max_size=1 << 20
    )
    server = uvicorn.Server(config)
    _announce(server, args.host, warmup)
    try:
        server.run()
    except KeyboardInterrupt:  # uvicorn shuts down on Ctrl-C, then raises the signal again for its caller
        pass
    except SystemExit:  # uvicorn exits when it cannot start (its own line says why)
        pass
    if not server.started:
        _say(f"could not listen on {args.host}:{args.port} (in use? --port 0 picks a free one)", err=True)
        return 2
    if warmup.error is not None:
        return 2
    _say("stopped")
    return 0


def _announce(server, host: str, warmup) -> None:
    """Once the socket is bound (the port may have been 0: any free port): a warning if it serves other
    machines, the address to open, and the warmup started."""
    startup = server.startup

    async def announced(sockets=None):
        await startup(sockets=sockets)
        if not server.started:
            return
        port = server.servers[0].sockets[0].getsockname()[1]
        if host not in _LOOPBACK:
            _say(
                f"warning: --host {host or '0.0.0.0'} serves "
                + ("every network interface" if host in _EVERY else "other machines")
                + ": anyone who can reach this machine can open sessions and use its processor "
                "(the default, --host 127.0.0.1, serves this machine only)"
            )
        shown = public_address() if host in _EVERY else host
        here = f" (on this machine also http://127.0.0.1:{port}/)" if shown not in _LOOPBACK else ""
        _say(f"open http://{_url_host(shown)}:{port}/{here} (Ctrl-C stops)")
        warmup.start()

    server.startup = announced


def public_address() -> str:
    """This machine's address on its network (that of the interface of the default route), for the URL of a
    server that listens on every interface; 127.0.0.1 if it has none.  No packet is sent."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))  # TEST-NET-1 (RFC 5737): routed like any address, never reached
            return s.getsockname()[0]
        except OSError:  # no route: no network
            return "127.0.0.1"


def _url_host(host: str) -> str:
    """``host`` as it stands in a URL (an IPv6 address in brackets)."""
    try:
        return f"[{host}]" if ipaddress.ip_address(host).version == 6 else host
    except ValueError:  # a name
        return host
