"""The config models of the launchers (the ``launcher`` section): ``local`` and ``dask``.

Here, in the config layer, not beside the launchers (pogo_cli.experiments.launchers): the
experiments sit above the config, and ``PogoConfig`` composes this section. Nothing here imports
distributed: validating a local run's config must not pay for it.
"""

from __future__ import annotations

import importlib.util
import ipaddress
import re
from typing import Annotated, Literal, Optional, Union

from pydantic import Field, model_validator

from pogo_cli.settings import Real, Section, keyed


class LocalLauncher(Section):
    """Seeds on ``n_jobs`` loky worker processes of this machine."""

    name: Literal["local"]


#: A Dask scheduler address pogo can reach: tcp://HOST:PORT, HOST a name, an IPv4
#: address or a bracketed IPv6 address ([::1]); ucx:// too where distributed-ucxx is installed.
DASK_ADDRESS = r"^(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://(?P<rest>\S+)$"
_HOSTNAME = (r"(?=.{1,253}$)[A-Za-z0-9_](?:[A-Za-z0-9_-]{0,61}[A-Za-z0-9_])?"
             r"(?:\.[A-Za-z0-9_](?:[A-Za-z0-9_-]{0,61}[A-Za-z0-9_])?)*\.?")


def dask_address_problem(address: str) -> str | None:
    """Why a Dask scheduler address cannot work from pogo (None: it can).

    Written here rather than distributed's ``parse_address`` / ``parse_host_port``: those
    need ``import distributed`` (0.7 to 0.9 s, the whole package), and they accept what no
    client can reach (a port past 65535, ``999.1.1.1``, a host with a space, ``[zz]``, tls://
    without certificates) and raise Python's words for the rest (``invalid literal for int()``).
    A bad address is refused here, at validation, with the reason and the fix.
    """
    match = re.fullmatch(DASK_ADDRESS, address)
    if match is None:
        return f"expected tcp://HOST:PORT, got {address!r}"
    scheme, rest = match.group("scheme").lower(), match.group("rest")
    use = "use tcp://HOST:PORT"
    if scheme == "tls":
        return f"tls:// needs TLS certificates, which pogo does not configure; {use}"
    if scheme == "inproc":
        return f"inproc:// reaches only a scheduler inside this process; {use}"
    if scheme == "ucx" and importlib.util.find_spec("distributed_ucxx") is None:
        return f"ucx:// needs UCX (the distributed-ucxx package), which is not installed; {use}"
    if scheme not in ("tcp", "ucx"):
        return f"unknown protocol {scheme}://; {use}"
    if rest.startswith("["):
        host, bracket, port_part = rest[1:].partition("]")
        try:
            ipaddress.IPv6Address(host)
        except ValueError:
            return f"not an IPv6 address in brackets: [{host}{bracket}"
        if port_part and not port_part.startswith(":"):
            return f"expected {scheme}://[IPV6]:PORT, got {address!r}"
        has_port, port = bool(port_part), port_part[1:]
    else:
        if rest.count(":") > 1:
            return f"an IPv6 address goes in brackets, e.g. {scheme}://[::1]:8786"
        host, colon, port = rest.partition(":")
        has_port = bool(colon)
        if re.fullmatch(r"[0-9.]+", host):
            try:
                ipaddress.IPv4Address(host)
            except ValueError:
                return f"{host!r} is not an IPv4 address"
        elif not re.fullmatch(_HOSTNAME, host):
            return f"{host!r} is not a host name or IP address"
    if not has_port:
        return f"no port in {address!r}; give {scheme}://HOST:PORT (a Dask scheduler listens on 8786 by default)"
    if not re.fullmatch(r"[0-9]{1,5}", port) or not 1 <= int(port) <= 65535:
        return f"the port must be 1-65535, got {port!r}"
    return None


class DaskLauncher(Section):
    """Seeds as futures on an existing Dask distributed cluster (``n_jobs`` is not used)."""

    name: Literal["dask"]
    address: Optional[Annotated[str, Field(max_length=500)]]
    connect_timeout_s: Real = Field(gt=0.0, le=3600.0)

    @model_validator(mode="after")
    def _address_given(self) -> "DaskLauncher":
        if self.address is None:
            raise keyed("address", "required with launcher=dask, e.g. launcher.address=tcp://HOST:8786")
        problem = dask_address_problem(self.address)
        if problem is not None:
            raise keyed("address", problem)
        return self


#: The ``launcher`` section: how a run's seeds are trained (pogo_cli.experiments.launchers).
LauncherConfig = Annotated[Union[LocalLauncher, DaskLauncher], Field(discriminator="name")]
