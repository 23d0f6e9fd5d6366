"""HTTPS for the web pages (console.web.tls, --tls): the certificate made, kept, made
again, and refused; the headset page and its socket served over TLS on a real socket."""

from __future__ import annotations

import datetime
import json
import ssl
import subprocess
import sys
import time
import urllib.error
import urllib.request

import pytest
from cryptography import x509
from websockets.sync.client import connect

from console.inputs.web_input import BrowserHandSource
from console.robots.paths import REPO_ROOT
from console.web.ports import free_port
from console.web.tls import TlsError, certificate_for, make_self_signed
from tests.test_xr_hands import leap_hand, message


def test_a_certificate_is_made_once_for_the_names_and_kept(tmp_path):
    files, made = certificate_for(tmp_path, ("127.0.0.1", "localhost"))
    assert made and files.cert.is_file()
    assert files.key.stat().st_mode & 0o077 == 0  # the key: its owner's only
    first = files.fingerprint()
    again, made_again = certificate_for(tmp_path, ("127.0.0.1", "localhost"))
    assert not made_again and again.fingerprint() == first
    assert len(files.fingerprint().split(":")) == 32
    cert = x509.load_pem_x509_certificate(files.cert.read_bytes())
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert "localhost" in san.get_values_for_type(x509.DNSName)
    # Another name asked for, or an expired one: made again.
    other, made = certificate_for(tmp_path, ("127.0.0.1", "console.example"))
    assert made and other.fingerprint() != first
    old = datetime.datetime.now(datetime.UTC) - datetime.timedelta(days=400)
    make_self_signed(tmp_path / "tls", ("127.0.0.1",), now=old)
    _, made = certificate_for(tmp_path, ("127.0.0.1",))
    assert made


def test_given_files_are_checked_before_anything_is_served(tmp_path):
    a = make_self_signed(tmp_path / "a", ("127.0.0.1",))
    b = make_self_signed(tmp_path / "b", ("127.0.0.1",))
    with pytest.raises(TlsError, match="cannot use the certificate"):
        certificate_for(tmp_path, (), a.cert, b.key)  # the key of another certificate
    with pytest.raises(TlsError, match="go together"):
        certificate_for(tmp_path, (), a.cert, None)
    with pytest.raises(TlsError, match="no such file"):
        certificate_for(tmp_path, (), tmp_path / "none.crt", a.key)
    given, made = certificate_for(tmp_path, (), a.cert, a.key)
    assert not made and given == a


@pytest.mark.socket
def test_the_headset_page_and_its_socket_are_served_over_tls(tmp_path):
    files = make_self_signed(tmp_path, ("127.0.0.1",))
    port = free_port()
    source = BrowserHandSource("xr", "127.0.0.1", port, open_access=True, tls=files)
    try:
        assert source.page_url == f"https://127.0.0.1:{port}/xr.html"
        trust = ssl.create_default_context(cafile=str(files.cert))
        with urllib.request.urlopen(source.page_url, context=trust, timeout=5) as page:
            assert b"Enter VR" in page.read()
        with pytest.raises(urllib.error.URLError, match="CERTIFICATE_VERIFY_FAILED"):
            urllib.request.urlopen(source.page_url, timeout=5,
                                   context=ssl.create_default_context())
        with connect(f"wss://127.0.0.1:{port}/hand", ssl=trust,
                     origin=f"https://127.0.0.1:{port}") as ws:
            status = json.loads(ws.recv(timeout=5))
            assert status["kind"] == "status" and status["driving"]
            ws.send(json.dumps(message([("right", leap_hand())])))
            deadline = time.monotonic() + 5
            while not source.frames and time.monotonic() < deadline:
                time.sleep(0.05)
        assert source.frames == 1 and len(source.poll(0.0)) == 1
    finally:
        source.close()


@pytest.mark.process
def test_tls_options_on_the_command_line(tmp_path):
    def run(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "console", "--headless", "--input",
                               "xr", "--duration", "0.5", "--web-port", str(free_port()),
                               "--sessions", str(tmp_path), *args], cwd=REPO_ROOT,
                              capture_output=True, text=True, timeout=120)

    proc = run("--tls")
    assert proc.returncode == 0, proc.stderr
    assert "SHA-256 fingerprint" in proc.stdout and "(made now)" in proc.stdout
    assert "xr page: https://127.0.0.1:" in proc.stdout
    proc = run("--tls-cert", str(tmp_path / "tls" / "console.crt"))
    assert proc.returncode == 2 and "need --tls" in proc.stderr


def test_a_key_others_can_read_or_a_link_in_its_place_is_refused(tmp_path):
    import os

    from console.web.tls import KeyNotPrivate

    files, _ = certificate_for(tmp_path, ("127.0.0.1",))
    os.chmod(files.key, 0o644)
    with pytest.raises(KeyNotPrivate, match="chmod 600"):
        certificate_for(tmp_path, ("127.0.0.1",))  # never silently made again
    with pytest.raises(KeyNotPrivate):
        certificate_for(tmp_path, (), files.cert, files.key)  # a given key as well
    # A link at the key's name (someone's planted file elsewhere): refused, nothing
    # written through it.
    target = tmp_path / "elsewhere"
    target.write_text("not a key")
    files.key.unlink()
    files.key.symlink_to(target)
    with pytest.raises(TlsError, match="symbolic link"):
        certificate_for(tmp_path, ("127.0.0.1",))
    assert target.read_text() == "not a key"
    # Made anew (the link removed): a private plain file.
    files.key.unlink()
    made, fresh = certificate_for(tmp_path, ("127.0.0.1",))
    assert fresh and not made.key.is_symlink() and made.key.stat().st_mode & 0o077 == 0
