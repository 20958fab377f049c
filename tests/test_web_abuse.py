"""The live page under abuse: the trailer's Wi-Fi is an open room. The page's real
process (``python -m daq.web.server``, as the daemon runs it) against raw sockets and a
real HTTP client: what a stranger can send, and what it costs the crew's phone."""

from __future__ import annotations

import logging
import socket
import time

import httpx
import pytest

from daq.web.connections import HEADER_TIMEOUT_S
from daq.web.server import RateLimit
from tests.web_helpers import FakeDaemon, PageProcess, setup_for

TOKEN = "tok-of-the-trailer-42"
BEARER = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture
def fake():
    f = FakeDaemon()
    yield f
    f.close()


def closed_by_server(s: socket.socket) -> bool:
    """Whether the server has closed ``s`` (EOF or reset waiting)."""
    s.setblocking(False)
    try:
        return s.recv(4096) == b""
    except BlockingIOError:
        return False
    except OSError:
        return True


# -- partial requests -----------------------------------------------------------------


@pytest.mark.timeout(120)
@pytest.mark.parametrize("nofile", [1024, 128])
def test_partial_requests_neither_take_the_page_down_nor_flood_its_log(fake, tmp_path, nofile):
    """1,100 connections that send a request line and a Host header and no more, against
    the page at systemd's default 1024 open files (and at 128, where it does run out of
    descriptors for a moment): the crew's requests are answered at once, the server
    idles, the log stays a few lines, and every partial request is closed."""
    page = PageProcess(setup_for(fake, token=TOKEN, address="127.0.0.1"), tmp_path, nofile=nofile)
    held = []
    try:
        for _ in range(1100):
            s = socket.create_connection(("127.0.0.1", page.port), timeout=10)
            s.sendall(b"GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\n")
            held.append(s)
        cpu0, t0 = page.cpu_s(), time.monotonic()
        for _ in range(5):
            r = httpx.get(f"{page.url}/api/track", headers=BEARER, timeout=2.0)
            assert r.status_code == 200 and "points" in r.json()
        time.sleep(3.0)
        busy = (page.cpu_s() - cpu0) / (time.monotonic() - t0)
        assert busy < 0.2, f"the server spins at {busy:.0%} of a core"
        # the ones that waited longest went first; the rest at the header deadline
        end = time.monotonic() + HEADER_TIMEOUT_S + 5
        while time.monotonic() < end and not all(map(closed_by_server, held)):
            time.sleep(0.5)
        left = sum(not closed_by_server(s) for s in held)
        assert left == 0, f"{left} partial requests still open"
        assert page.log_path.stat().st_size < 5_000, page.log_path.read_text()[:2000]
        assert httpx.get(f"{page.url}/api/track", headers=BEARER, timeout=2.0).status_code == 200
    finally:
        for s in held:
            s.close()
        page.close()


def test_a_request_that_never_ends_its_headers_is_closed_at_the_deadline(fake, tmp_path):
    """One slow client, a header line every few seconds (slowloris): closed once the
    header deadline passes, though it never went quiet for long."""
    page = PageProcess(setup_for(fake, token=TOKEN), tmp_path)
    try:
        s = socket.create_connection(("127.0.0.1", page.port), timeout=5)
        s.sendall(b"GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\n")
        t0 = time.monotonic()
        while time.monotonic() - t0 < HEADER_TIMEOUT_S + 5:
            time.sleep(2.0)
            try:
                s.sendall(b"X-Slow: 1\r\n")
            except OSError:
                break
            if closed_by_server(s):
                break
            s.setblocking(True)
        took = time.monotonic() - t0
        assert closed_by_server(s) and took < HEADER_TIMEOUT_S + 3, took
        # and after a response, a second request that never ends is closed as well
        with socket.create_connection(("127.0.0.1", page.port), timeout=5) as k:
            k.sendall(
                f"GET /api/track HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: "
                f"Bearer {TOKEN}\r\n\r\n".encode()
            )
            assert k.recv(4096).startswith(b"HTTP/1.1 200")
            k.sendall(b"GET /api/track HTTP/1.1\r\n")
            t1 = time.monotonic()
            k.settimeout(HEADER_TIMEOUT_S + 5)
            rest = b""
            while chunk := k.recv(4096):
                rest += chunk
            assert time.monotonic() - t1 < HEADER_TIMEOUT_S + 3
    finally:
        page.close()


