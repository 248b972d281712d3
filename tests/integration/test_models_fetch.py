"""`lfd-daemon models fetch` against a local file:// archive (checksum right, wrong, not a
zip) and against local HTTP: no server, a download that breaks off."""

from __future__ import annotations

import hashlib
import http.server
import socket
import subprocess
import sys
import threading
import zipfile
from pathlib import Path

import pytest

FOLDER = "vosk-model-small-en-us-0.15"


def _run(tmp: Path, *args: str) -> subprocess.CompletedProcess:
    env = {"LFD_DATA_DIR": str(tmp / "data"), "PATH": "/usr/bin:/bin"}
    return subprocess.run([sys.executable, "-m", "lfd_daemon", "models", "fetch",
                           "vosk-en-small", *args], capture_output=True, text=True, env=env,
                          timeout=60, check=False)


@pytest.fixture
def archive(tmp_path: Path) -> tuple[Path, str]:
    """A zip laid out like the official one (a top folder with am/, conf/, graph/)."""
    z = tmp_path / "model.zip"
    with zipfile.ZipFile(z, "w") as f:
        f.writestr(f"{FOLDER}/am/final.mdl", b"\0" * 1000)
        f.writestr(f"{FOLDER}/conf/model.conf", "--beam=10.0\n")
        f.writestr(f"{FOLDER}/graph/words.txt", "grasp 1\n")
    return z, hashlib.sha256(z.read_bytes()).hexdigest()


def test_fetch_verifies_and_unpacks(tmp_path: Path, archive: tuple[Path, str]) -> None:
    z, sha = archive
    r = _run(tmp_path, "--url", z.as_uri(), "--sha256", sha)
    assert r.returncode == 0, r.stderr
    model = tmp_path / "data" / "models" / FOLDER
    assert r.stdout.splitlines()[0] == str(model)
    assert "LFD_VOSK_MODEL" in r.stdout
    assert (model / "am" / "final.mdl").stat().st_size == 1000
    assert (model / "conf" / "model.conf").read_text() == "--beam=10.0\n"
    # fetching again replaces it, leaving no temporary files behind
    assert _run(tmp_path, "--url", z.as_uri(), "--sha256", sha).returncode == 0
    assert sorted(p.name for p in (tmp_path / "data" / "models").iterdir()) == [FOLDER]


def test_wrong_checksum_installs_nothing(tmp_path: Path, archive: tuple[Path, str]) -> None:
    z, sha = archive
    wrong = ("0" if sha[0] != "0" else "1") + sha[1:]
    r = _run(tmp_path, "--url", z.as_uri(), "--sha256", wrong)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lfd-daemon: error: checksum mismatch")
    assert sha in lines[0] and wrong in lines[0]
    assert list((tmp_path / "data" / "models").iterdir()) == []


def test_builtin_checksum_guards_a_substituted_file(tmp_path: Path,
                                                    archive: tuple[Path, str]) -> None:
    z, _ = archive  # no --sha256: the built-in value of the official archive must match
    r = _run(tmp_path, "--url", z.as_uri())
    assert r.returncode == 2 and "30f26242c4eb449f" in r.stderr


@pytest.mark.parametrize("content, reason", [(b"not a zip", "not a zip archive"),
                                             (None, "no Vosk model")])
def test_bad_archives(tmp_path: Path, content: bytes | None, reason: str) -> None:
    z = tmp_path / "bad.zip"
    if content is None:
        with zipfile.ZipFile(z, "w") as f:
            f.writestr("README", "no model here")
    else:
        z.write_bytes(content)
    sha = hashlib.sha256(z.read_bytes()).hexdigest()
    r = _run(tmp_path, "--url", z.as_uri(), "--sha256", sha)
    assert r.returncode == 2 and reason in r.stderr and "Traceback" not in r.stderr
    assert _run(tmp_path, "--url", (tmp_path / "missing.zip").as_uri()).returncode == 2


def _one_error_line(r: subprocess.CompletedProcess) -> str:
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lfd-daemon: error: "), r.stderr
    return lines[0]


def test_no_network_is_not_available_now(tmp_path: Path) -> None:
    """A refused connection (as offline, or a proxy down): exit 69, so a script may retry."""
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = _run(tmp_path, "--url", f"http://127.0.0.1:{port}/model.zip")
    assert r.returncode == 69
    assert "online" in _one_error_line(r)
    assert list((tmp_path / "data" / "models").iterdir()) == []


def test_a_download_that_breaks_off_installs_nothing(tmp_path: Path) -> None:
    class Short(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:  # promises 1 MB, sends 1 kB, hangs up
            self.send_response(200)
            self.send_header("Content-Length", str(1 << 20))
            self.end_headers()
            self.wfile.write(b"\0" * 1024)
            self.close_connection = True

        def log_message(self, *args: object) -> None:
            pass

    server = http.server.HTTPServer(("127.0.0.1", 0), Short)
    t = threading.Thread(target=server.serve_forever, daemon=True)
    t.start()
    try:
        r = _run(tmp_path, "--url", f"http://127.0.0.1:{server.server_port}/model.zip")
    finally:
        server.shutdown()
        server.server_close()
    assert r.returncode == 69
    assert "broke off" in _one_error_line(r)
    assert list((tmp_path / "data" / "models").iterdir()) == []
