"""Share datasets: the Hugging Face hub (through LeRobot) or a self-checking .tar.gz archive."""

from __future__ import annotations

import io
import os
import shutil
import socket
import tarfile
from pathlib import Path
from urllib.parse import urlparse

from graspcycle.datasets._lerobot import (
    LeRobotDataset,
    atomic_output,
    commit,
    refuse_existing,
    require_dataset,
    temp_sibling,
)
from graspcycle.datasets.validate import check_dataset
from graspcycle.datasets.versions import dataset_files, file_sha256, require_current_version
from graspcycle.errors import GraspcycleError

SUMS_NAME = "SHA256SUMS"
DATASET_DIR = "dataset"
ALWAYS_SHIPPED = ("meta/graspcycle.json",)


# ── hub ─────────────────────────────────────────────────────────────────────────────────────


def _hub_endpoint() -> str:
    from huggingface_hub import constants

    return constants.ENDPOINT


def check_hub_reachable(endpoint: str | None = None, timeout: float = 5.0) -> None:
    """A one-line GraspcycleError when the hub's host cannot be reached within ``timeout``."""
    endpoint = endpoint or _hub_endpoint()
    url = urlparse(endpoint)
    port = url.port or (443 if url.scheme == "https" else 80)
    try:
        socket.create_connection((url.hostname, port), timeout=timeout).close()
    except OSError as exc:
        raise GraspcycleError(f"cannot reach the hub at {endpoint}: {exc}") from None


def _require_token() -> str:
    token = os.environ.get("HF_TOKEN")
    if not token:
        raise GraspcycleError("set HF_TOKEN to a Hugging Face token with write access")
    return token


def push_dataset(
    root: str | Path,
    repo_id: str,
    version: str,
    private: bool | None = None,
    endpoint: str | None = None,
    timeout: float = 5.0,
) -> str:
    """Upload the dataset at ``root`` to the hub as ``repo_id`` and tag the revision ``version``.

    ``version`` must be a tag of :func:`versions.tag_version` that matches the data as they are
    now. The token comes from ``HF_TOKEN``. Returns the dataset's hub URL.
    """
    root = require_dataset(root)
    require_current_version(root, version)
    _require_token()
    check_hub_reachable(endpoint, timeout)
    try:
        from huggingface_hub import HfApi

        dataset = LeRobotDataset(repo_id, root=root)
        dataset.push_to_hub(tag_version=False, private=private)
        HfApi().create_tag(repo_id, tag=version, repo_type="dataset")
    except Exception as exc:  # hub errors come in many types; the user needs the message
        raise GraspcycleError(f"push of {root} to {repo_id} failed: {_one_line(exc)}") from None
    return f"{endpoint or _hub_endpoint()}/datasets/{repo_id}"


def pull_dataset(
    repo_id: str,
    version: str,
    root: str | Path,
    endpoint: str | None = None,
    timeout: float = 5.0,
) -> Path:
    """Download tag ``version`` of hub dataset ``repo_id`` into a new folder ``root``."""
    root = Path(root)
    refuse_existing(root)
    check_hub_reachable(endpoint, timeout)
    with atomic_output(root) as tmp:
        try:
            LeRobotDataset(repo_id, root=tmp, revision=version)
        except Exception as exc:
            raise GraspcycleError(f"pull of {repo_id}@{version} failed: {_one_line(exc)}") from None
        check_dataset(tmp)
    return root


def _one_line(exc: Exception) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:300]


# ── archives ────────────────────────────────────────────────────────────────────────────────


def _archive_files(root: Path) -> list[Path]:
    extra = [Path(name) for name in ALWAYS_SHIPPED if (root / name).is_file()]
    return sorted(set(dataset_files(root)) | set(extra), key=lambda p: p.as_posix())


def export_version(root: str | Path, archive_path: str | Path, version: str | None = None) -> Path:
    """Write the dataset and a SHA256SUMS manifest into one .tar.gz at ``archive_path``.

    With ``version``, the data must still be that tagged version.
    """
    root = require_dataset(root)
    if version is not None:
        require_current_version(root, version)
    archive_path = Path(archive_path)
    refuse_existing(archive_path)
    files = _archive_files(root)
    sums = "".join(f"{file_sha256(root / rel)}  {rel.as_posix()}\n" for rel in files)
    tmp = temp_sibling(archive_path)
    try:
        with tarfile.open(tmp, "w:gz") as tar:
            _add_bytes(tar, SUMS_NAME, sums.encode())
            for rel in files:
                tar.add(root / rel, arcname=f"{DATASET_DIR}/{rel.as_posix()}", recursive=False)
        commit(tmp, archive_path)
    finally:
        tmp.unlink(missing_ok=True)
    return archive_path


def _add_bytes(tar: tarfile.TarFile, name: str, data: bytes) -> None:
    info = tarfile.TarInfo(name)
    info.size = len(data)
    tar.addfile(info, io.BytesIO(data))


def import_archive(archive: str | Path, root: str | Path) -> Path:
    """Unpack an archive of :func:`export_version` into a new dataset folder ``root``.

    Every file is checked against SHA256SUMS; a corrupt, missing or unlisted file is a one-line
    GraspcycleError naming it, and nothing is left at ``root``.
    """
    archive, root = Path(archive), Path(root)
    if not archive.is_file():
        raise GraspcycleError(f"archive {archive} not found")
    refuse_existing(root)
    root.parent.mkdir(parents=True, exist_ok=True)
    work = temp_sibling(root, "import")
    try:
        _extract(archive, work)
        _verify_sums(archive, work)
        check_dataset(work / DATASET_DIR)
        commit(work / DATASET_DIR, root)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return root


def _extract(archive: Path, dest: Path) -> None:
    try:
        with tarfile.open(archive, "r:gz") as tar:
            tar.extractall(dest, filter="data")  # refuses absolute paths and links out of dest
    except (tarfile.TarError, OSError, EOFError) as exc:
        raise GraspcycleError(f"archive {archive} is unreadable: {exc}") from None


def _verify_sums(archive: Path, dest: Path) -> None:
    sums_path = dest / SUMS_NAME
    if not sums_path.is_file():
        raise GraspcycleError(f"archive {archive} has no {SUMS_NAME} manifest")
    listed = {}
    for line in sums_path.read_text().splitlines():
        digest, _, name = line.partition("  ")
        listed[name] = digest
    data_dir = dest / DATASET_DIR
    present = {p.relative_to(data_dir).as_posix() for p in data_dir.rglob("*") if p.is_file()}
    unlisted = sorted(present - set(listed))
    if unlisted:
        raise GraspcycleError(f"archive {archive}: {unlisted[0]} is not listed in {SUMS_NAME}")
    for name, digest in sorted(listed.items()):
        if name not in present:
            raise GraspcycleError(f"archive {archive}: {name} is missing")
        if file_sha256(data_dir / name) != digest:
            raise GraspcycleError(f"archive {archive}: {name} is corrupt (checksum mismatch)")