def test_a_refusal_closes_the_connection(fake, tmp_path):
    """Without the token a client gets its 401 and the connection is closed: a stranger
    holds nothing of the server between its tries."""
    page = PageProcess(setup_for(fake, token=TOKEN, address="127.0.0.1"), tmp_path)
    try:
        with socket.create_connection(("127.0.0.1", page.port), timeout=5) as s:
            s.sendall(b"GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
            got = b""
            while chunk := s.recv(4096):  # the server ends it: no keep-alive wait
                got += chunk
            assert got.startswith(b"HTTP/1.1 401") and b"connection: close" in got.lower()
    finally:
        page.close()


def test_a_log_line_repeated_is_logged_a_few_times_a_minute():
    now = [0.0]
    f = RateLimit(burst=3, window_s=60.0, clock=lambda: now[0])
    logger = logging.getLogger("insd.test.ratelimit")
    logger.propagate = False
    got: list[str] = []

    class Keep(logging.Handler):
        def emit(self, record):
            got.append(record.getMessage())

    logger.addHandler(Keep())
    logger.addFilter(f)
    try:
        for _ in range(10_000):
            logger.error("socket.accept() out of system resource\nsocket: <fd=13>")
        logger.warning("Invalid HTTP request received.")
        assert len(got) == 4 and got[-1] == "Invalid HTTP request received."
        now[0] = 61.0
        logger.error("socket.accept() out of system resource\nsocket: <fd=13>")
        assert "and 9997 more like it in the last 60 s" in got[-1]
    finally:
        logger.removeFilter(f)
        logger.handlers.clear()


# -- bodies ---------------------------------------------------------------------------


def read_response(s: socket.socket, timeout: float) -> bytes:
    """What the server sends on ``s`` until it closes it (or ``timeout`` s)."""
    s.settimeout(timeout)
    got = b""
    try:
        while chunk := s.recv(65536):
            got += chunk
    except TimeoutError:
        pass
    except ConnectionResetError:
        pass
    return got


POST = (
    "POST /api/mark HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer "
    + TOKEN
    + "\r\nContent-Type: application/json\r\n"
)


def test_a_body_over_the_limit_is_refused_by_its_header_unread(fake, tmp_path):
    """``Content-Length: 209715200`` and no body: 413 at once, not after 200 MB."""
    page = PageProcess(setup_for(fake, token=TOKEN), tmp_path)
    try:
        with socket.create_connection(("127.0.0.1", page.port), timeout=5) as s:
            s.sendall((POST + "Content-Length: 209715200\r\n\r\n").encode() + b"{" * 1000)
            t0 = time.monotonic()
            got = read_response(s, 5.0)
            assert got.startswith(b"HTTP/1.1 413"), got[:200]
            assert b"at most 4096 bytes" in got and time.monotonic() - t0 < 2.0
        assert fake.stub.pipeline.phase == "align"  # nothing reached the daemon
    finally:
        page.close()


def test_a_chunked_body_is_read_no_further_than_the_limit(fake, tmp_path):
    """200 MB in chunks without a Content-Length: the server stops at the limit, answers
    413 and closes; the sender gets no further than the sockets' buffers, and the
    server's memory does not grow."""
    import threading

    page = PageProcess(setup_for(fake, token=TOKEN), tmp_path)
    try:
        rss0 = page.rss_mb()
        s = socket.create_connection(("127.0.0.1", page.port), timeout=10)
        s.sendall((POST + "Transfer-Encoding: chunked\r\n\r\n").encode())
        sent = [0]
        chunk = b"10000\r\n" + b" " * 0x10000 + b"\r\n"

        def send():
            try:
                while sent[0] < 200 * 2**20:
                    s.sendall(chunk)
                    sent[0] += 0x10000
                s.sendall(b"0\r\n\r\n")
            except OSError:  # the server has closed it
                pass

        t = threading.Thread(target=send, daemon=True)
        t.start()
        got = read_response(s, 10.0)
        t.join(10)
        s.close()
        assert got.startswith(b"HTTP/1.1 413"), got[:200]
        assert sent[0] < 32 * 2**20, f"the server read {sent[0] / 2**20:.0f} MB"
        assert page.rss_mb() < rss0 + 20, (rss0, page.rss_mb())
    finally:
        page.close()


def test_a_body_that_does_not_come_is_given_up(fake, tmp_path):
    """Headers, then nothing of the 100 bytes announced: 408 after the body's deadline."""
    from daq.web.app import BODY_TIMEOUT_S

    page = PageProcess(setup_for(fake, token=TOKEN), tmp_path)
    try:
        with socket.create_connection(("127.0.0.1", page.port), timeout=5) as s:
            s.sendall((POST + "Content-Length: 100\r\n\r\n{").encode())
            t0 = time.monotonic()
            got = read_response(s, BODY_TIMEOUT_S + 5)
            assert got.startswith(b"HTTP/1.1 408"), got[:200]
            assert time.monotonic() - t0 < BODY_TIMEOUT_S + 2
    finally:
        page.close()


# -- what a body holds ----------------------------------------------------------------


@pytest.mark.parametrize(
    "body",
    [
        b"[" * 2000,
        b'{"kind": ' + b"[" * 2000 + b"]" * 2000 + b"}",
        b'{"kind": ' + b"[" * 50 + b'"stop"' + b"]" * 50 + b"}",
    ],
)
def test_json_nested_deep_is_a_400_that_says_so(fake, tmp_path, body):
    """2,000 levels (within the 4096 bytes) made the parser's recursion give out: 500.
    A request is a flat object: deeper than a few levels is refused here, not passed on
    to the daemon."""
    page = PageProcess(setup_for(fake, token=TOKEN), tmp_path)
    try:
        r = httpx.post(
            f"{page.url}/api/mark",
            content=body,
            timeout=5.0,
            headers={**BEARER, "Content-Type": "application/json"},
        )
        assert r.status_code == 400, r.text
        assert "nested deeper than 8 levels" in r.json()["error"]
        ok = httpx.post(f"{page.url}/api/mark", json={"kind": "go"}, headers=BEARER, timeout=5.0)
        assert ok.status_code == 200 and ok.json()["accepted"]  # and the page goes on
        assert b"RecursionError" not in page.log_path.read_bytes()
    finally:
        page.close()


# -- smaller ----------------------------------------------------------------------------


def test_a_page_bound_to_another_loopback_address_answers_to_the_address_it_logs(fake, tmp_path):
    """Bound to 127.0.0.2, the page answered its own logged address with a 421."""
    from daq.web.launcher import page_url

    page = PageProcess(setup_for(fake, address="127.0.0.2"), tmp_path)
    try:
        logged = page_url("127.0.0.2", page.port)
        r = httpx.get(logged + "api/track", timeout=5.0)
        assert r.status_code == 200 and "points" in r.json()
        assert (
            httpx.get(
                f"http://127.0.0.2:{page.port}/api/track",
                timeout=5.0,
                headers={"Host": f"localhost:{page.port}"},
            ).status_code
            == 200
        )
        wrong = httpx.get(logged + "api/track", timeout=5.0, headers={"Host": "evil.example"})
        assert wrong.status_code == 421 and "127.0.0.2" in wrong.text
    finally:
        page.close()


def test_a_request_with_both_content_length_and_transfer_encoding_is_refused(fake, tmp_path):
    """Content-Length and Transfer-Encoding both (a request that a proxy and the page
    could frame differently, one smuggled inside the other): 400 and closed, and the
    request after it never runs (it did: a new survey was started)."""
    page = PageProcess(setup_for(fake), tmp_path)
    try:
        second = (
            b"POST /api/new-survey HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: "
            b"application/json\r\nContent-Length: 2\r\n\r\n{}"
        )
        first = (
            b"POST /api/mark HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json"
            b"\r\nContent-Length: %d\r\nTransfer-Encoding: chunked\r\n\r\n0\r\n\r\n"
            % (5 + len(second))
        )
        with socket.create_connection(("127.0.0.1", page.port), timeout=5) as s:
            s.sendall(first + second)
            got = read_response(s, 5.0)
        assert got.startswith(b"HTTP/1.1 400") and got.count(b"HTTP/1.1 ") == 1, got
        time.sleep(0.5)
        assert fake.stub.new_survey == 0
        # each alone is still a request
        r = httpx.post(f"{page.url}/api/mark", json={"kind": "go"}, timeout=5.0)
        assert r.status_code == 200 and r.json()["accepted"]
        chunked = httpx.post(
            f"{page.url}/api/mark",
            timeout=5.0,
            content=iter([b'{"kind": ', b'"stop"}']),
            headers={"Content-Type": "application/json"},
        )
        assert chunked.status_code == 200 and chunked.json()["accepted"], chunked.text
    finally:
        page.close()
