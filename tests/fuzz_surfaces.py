"""Generated cases for the fuzz suite's newer surfaces (tests/test_fuzz.py, issue 34): numbers
outside the one grammar or a stated range (command-line options, disturbance specs, realism
settings, CSV cells), Dask addresses (other schemes, malformed ports, servers that are not
Dask), and requests to playback's server (foreign ``Host:`` and ``Origin``, websocket
messages that are not JSON, disconnects).

Every number drawn is bad: outside the grammar (underscores, hex, other scripts' digits,
inner blanks) or outside the option's stated range, so each case must end in exit code 2 and
one line.
"""

from __future__ import annotations

import os
import socket
import threading
import time

from hypothesis import strategies as st

#: digits of other scripts: Arabic-Indic, extended Arabic-Indic, Devanagari, full-width,
#: Bengali, superscript
FOREIGN_DIGITS = ["٠١٢٣٤٥٦٧٨٩", "۰۱۲۳۴۵۶۷۸۹", "०१२३४५६७८९", "０１２３４５６７８９",
                  "০১২৩৪৫৬৭৮৯", "⁰¹²³⁴⁵⁶⁷⁸⁹"]


@st.composite
def off_grammar(draw, valid: str) -> str:
    """``valid`` (an ASCII decimal) made into text outside the grammar."""
    how = draw(st.sampled_from(["underscore", "foreign", "foreign", "hex", "blank", "junk",
                                "sign", "exponent"]))
    digits = [i for i, c in enumerate(valid) if c.isdigit()] or [0]
    i = draw(st.sampled_from(digits))
    if how == "underscore":
        return valid[:i + 1] + "_" + (valid[i + 1:] or "0")
    if how == "foreign":  # the digit at i, and maybe others, in another script
        script = draw(st.sampled_from(FOREIGN_DIGITS))
        others = draw(st.booleans())
        return "".join(script[int(c)] if c.isdigit() and (k == i or others) else c
                       for k, c in enumerate(valid))
    if how == "hex":
        return draw(st.sampled_from(["0x10", "0X1p3", "0b101", "0o7"]))
    if how == "blank":
        return (valid[:i + 1] + draw(st.sampled_from([" ", "\u00a0", "\u2009"]))
                + (valid[i + 1:] or "0"))
    if how == "junk":
        return valid + draw(st.sampled_from(["x", "e", "..", "%", "s", "\x00"]))
    if how == "sign":
        return draw(st.sampled_from(["+-", "--", "++"])) + valid.lstrip("+-")
    return valid + draw(st.sampled_from(["e", "e+", "E-", "e1.5"]))


@st.composite
def off_range(draw, lo: float, hi: float, integer: bool) -> str:
    """A number in the grammar but outside ``[lo, hi]`` (or not finite)."""
    how = draw(st.sampled_from(["above", "huge", "below", "nonfinite"]))
    if how == "nonfinite" and not integer:
        return draw(st.sampled_from(["nan", "inf", "-inf", "1e400", "-1e999", "NaN"]))
    if how == "huge" or how == "nonfinite":
        exp = draw(st.integers(30, 400))
        return "1" + "0" * exp if integer else f"1e{exp}"
    if how == "above":
        k = draw(st.integers(1, 10**6))
        return str(int(hi) + k) if integer else repr(hi * (1 + k / 1e3) + 1e-3)
    k = draw(st.integers(1, 10**6))
    return str(int(lo) - k) if integer else repr(lo - k / 1e3 - (0 if lo > 0 else 1e-3))


