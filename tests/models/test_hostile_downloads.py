"""Hostile downloads over real loopback HTTP: each is refused with the URL or member named, the cache left empty."""

import dataclasses
import re
import stat
import zipfile

import pytest

from pwoc3d_keras.errors import DownloadError
from pwoc3d_keras.models import load_pwoc3d, pretrained
from weights_server import cache_files, serve

STEM = "pwoc3d-ft3d"
ARCHIVE = "pwoc3d-ft3d.zip"
LIMIT = 1 << 20


@pytest.fixture
def keras_home(tmp_path, monkeypatch):
    monkeypatch.setenv("KERAS_HOME", str(tmp_path / "keras-home"))
    # A 1 MiB bound for the ft3d zip, so that the tests send little.
    monkeypatch.setitem(pretrained.PRETRAINED, "ft3d", dataclasses.replace(pretrained.PRETRAINED["ft3d"],
                                                                        max_bytes=LIMIT))
    return tmp_path / "keras-home"


def _zip(folder, members):
    """`folder / ARCHIVE` holding `members`: name -> bytes, or (bytes, ZipInfo attributes)."""
    path = folder / ARCHIVE
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zipped:
        for name, content in members.items():
            info = zipfile.ZipInfo(name)
            info.compress_type = zipfile.ZIP_DEFLATED
            if isinstance(content, tuple):
                content, attributes = content
                info.external_attr = attributes
            zipped.writestr(info, content)
    return path


@pytest.mark.parametrize("mode, message", [
    ("oversize", f"announces 1,099,511,627,776 bytes, more than the {LIMIT:,}"),
    ("endless", f"sent more than {LIMIT:,} bytes"),
])
def test_a_response_past_the_bound_is_cut_and_refused(tmp_path, keras_home, monkeypatch, mode, message):
    (tmp_path / ARCHIVE).write_bytes(b"PK")
    with serve(tmp_path, monkeypatch, mode) as server:
        with pytest.raises(DownloadError, match=message) as raised:
            load_pwoc3d("ft3d")
    assert f"{server.base_url}/{ARCHIVE}" in str(raised.value)
    assert cache_files() == []


def test_a_zip_bomb_is_refused_from_its_central_directory(tmp_path, keras_home, monkeypatch):
    """10 MiB of zeros compress to 10 KB: the zip passes the transfer bound, its members declare past it."""
    _zip(tmp_path, {f"data/{STEM}.index": b"\0" * 10, f"data/{STEM}.data-00000-of-00001": b"\0" * (10 << 20)})
    with serve(tmp_path, monkeypatch):
        with pytest.raises(DownloadError, match=f"its checkpoint's members declare 10,485,770 bytes "
                                                f"\\('data/{STEM}.data-00000-of-00001' 10,485,760\\), more than"):
            load_pwoc3d("ft3d")
    assert cache_files() == []


@pytest.mark.parametrize("member, attributes, why", [
    ("../../evil.txt", 0, "whose path leaves the archive"),
    ("/etc/evil.txt", 0, "whose path leaves the archive"),
    ("data/..\\..\\evil.txt", 0, "whose path leaves the archive"),
    ("data/link", (stat.S_IFLNK | 0o777) << 16, "a symbolic link"),
])
def test_a_member_outside_the_archive_or_a_link_is_refused_naming_it(tmp_path, keras_home, monkeypatch, member,
                                                                    attributes, why):
    _zip(tmp_path, {f"data/{STEM}.index": b"", member: (b"/etc/passwd", attributes)})
    with serve(tmp_path, monkeypatch):
        with pytest.raises(DownloadError, match=re.escape(f"holds the member {member!r}, {why}")):
            load_pwoc3d("ft3d")
    assert cache_files() == []
    assert not (tmp_path / "evil.txt").exists() and not (keras_home.parent / "evil.txt").exists()
