"""`lfd-daemon models fetch NAME`: download a speech model, check its SHA-256, unpack it.

For users with internet; nothing else in lfd-daemon downloads. The archive goes to
`<data_dir>/models/` (config `paths.data_dir`, $LFD_DATA_DIR) and the model's path is
printed, to be set as `voice.vosk_model` or $LFD_VOSK_MODEL.
"""

from __future__ import annotations

import argparse
import hashlib
import http.client
import shutil
import tempfile
import urllib.error
import urllib.request
import zipfile
from dataclasses import dataclass
from pathlib import Path

from lfd_daemon.errors import DeviceError, InputError


@dataclass(frozen=True)
class ModelSource:
    url: str
    sha256: str
    folder: str  # the archive's top-level directory
    size_mb: int


MODELS = {
    "vosk-en-small": ModelSource(  # the official small US-English model, Apache-2.0
        "https://alphacephei.com/vosk/models/vosk-model-small-en-us-0.15.zip",
        "30f26242c4eb449f948e42cb302dd7a686cb29a3423a8367f99ff41780942498",
        "vosk-model-small-en-us-0.15",
        40,
    ),
}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("models", help="download a speech model (checksum verified)",
                       description=__doc__)
    msub = p.add_subparsers(dest="models_command", metavar="ACTION", parser_class=type(p))
    msub.required = True
    f = msub.add_parser("fetch", help="download, verify and unpack a model")
    f.add_argument("name", choices=sorted(MODELS), help="which model")
    f.add_argument("--url", help="download from here instead (any URL, file:// too)")
    f.add_argument("--sha256", metavar="H", help="expected SHA-256 instead of the built-in one")
    f.add_argument("--config", help="TOML file merged over configs/default.toml")
    f.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from lfd_daemon.config import expand, load_config

    cfg = load_config(args.config)
    src = MODELS[args.name]
    url = args.url or src.url
    want = (args.sha256 or src.sha256).strip().lower()
    if len(want) != 64 or any(c not in "0123456789abcdef" for c in want):
        raise InputError(f"--sha256 {args.sha256!r}: expected 64 hex digits")
    dest = expand(cfg.paths.data_dir) / "models"
    path = fetch(url, want, dest)
    print(path)
    print(f"set voice.vosk_model = \"{path}\" in your config, or LFD_VOSK_MODEL={path}")
    return 0


def fetch(url: str, sha256: str, dest: Path) -> Path:
    """Download `url` into `dest`, check its SHA-256, unpack it; the model directory."""
    try:
        dest.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create {dest}: {e.strerror}") from None
    with tempfile.TemporaryDirectory(prefix=".fetch-", dir=dest) as tmp:
        archive = Path(tmp) / "model.zip"
        got = _download(url, archive)
        if got != sha256:
            raise InputError(f"checksum mismatch for {url}: expected {sha256}, got {got}; "
                             "nothing was installed")
        return _unpack(archive, Path(tmp) / "unpacked", dest)


def _download(url: str, out: Path) -> str:
    """Stream `url` into `out`; its SHA-256. The network failing is "not available now"
    (exit 69, try again later); a local file that cannot be read is bad input (exit 2); a
    write error (a full disk) is an OSError naming the file."""
    h = hashlib.sha256()
    local = url.startswith("file:")
    try:
        r = urllib.request.urlopen(url, timeout=60)
    except ValueError as e:
        raise InputError(f"--url {url!r}: {e}") from None
    except (urllib.error.URLError, OSError, http.client.HTTPException) as e:
        reason = getattr(e, "reason", e)
        if local:
            raise InputError(f"cannot read {url}: {reason}") from None
        raise DeviceError(f"cannot download {url}: {reason} (is this machine online?)"
                          ) from None
    with r, open(out, "wb") as f:
        while True:
            try:
                block = r.read(1 << 20)
            except (OSError, http.client.HTTPException) as e:
                raise DeviceError(f"the download of {url} broke off: {e}") from None
            if not block:
                break
            h.update(block)
            f.write(block)
        missing = getattr(r, "length", None)  # http.client returns a short body silently
        if missing:
            raise DeviceError(f"the download of {url} broke off {missing} bytes before its "
                              "end")
    return h.hexdigest()


def _unpack(archive: Path, staging: Path, dest: Path) -> Path:
    """Unzip into `staging` (refusing paths that leave it), then move the model into place."""
    try:
        with zipfile.ZipFile(archive) as z:
            root = staging.resolve()
            for name in z.namelist():
                target = (staging / name).resolve()
                if not target.is_relative_to(root):
                    raise InputError(f"archive entry {name!r} points outside the target")
            z.extractall(staging)
    except zipfile.BadZipFile as e:
        raise InputError(f"downloaded file is not a zip archive: {e}") from None
    tops = [p for p in staging.iterdir()]
    model = tops[0] if len(tops) == 1 and tops[0].is_dir() else staging
    if not (model / "am" / "final.mdl").is_file():
        raise InputError("the archive holds no Vosk model (no am/final.mdl)")
    final = dest / (model.name if model is not staging else "model")
    if final.exists():
        shutil.rmtree(final)
    shutil.move(str(model), final)
    return final