#: command, flag, lower and upper end, integer, a valid value, the base arguments
NUMERIC_OPTIONS = [
    ("simulate", "--mass-scale", 1e-9, 10.0, False, "0.9"),
    ("simulate", "--dt", 1e-6, 1.0, False, "0.001"),
    ("simulate", "--duration", 1e-12, 1e6, False, "5"),
    ("simulate", "--seed", 0, 2**32 - 1, True, "7"),
    ("simulate", "--bound-samples", 1, 10**7, True, "64"),
    ("simulate", "--substeps", 1, 10_000, True, "4"),
    ("simulate", "--settle-by", 1e-12, 1e6, False, "3.5"),
    ("bounds", "--disturbance-bound", 0.0, 1e9, False, "2.5"),
    ("bounds", "--margin", 0.0, 10.0, False, "0.05"),
    ("bounds", "--holdout", 0, 10**7, True, "16"),
    ("design", "--T", 1e-12, 1e6, False, "5"),
    ("design", "--max-initial-error", 1e-12, 100.0, False, "0.5"),
    ("design", "--verify-samples", 1, 10**5, True, "20"),
    ("design", "--margin-hold", 1e-12, 2.0 - 1e-9, False, "0.5"),
    ("design", "--chattering", 1e-12, 1e9, False, "1e4"),
    ("campaign", "--initial-conditions", 1, 10**6, True, "2"),
    ("campaign", "--hold", 0.0, 1e6, False, "2"),
    ("campaign", "--chunk", 1, 10**6, True, "100"),
    ("play", "--fps", 1e-12, 240.0, False, "30"),
    ("play", "--seconds", 1e-12, 1e6, False, "1"),
]
BASE = {
    "simulate": ["simulate", "su2020_2dof", "--duration", "0.01", "--no-plot"],
    "bounds": ["bounds", "su2020_2dof", "--bound-samples", "64", "--holdout", "0"],
    "design": ["design", "su2020_2dof", "--T", "5", "--bound-samples", "64", "--out",
               "@design.json"],
    "campaign": ["campaign", "su2020_2dof", "--initial-conditions", "2", "--duration", "0.05",
                 "--error-scales", "1", "--laws", "fixed-tsmc", "--saturation", "off",
                 "--workers", "1", "--no-progress"],
    "play": ["play", "@res"],
}


def _with(base: list[str], flag: str, value: str) -> list[str]:
    argv = list(base)
    if flag in argv:  # argparse keeps the last value: drop the good one
        i = argv.index(flag)
        del argv[i:i + 2]
    return [*argv, f"{flag}={value}" if value.startswith("-") else flag, *(
        [] if value.startswith("-") else [value])]


@st.composite
def numeric_option_argv(draw) -> list[str]:
    """A command line with one numeric option outside the grammar or its stated range."""
    cmd, flag, lo, hi, integer, valid = draw(st.sampled_from(NUMERIC_OPTIONS))
    value = draw(st.one_of(off_grammar(valid), off_range(lo, hi, integer)))
    argv = _with(BASE[cmd], flag, value)
    if cmd in ("simulate", "campaign"):
        argv += ["--out", "@out"]
    if cmd == "bounds":
        argv += ["--json", "@b.json"]
    return argv


@st.composite
def disturbance_argv(draw) -> list[str]:
    """``--disturbance constant:V`` or ``sine:A,W`` with one bad number."""
    valid = draw(st.sampled_from(["1", "0.5", "2.5e-1", "10"]))
    bad = draw(st.one_of(off_grammar(valid), st.sampled_from(
        ["nan", "inf", "-inf", "1e400", "1e10", "-2e9", "1e300"])))
    form = draw(st.sampled_from(["constant:{}", "constant:{},1", "constant:1,{}", "sine:{},3",
                                 "sine:1,{}", "sine:{};1,3;3"]))
    return [*BASE["simulate"], "--disturbance", form.format(bad), "--out", "@out"]


#: realism parameters and a valid value of each
REALISM = {"delay": "1", "encoder_counts": "4096", "jitter": "0.1", "viscous": "0.1",
           "coulomb": "0.2", "dac_bits": "12", "actuator_lag": "0.001", "torque_noise": "0.01",
           "position_noise": "1e-5"}


@st.composite
def realism_argv(draw) -> list[str]:
    """``--realism-set NAME=VALUE`` with a value outside the grammar (or a bad number)."""
    name = draw(st.sampled_from(sorted(REALISM)))
    value = draw(st.one_of(off_grammar(REALISM[name]),
                           st.sampled_from(["nan", "inf", "-1", "1e400"])))
    if value == "-1" and name in ("jitter",):
        value = "nan"
    return [*BASE["simulate"], "--realism-set", f"{name}={value}", "--out", "@out"]


