"""The ``--view [HOST:]PORT`` option's value: where the live view's web server listens."""

from __future__ import annotations

#: The host a view binds to unless told otherwise: this machine only.
DEFAULT_HOST = "127.0.0.1"


def parse_address(text: str, option: str = "--view") -> tuple[str, int]:
    """``"8080"`` -> ``("127.0.0.1", 8080)``; ``"0.0.0.0:8080"`` -> every interface; port 0
    picks a free one. ``ValueError`` naming the option and the value for anything else."""
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"{option}: expected [HOST:]PORT (got {text!r})")
    host, sep, port = text.strip().rpartition(":")
    if sep and not host:
        raise ValueError(f"{option}: empty host before ':' (got {text!r})")
    host = host.strip("[]") if sep else DEFAULT_HOST
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"{option}: the port must be an integer 0 to 65535 (got {text!r})")
    if any(c.isspace() for c in host):
        raise ValueError(f"{option}: the host must not contain spaces (got {text!r})")
    return host, int(port)
