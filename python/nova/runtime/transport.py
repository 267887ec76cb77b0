"""The byte links to a flight controller and their address strings.

``udp:HOST:PORT``      listen on HOST:PORT (PX4's convention: PX4 SITL sends to the companion's port 14540, a
                       flight controller on Ethernet to its configured partner); replies go to the address the
                       flight controller's packets come from, so nothing is sent before it has been heard.
``udpout:HOST:PORT``   send to HOST:PORT from an ephemeral port (a flight controller that listens).
``serial:DEVICE:BAUD`` a UART, e.g. ``serial:/dev/ttyTHS1:921600`` on a Jetson (needs pyserial).

:func:`parse_fc_address` checks the syntax, :func:`open_transport` opens the link; both raise ValueError with what
was wrong before a byte is sent.
"""

from __future__ import annotations

import os
import select
import socket
from dataclasses import dataclass
from typing import Optional, Tuple

__all__ = ["FcAddress", "SerialTransport", "UdpTransport", "open_transport", "parse_fc_address"]

_FORMS = "udp:HOST:PORT, udpout:HOST:PORT or serial:DEVICE:BAUD (e.g. udp:127.0.0.1:14540, serial:/dev/ttyTHS1:921600)"
UDP_MAX_DATAGRAM = 65535


@dataclass(frozen=True)
class FcAddress:
    """A parsed flight-controller address."""

    kind: str
    """"udp" (listen), "udpout" (send to) or "serial"."""
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    def __str__(self) -> str:
        return f"serial:{self.device}:{self.baud}" if self.kind == "serial" else f"{self.kind}:{self.host}:{self.port}"


def _integer(text: str, what: str, address: str, lo: int, hi: int) -> int:
    if not text.isdigit() or not lo <= int(text) <= hi:
        raise ValueError(f"fc address {address!r}: {what} must be an integer in [{lo}, {hi}], got {text!r}")
    return int(text)


def parse_fc_address(address: str) -> FcAddress:
    """The FcAddress of ``udp:HOST:PORT``, ``udpout:HOST:PORT`` or ``serial:DEVICE:BAUD``; ValueError otherwise."""
    if not isinstance(address, str):
        raise TypeError(f"fc address must be a str, got {type(address).__name__}")
    kind, sep, rest = address.partition(":")
    if kind in ("udp", "udpout") and sep:
        host, sep2, port = rest.rpartition(":")
        if not sep2 or not host or any(c.isspace() for c in host):
            raise ValueError(f"fc address {address!r} must be {kind}:HOST:PORT, e.g. {kind}:127.0.0.1:14540")
        lo = 0 if kind == "udp" else 1  # listening on port 0 takes an ephemeral port; sending to port 0 is invalid
        return FcAddress(kind, host=host, port=_integer(port, "PORT", address, lo, 65535))
    if kind == "serial" and sep:
        device, sep2, baud = rest.rpartition(":")
        if not sep2 or not device:
            raise ValueError(f"fc address {address!r} must be serial:DEVICE:BAUD, e.g. serial:/dev/ttyTHS1:921600")
        return FcAddress(kind, device=device, baud=_integer(baud, "BAUD", address, 1200, 12_000_000))
    raise ValueError(f"fc address {address!r} must be {_FORMS}")


class UdpTransport:
    """A UDP socket: listening or sending to a fixed destination. Listening, it replies to the last sender until
    :meth:`pin_peer` fixes the reply address to the sender of the datagram just read (the link pins it on the
    flight controller's heartbeat, so that a second MAVLink source on the same port, a ground station, does not
    take the replies); a later pin follows the flight controller to a new address."""

    def __init__(self, address: FcAddress) -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._peer: Optional[Tuple[str, int]] = None
        try:
            if address.kind == "udp":
                self._sock.bind((address.host, address.port))
            else:
                self._peer = (socket.gethostbyname(address.host), address.port)
                self._sock.bind(("0.0.0.0", 0))
        except OSError as exc:
            self._sock.close()
            raise ValueError(f"fc address {address}: cannot open the UDP socket ({exc})") from exc
        self._listen = address.kind == "udp"
        self._last_sender: Optional[Tuple[str, int]] = None
        self._pinned = False

    @property
    def local_address(self) -> Tuple[str, int]:
        return self._sock.getsockname()

    @property
    def peer(self) -> Optional[Tuple[str, int]]:
        return self._peer

    @property
    def pinned(self) -> bool:
        """Whether a listening socket's reply address is fixed (:meth:`pin_peer`)."""
        return self._pinned

    def pin_peer(self) -> None:
        """A listening socket replies only to the sender of the last datagram read from now on (nothing to do for a
        sending one, or before any datagram)."""
        if self._listen and self._last_sender is not None:
            self._peer = self._last_sender
            self._pinned = True

    def write(self, buf: bytes) -> bool:
        """Send one datagram; False (nothing sent) while a listening link has not heard its peer yet."""
        if self._peer is None:
            return False
        try:
            self._sock.sendto(buf, self._peer)
        except OSError:  # e.g. ECONNREFUSED from an earlier datagram: the link decides what a silent peer means
            return False
        return True

    def read(self, timeout_s: float) -> bytes:
        """One datagram, or b"" after timeout_s."""
        ready, _, _ = select.select([self._sock], [], [], timeout_s)
        if not ready:
            return b""
        try:
            data, addr = self._sock.recvfrom(UDP_MAX_DATAGRAM)
        except OSError:
            return b""
        self._last_sender = addr
        if self._listen and not self._pinned:
            self._peer = addr
        return data

    def close(self) -> None:
        self._sock.close()


class SerialTransport:
    """A UART through pyserial."""

    def __init__(self, address: FcAddress) -> None:
        if not os.path.exists(address.device):
            raise ValueError(f"fc address {address}: serial device {address.device!r} does not exist")
        try:
            import serial  # pyserial
        except ImportError as exc:
            raise ImportError("serial links need pyserial: pip install 'nova-autonomy[flight]'") from exc
        try:
            self._port = serial.Serial(address.device, address.baud, timeout=0)
        except (serial.SerialException, OSError) as exc:
            raise ValueError(f"fc address {address}: cannot open the serial device ({exc})") from exc

    @property
    def local_address(self) -> Tuple[str, int]:
        return (self._port.port, 0)

    def write(self, buf: bytes) -> bool:
        self._port.write(buf)
        return True

    def read(self, timeout_s: float) -> bytes:
        ready, _, _ = select.select([self._port.fileno()], [], [], timeout_s)
        return self._port.read(max(1, self._port.in_waiting)) if ready else b""

    def close(self) -> None:
        self._port.close()


def open_transport(address):
    """The open link of an address (str or FcAddress)."""
    a = parse_fc_address(address) if isinstance(address, str) else address
    return SerialTransport(a) if a.kind == "serial" else UdpTransport(a)