@st.composite
def csv_case(draw) -> tuple[list[str], str]:
    """A reference CSV with one cell outside the grammar; the argv reads it as ``@@F``."""
    rows = [["0", "0", "0"], ["0.5", "0.05", "0.02"], ["1", "0.1", "0.05"], ["2", "0.2", "0.1"]]
    r = draw(st.integers(0, len(rows) - 1))
    c = draw(st.integers(0, 2))
    rows[r][c] = draw(off_grammar(rows[r][c] if rows[r][c] != "0" else "0.0"))
    text = "t,joint1,joint2\n" + "".join(",".join(row) + "\n" for row in rows)
    return [*BASE["simulate"], "--reference", "@@F", "--out", "@out"], text


# ----------------------------------------------------------------------------- Dask addresses
class FakeServers:
    """TCP servers on 127.0.0.1 that are not Dask schedulers: each kind answers a connection
    its own way (``silent`` and ``drip`` make the handshake's timeout do the work)."""

    KINDS = ("closed", "http", "garbage", "huge-length", "zero-length", "close", "silent",
             "drip")

    def __init__(self) -> None:
        self.ports: dict[str, int] = {}
        self.socks: list[socket.socket] = []
        self.alive = True
        for kind in self.KINDS:
            s = socket.socket()
            s.bind(("127.0.0.1", 0))
            self.ports[kind] = s.getsockname()[1]
            if kind == "closed":
                s.close()  # nothing listens there
                continue
            s.listen(16)
            s.settimeout(0.2)
            self.socks.append(s)
            threading.Thread(target=self._serve, args=(s, kind), daemon=True).start()

    def _serve(self, s: socket.socket, kind: str) -> None:
        while self.alive:
            try:
                c, _ = s.accept()
            except OSError:
                continue
            threading.Thread(target=self._answer, args=(c, kind), daemon=True).start()

    def _answer(self, c: socket.socket, kind: str) -> None:
        try:
            if kind == "http":
                c.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
            elif kind == "garbage":
                c.sendall(os.urandom(64))
            elif kind == "huge-length":
                c.sendall((2**40).to_bytes(8, "little"))
            elif kind == "zero-length":
                c.sendall(bytes(8))
            elif kind == "drip":
                for _ in range(40):
                    c.sendall(b"\x01")
                    time.sleep(0.25)
            elif kind == "silent":
                time.sleep(8)
        except OSError:
            pass
        finally:
            c.close()

    def close(self) -> None:
        self.alive = False
        for s in self.socks:
            s.close()


@st.composite
def dask_address(draw, ports: dict[str, int]) -> str:
    """A scheduler address that must be refused in one line."""
    how = draw(st.sampled_from(["scheme"] * 4 + ["malformed"] * 3 + ["server"] * 3))
    if how == "scheme":
        scheme = draw(st.sampled_from(["tls", "ws", "wss", "inproc", "ucx", "http", "https",
                                       "udp", "TLS", "tcp+tls", "file", ""]))
        return f"{scheme}://127.0.0.1:{draw(st.integers(1, 65535))}"
    if how == "malformed":
        return draw(st.sampled_from([
            "tcp://", "tcp://127.0.0.1", "tcp://127.0.0.1:", "tcp://127.0.0.1:0",
            "tcp://127.0.0.1:65536", "tcp://127.0.0.1:-1", "tcp://127.0.0.1:8_786",
            "tcp://127.0.0.1:٨٧٨٦", "tcp://127.0.0.1:" + "9" * 40, "tcp://:8786", "nonsense",
            "tcp://127.0.0.1:87 86", "tcp://[::1", "127.0.0.1", ":::", "tcp://host name:1",
            "tcp://\x00:1", "tcp://127.0.0.1:0x1f"]))
    kind = draw(st.sampled_from([k for k in FakeServers.KINDS
                                 if k not in ("silent", "drip")] * 6 + ["silent", "drip"]))
    return f"tcp://127.0.0.1:{ports[kind]}"


def dask_argv(address: str) -> list[str]:
    return [*BASE["campaign"], "--scheduler", address, "--out", "@out"]


