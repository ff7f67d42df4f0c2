"""Hosts on one machine: network namespaces joined by veth pairs to a bridge, for multi-host tests.

Each host is a namespace with its own loopback, one address on a private test subnet and its own host
name (processes start in a UTS namespace of their own), so a part that reaches for 127.0.0.1 or its
neighbour's name finds nothing. The root namespace holds the bridge and an address on it, so the test
itself reaches every host by its address, as a client elsewhere on the network would.
"""

from __future__ import annotations

import ipaddress
import os
import shutil
import signal
import subprocess
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path


def run(*argv: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(argv, capture_output=True, text=True, timeout=30, check=check)


def why_not_available() -> str | None:
    """Why namespaces cannot be built here (None when they can): not root, or no ``ip netns``."""
    if os.geteuid() != 0:
        return "building network namespaces needs root"
    if not shutil.which("ip") or not shutil.which("unshare"):
        return "iproute2's ip (and util-linux's unshare) are not installed"
    probe = f"gl-probe-{uuid.uuid4().hex[:6]}"
    if run("ip", "netns", "add", probe, check=False).returncode != 0:
        return "`ip netns add` is refused here"
    run("ip", "netns", "del", probe, check=False)
    return None


def subnet_in_use(network: ipaddress.IPv4Network) -> bool:
    """Whether an address or route of the root namespace already falls in ``network``."""
    listed = run("ip", "-4", "-o", "addr", "show").stdout + run("ip", "-4", "route", "show").stdout
    for word in listed.split():
        try:
            if ipaddress.ip_network(word, strict=False).overlaps(network):
                return True
        except ValueError:
            continue
    return False


@dataclass
class Host:
    name: str       # its host name, as its processes see it (and record in attempts)
    netns: str      # its network namespace
    address: str    # its one address on the test subnet
    link: str       # the root-side end of its veth pair: down, the host is cut off


@dataclass
class Network:
    """A bridge, and hosts on it; :meth:`destroy` removes every namespace, link and process it made."""

    network: ipaddress.IPv4Network
    tag: str = field(default_factory=lambda: uuid.uuid4().hex[:5])
    hosts: dict[str, Host] = field(default_factory=dict)
    procs: list[subprocess.Popen] = field(default_factory=list)
    marker: str | None = None  # a path in the command line of every process to kill at the end (YADE children)

    def __post_init__(self) -> None:
        self.bridge = f"glbr{self.tag}"
        self._addresses = self.network.hosts()
        gateway = next(self._addresses)
        run("ip", "link", "add", self.bridge, "type", "bridge")
        run("ip", "addr", "add", f"{gateway}/{self.network.prefixlen}", "dev", self.bridge)
        run("ip", "link", "set", self.bridge, "up")
        self._forward = self._allow_forwarding()

    def _allow_forwarding(self) -> list[str] | None:
        """Let frames between the bridge's hosts through iptables' FORWARD chain, as Docker lets its own
        bridge's: once dockerd has run, the chain's policy is DROP and bridged frames pass through it
        (br_netfilter), so hosts on a bridge of their own cannot reach each other. The rule made, or
        None when iptables is absent."""
        if shutil.which("iptables") is None:
            return None
        rule = ["FORWARD", "-i", self.bridge, "-o", self.bridge, "-j", "ACCEPT"]
        run("iptables", "-I", *rule)
        return rule

    def add_host(self, name: str) -> Host:
        """A namespace with loopback up and an address on the bridge."""
        index = len(self.hosts)
        netns, outer, inner = f"gl-{self.tag}-{name}", f"glv{self.tag}{index}", f"glp{self.tag}{index}"
        address = str(next(self._addresses))
        run("ip", "netns", "add", netns)
        host = Host(name=name, netns=netns, address=address, link=outer)
        self.hosts[name] = host
        run("ip", "link", "add", outer, "type", "veth", "peer", "name", inner, "netns", netns)
        run("ip", "link", "set", outer, "master", self.bridge, "up")
        inside = ("ip", "netns", "exec", netns, "ip")
        run(*inside, "link", "set", "lo", "up")
        run(*inside, "link", "set", inner, "name", "eth0")
        run(*inside, "addr", "add", f"{address}/{self.network.prefixlen}", "dev", "eth0")
        run(*inside, "link", "set", "eth0", "up")
        return host

    def spawn(self, host: Host, argv: list[str], *, env: dict[str, str], log: Path, cwd: Path | None = None,
              user: str | None = None) -> subprocess.Popen:
        """Start ``argv`` on ``host``: in its network namespace, under its host name, in a session of its
        own (stopped as a group), as ``user`` when given."""
        as_user = ["runuser", "-u", user, "--"] if user else []
        script = 'hostname "$0" && exec "$@"'
        command = ["ip", "netns", "exec", host.netns, "unshare", "--uts", "--", "sh", "-c", script, host.name,
                   *as_user, *argv]
        with open(log, "ab") as out:
            proc = subprocess.Popen(command, cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, start_new_session=True)
        self.procs.append(proc)
        return proc

    def exec(self, host: Host, *argv: str, check: bool = True) -> subprocess.CompletedProcess:
        """A short command on ``host``'s network (``ss``, ``ip``), its output captured."""
        return run("ip", "netns", "exec", host.netns, *argv, check=check)

    def stop(self, proc: subprocess.Popen, sig: int = signal.SIGTERM, timeout: float = 15) -> None:
        try:
            os.killpg(proc.pid, sig)
            proc.wait(timeout=timeout)
        except ProcessLookupError:
            pass
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)

    def destroy(self) -> None:
        """Stop every process started here (and anything else left in the namespaces), then remove
        the namespaces (their veth pairs go with them) and the bridge. Never raises."""
        for proc in reversed(self.procs):
            try:
                self.stop(proc, timeout=10)
            except Exception:  # noqa: BLE001 - tearing down: the namespace's pids are killed below
                pass
        if self.marker:  # YADE children run in a session and a network namespace of their own
            for proc in Path("/proc").iterdir():
                try:
                    if proc.name.isdigit() and self.marker.encode() in (proc / "cmdline").read_bytes():
                        os.kill(int(proc.name), signal.SIGKILL)
                except (OSError, ProcessLookupError):
                    continue
        for host in self.hosts.values():
            for _ in range(20):  # a YADE child in a namespace of its own, a process that left its group
                pids = [int(p) for p in run("ip", "netns", "pids", host.netns, check=False).stdout.split()]
                if not pids:
                    break
                for pid in pids:
                    try:
                        os.kill(pid, signal.SIGKILL)
                    except ProcessLookupError:
                        pass
                time.sleep(0.1)
            run("ip", "netns", "del", host.netns, check=False)
            run("ip", "link", "del", host.link, check=False)  # gone with its namespace's end, unless not moved
        if self._forward:
            run("iptables", "-D", *self._forward, check=False)
        run("ip", "link", "del", self.bridge, check=False)
