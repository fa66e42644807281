"""A self-signed certificate for `vrdemo record --lan` (WebXR needs a secure context).

Over USB, `adb reverse` + http://localhost is already secure. Over the LAN the
Quest Browser needs HTTPS: this makes (once) a certificate for localhost and
this machine's LAN address with the system's `openssl`, and the browser asks
the operator to accept it the first time.
"""

from __future__ import annotations

import shutil
import ssl
import subprocess
from pathlib import Path


def ensure_certificate(folder: Path, address: str) -> tuple[Path, Path]:
    """cert.pem and key.pem in `folder`, made for localhost and `address` unless they already are."""
    folder.mkdir(parents=True, exist_ok=True)
    cert, key, names = folder / "cert.pem", folder / "key.pem", folder / "names.txt"
    wanted = f"DNS:localhost,IP:127.0.0.1,IP:{address}"
    if cert.is_file() and key.is_file() and names.is_file() and names.read_text() == wanted:
        return cert, key
    openssl = shutil.which("openssl")
    if openssl is None:
        raise RuntimeError(
            "openssl is needed to make the HTTPS certificate (Debian: apt-get install openssl); or record over USB with adb reverse"
        )
    subprocess.run(
        [
            openssl,
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-days",
            "825",
            "-subj",
            "/CN=vrdemo record",
            "-addext",
            f"subjectAltName={wanted}",
            "-keyout",
            str(key),
            "-out",
            str(cert),
        ],
        check=True,
        capture_output=True,
    )
    key.chmod(0o600)
    names.write_text(wanted)
    return cert, key


def server_context(cert: Path, key: Path) -> ssl.SSLContext:
    context = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
    context.load_cert_chain(cert, key)
    return context