# ----------------------------------------------------------------------------- playback server
@st.composite
def playback_request(draw, port: int) -> dict:
    """A request to playback's server: its ``Host:``, ``Origin``, path, whether it asks for a
    websocket, and what it then sends."""
    own = [f"127.0.0.1:{port}", f"localhost:{port}", f"LOCALHOST:{port}"]
    foreign = ["evil.example.com:7000", f"evil.example.com:{port}", f"127.0.0.1:{port + 1}",
               "127.0.0.1", "localhost", "", "[::1]:7000", f"0.0.0.0:{port}",
               f"127.0.0.1:{port}.evil.com", "x" * 300, "évil:1", f"127.0.0.2:{port}"]
    host = draw(st.sampled_from(own * 3 + foreign))
    origin = draw(st.sampled_from([None, None, "own", "own", "null", "http://evil.example.com:7000",
                                   f"https://127.0.0.1:{port}", f"http://127.0.0.1:{port + 1}",
                                   "file://", "http://" + host if host else "http://",
                                   "garbage"]))
    if origin == "own":
        origin = f"http://{host}" if host in own else f"http://127.0.0.1:{port}"
    ws = draw(st.booleans())
    path = "/" if ws else draw(st.sampled_from(["/static/", "/static/index.html", "/", "/x",
                                                "/static/../../etc/passwd", "/static/%2e%2e/x",
                                                "/static/" + "a" * 500]))
    then = draw(st.sampled_from(["close", "abrupt", "text", "json", "binary", "huge", "ping",
                                 "garbage", "wait"])) if ws else None
    return {"host": host, "origin": origin, "ws": ws, "path": path, "then": then,
            "own": host.lower() in {h.lower() for h in own}, "port": port}


def expected_status(req: dict) -> set[int]:
    """The statuses a request may get: 403 for a foreign host or origin, 101 for a websocket
    of the server's own origin, and for a page 200 or a refusal of the path."""
    if not req["own"]:
        return {403, 400}  # 400: a Host tornado itself cannot parse
    if req["ws"]:
        o = req["origin"]
        own_origin = o is None or o.lower() in {f"http://127.0.0.1:{req['port']}",
                                                f"http://localhost:{req['port']}"}
        return {101} if own_origin else {403}
    if req["path"] in ("/static/", "/static/index.html"):
        return {200}
    return {400, 403, 404}


def ws_frame(payload: bytes, opcode: int) -> bytes:
    """One masked client frame."""
    mask = os.urandom(4)
    n = len(payload)
    head = bytes([0x80 | opcode])
    if n < 126:
        head += bytes([0x80 | n])
    elif n < 2**16:
        head += bytes([0x80 | 126]) + n.to_bytes(2, "big")
    else:
        head += bytes([0x80 | 127]) + n.to_bytes(8, "big")
    return head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))


def send_request(req: dict, timeout: float = 10.0) -> int:
    """Send ``req`` to the server; its status (-1: no HTTP answer). Raises on a hang."""
    lines = [f"GET {req['path']} HTTP/1.1", f"Host: {req['host']}"]
    if req["ws"]:
        lines += ["Upgrade: websocket", "Connection: Upgrade",
                  "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==", "Sec-WebSocket-Version: 13"]
    else:
        lines.append("Connection: close")
    if req["origin"] is not None:
        lines.append(f"Origin: {req['origin']}")
    s = socket.create_connection(("127.0.0.1", req["port"]), timeout=timeout)
    try:
        s.sendall(("\r\n".join(lines) + "\r\n\r\n").encode("utf-8", "surrogateescape"))
        head = s.recv(4096)
        code = int(head.split(b" ", 2)[1]) if head.startswith(b"HTTP/1.1 ") else -1
        if code == 101:
            then = req["then"]
            if then == "abrupt":
                pass
            elif then == "close":
                s.sendall(ws_frame(b"\x03\xe8", 8))
            elif then == "wait":
                time.sleep(0.3)
            else:
                payload, opcode = {"text": (b"{not json", 1), "json": (b'{"data": 1}', 1),
                                   "binary": (b"\xff\x00\xfe", 2),
                                   "huge": (b"x" * 70_000, 1), "ping": (b"p", 9),
                                   "garbage": (os.urandom(16), 1)}[then]
                s.sendall(ws_frame(payload, opcode))
                time.sleep(0.05)
        return code
    finally:
        s.close()
