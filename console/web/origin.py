"""Which pages may talk to a console server: the Origin and Host checks.

A browser tab on any web site can open ``ws://127.0.0.1:8080``; the browser then sends
that site's origin in the ``Origin`` header, which the page cannot forge. So a server
accepts a WebSocket only when its ``Origin`` names the server itself (scheme http or
https, one of the server's own host names, the server's port), and answers an HTTP
request only when its ``Host`` header names the server too: a DNS name an attacker points
at 127.0.0.1 (DNS rebinding) is then refused, since its name is not one of ours.

The names a server answers to: the address it is bound to; for a loopback address also
``localhost``, ``127.0.0.1`` and ``[::1]``; for a wildcard address (0.0.0.0, ::) this
machine's host names and interface addresses; and any the operator adds
(``--allow-origin``, for a DNS name of the console machine, say).
"""

from __future__ import annotations

import fcntl
import ipaddress
import socket
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from urllib.parse import urlsplit

LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})
WILDCARD = frozenset({"0.0.0.0", "::", ""})
_SIOCGIFADDR = 0x8915


def _bare(host: str) -> str:
    """A host name as compared: lower case, IPv6 without brackets."""
    return host.strip().lower().removeprefix("[").removesuffix("]")


def is_loopback(host: str) -> bool:
    h = _bare(host)
    if h == "localhost":
        return True
    try:
        return ipaddress.ip_address(h).is_loopback
    except ValueError:
        return False


def _interface_addresses() -> set[str]:
    """IPv4 addresses of this machine's interfaces (and what the host name resolves to)."""
    out: set[str] = set()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for _, name in socket.if_nameindex():
            try:
                packed = fcntl.ioctl(s.fileno(), _SIOCGIFADDR,
                                     struct.pack("256s", name.encode()[:15]))
                out.add(socket.inet_ntoa(packed[20:24]))
            except OSError:
                continue  # an interface without an IPv4 address
    for hostname in {socket.gethostname(), socket.getfqdn()}:
        try:
            for info in socket.getaddrinfo(hostname, None):
                out.add(_bare(str(info[4][0])))
        except OSError:
            continue
    return out


def server_names(host: str, extra: Iterable[str] = ()) -> frozenset[str]:
    """The host names a server bound to ``host`` answers to."""
    names = {_bare(host)} | {_bare(e) for e in extra}
    if is_loopback(host):
        names |= LOOPBACK_NAMES
    elif _bare(host) in WILDCARD:
        names |= LOOPBACK_NAMES | _interface_addresses()
        names |= {_bare(socket.gethostname()), _bare(socket.getfqdn())}
    names.discard("")
    names -= {"0.0.0.0", "::"}
    return frozenset(names)


def _host_and_port(netloc: str, default_port: int) -> tuple[str, int] | None:
    try:
        parts = urlsplit(f"//{netloc}")
        port = parts.port
    except ValueError:
        return None
    if parts.hostname is None or parts.username is not None:
        return None
    return _bare(parts.hostname), port if port is not None else default_port


@dataclass(frozen=True)
class OriginPolicy:
    """The origins and Host names one server (bound to ``port``) accepts."""

    names: frozenset[str]
    port: int

    @classmethod
    def for_server(cls, host: str, port: int, extra: Iterable[str] = ()) -> OriginPolicy:
        return cls(server_names(host, extra), port)

    def origins(self) -> list[str]:
        """The accepted origins, for telling the operator (http; https likewise)."""
        return sorted(f"http://{f'[{n}]' if ':' in n else n}:{self.port}" for n in self.names)

    def refuse_host(self, host_header: str | None) -> str | None:
        """Why a request's Host header is refused, or None."""
        if not host_header:
            return "no Host header"
        hp = _host_and_port(host_header, 80)
        if hp is None or hp[0] not in self.names or hp[1] != self.port:
            return f"Host {host_header[:80]!r} is not this console"
        return None

    def refuse_origin(self, origin: str | None) -> str | None:
        """Why a WebSocket's Origin is refused, or None. A browser always sends it; a
        socket without one is refused too (the console's own pages all have one)."""
        if not origin:
            return "no Origin header"
        try:
            parts = urlsplit(origin)
        except ValueError:
            return "a malformed Origin"
        if parts.scheme not in ("http", "https") or parts.path not in ("", "/"):
            return f"Origin {origin[:80]!r} is not this console"
        hp = _host_and_port(parts.netloc, 443 if parts.scheme == "https" else 80)
        if hp is None or hp[0] not in self.names or hp[1] != self.port:
            return f"Origin {origin[:80]!r} is not this console"
        return None

    def refuse(self, headers: Mapping[str, str], websocket: bool) -> str | None:
        """Why a request is refused (Host always, Origin for a WebSocket), or None."""
        reason = self.refuse_host(headers.get("Host"))
        if reason is None and websocket:
            reason = self.refuse_origin(headers.get("Origin"))
        return reason
