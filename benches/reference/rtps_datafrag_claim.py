"""What one forged RTPS DATA_FRAG does to the node's memory (issue 12's open item).

RustDDS 0.15.1 sizes a sample's reassembly buffer from the sample size the first
DATA_FRAG claims and fills it with zeros (src/rtps/fragment_assembler.rs,
AssemblyBuffer::new), before any of our code sees the sample. The SPDP built-in
reader takes DATA_FRAG from any sender, so one UDP datagram to the node's discovery
port commits the claimed size (up to 4 GiB; up to 128 pending samples per writer).

Run inside a private network namespace, after `cargo build --release`:

    unshare -rn sh -c 'ip link set lo up; python3 benches/reference/rtps_datafrag_claim.py'

It starts `mmcgan node` on domain 17, prints its resident memory, sends datagrams
that claim CLAIM_MIB each (default 512 MiB, two samples), prints the memory again and
stops the node. Only 127.0.0.1 is addressed.
"""

import os
import signal
import socket
import struct
import subprocess
import sys
import time

DOMAIN = 17
CLAIM_MIB = int(os.environ.get("CLAIM_MIB", "512"))
SAMPLES = int(os.environ.get("SAMPLES", "2"))
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def rss_mib(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def datafrag(sn, claim):
    """An RTPS 2.4 message: header, then one DATA_FRAG (little endian) from an
    unknown participant's writer to the SPDP built-in participant reader."""
    header = b"RTPS" + bytes([2, 4]) + b"\x01\x0f" + os.urandom(12)
    frag_size = 1024
    body = struct.pack(
        "<HH4s4siIIHHI",
        0,  # extra flags
        28,  # octets to inline QoS: the fixed fields below
        bytes([0x00, 0x01, 0x00, 0xC7]),  # reader: SPDP built-in participant reader
        bytes([0x00, 0x01, 0x00, 0xC2]),  # writer: SPDP built-in participant writer
        0,
        sn,  # writer sequence number (high, low)
        1,  # fragment starting number
        1,  # fragments in this submessage
        frag_size,
        claim,  # sample size: the claim
    ) + bytes(frag_size)
    sub = struct.pack("<BBH", 0x16, 0x01, len(body)) + body
    return header + sub


def main():
    exe = os.path.join(ROOT, "target/release/mmcgan")
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN))
    node = subprocess.Popen(
        [exe, "node", "--ros-args", "--log-level", "error"],
        cwd=ROOT,
        env=env,
        stderr=subprocess.DEVNULL,
    )
    try:
        time.sleep(4)
        before = rss_mib(node.pid)
        print(f"node RSS before: {before:.1f} MiB")
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # Discovery unicast ports of participants 0-3 on this domain (RTPS 9.6.1.1).
        ports = [7400 + 250 * DOMAIN + 10 + 2 * p for p in range(4)]
        for sn in range(1, SAMPLES + 1):
            msg = datafrag(sn, CLAIM_MIB << 20)
            for port in ports:
                s.sendto(msg, ("127.0.0.1", port))
            time.sleep(2)
            print(
                f"after {sn} datagram(s) of {len(msg)} bytes claiming {CLAIM_MIB} MiB each: "
                f"{rss_mib(node.pid):.1f} MiB"
            )
        alive = node.poll() is None
        print(f"node alive: {alive}")
    finally:
        node.send_signal(signal.SIGINT)
        try:
            node.wait(timeout=10)
        except subprocess.TimeoutExpired:
            node.kill()
    return 0


if __name__ == "__main__":
    sys.exit(main())
