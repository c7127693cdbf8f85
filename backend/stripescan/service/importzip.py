"""An uploaded zip of another scanner's recording, checked before a byte is extracted.

The checks run on the zip's end records and central directory alone (no member is
decompressed for them): the member count from the end-of-central-directory record (and
its zip64 twin) before Python's ``zipfile`` parses the directory, then the declared
sizes, ratios, paths and kinds of every member. Only then are the wanted members (the
frames and the configuration) read, one at a time, each no larger than it declared, and
each frame's header is checked against the image pixel limits
(:mod:`stripescan.imageheader`) before its bytes are written. A zip that declares 10 GB
or a million members is refused in milliseconds. docs/reliability.md lists the limits.
"""

from __future__ import annotations

import re
import stat
import struct
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import BinaryIO

from stripescan.imageheader import MAX_PIXELS, MAX_SIDE_PX, HeaderError, decoded_size

MAX_MEMBERS = 5000
"""Most members of an import zip: a FabScanPi turn at its finest step (3200 motor steps,
two a frame) has 1601 frames; every member costs a directory entry parsed and checked."""
MAX_TOTAL_BYTES = 2 * 1024**3
"""Most bytes the members may declare uncompressed, in all (2 GiB): 1601 frames of
1640 x 1232 px as JPEG are about 0.2-0.6 GB; the kept frames then take as much again."""
MAX_MEMBER_BYTES = 64 * 1024**2
"""Most bytes one member may declare (64 MiB): a JPEG of the 64 Mpx limit, or a
configuration, is far smaller; a member is read whole into memory to be checked."""
MAX_RATIO = 100.0
"""Largest compression ratio (uncompressed / compressed) of a member over
:data:`RATIO_FREE_BYTES`, and of the zip as a whole: JPEG frames barely compress (about
1:1) and a JSON configuration 5-10:1; a bomb is 1000:1 and more."""
RATIO_FREE_BYTES = 1024**2
"""Members (and zips) declaring at most this much are not held to :data:`MAX_RATIO`: a
small file of zeros compresses 1000:1 and costs nothing."""
MAX_CONFIG_BYTES = 1024**2
"""Largest configuration file (fabscan.config.json is 2-5 kB)."""
MAX_DIRECTORY_BYTES = MAX_MEMBERS * 1024
"""Largest central directory (5 MB): :data:`MAX_MEMBERS` entries of 46 bytes with a name
and extra fields of up to about 1 kB each. ``zipfile`` parses a directory by its size,
not by the count the end record gives, so both are bounded before it runs."""
_EOCD_SEARCH = 65_535 + 22
"""The end-of-central-directory record lies within the last 64 KiB + 22 bytes (its
comment is at most 65 535 bytes)."""
CONFIG_NAME = re.compile(r"^(?:.*\.)?config\.json$", re.IGNORECASE)
"""The recording's configuration: ``fabscan.config.json`` (any ``*.config.json``)."""
FRAME_NAME = re.compile(r"^.*?_?\d{3,}\.jpe?g$", re.IGNORECASE)
"""A laser frame (``<prefix>_NNN.jpg``), as the format module reads them."""
_SAFE_NAME = re.compile(r"[^A-Za-z0-9._ -]+")


class ImportZipError(ValueError):
    """The zip is refused; the message says why, in one line."""


@dataclass(frozen=True)
class ZipPlan:
    """What an accepted zip holds.

    Attributes:
        name: the recording's name: the zip's top folder, else the file's stem.
        frames: the frame members, in name order.
        config: the configuration member.
    """

    name: str
    frames: tuple[zipfile.ZipInfo, ...]
    config: zipfile.ZipInfo


def declared_members(fp: BinaryIO) -> tuple[int, int]:
    """The member count and central directory size (bytes) the zip's end records
    declare (zip64 when they say so).

    Raises:
        ImportZipError: no end-of-central-directory record (not a zip).
    """
    fp.seek(0, 2)
    size = fp.tell()
    start = max(0, size - _EOCD_SEARCH)
    fp.seek(start)
    tail = fp.read()
    at = tail.rfind(b"PK\x05\x06")
    if at < 0 or len(tail) - at < 22:
        raise ImportZipError("not a zip file (no end-of-central-directory record)")
    entries, directory = struct.unpack("<HI", tail[at + 10: at + 16])
    if at < 20 or tail[at - 20: at - 16] != b"PK\x06\x07":
        return int(entries), int(directory)
    (zip64_at,) = struct.unpack("<Q", tail[at - 12: at - 4])
    fp.seek(zip64_at)
    record = fp.read(56)
    if len(record) < 56 or record[:4] != b"PK\x06\x06":
        raise ImportZipError("not a zip file (a broken zip64 end record)")
    entries64, directory64 = struct.unpack("<QQ", record[32:48])
    return int(entries64), int(directory64)


def open_checked(fp: BinaryIO, file_name: str) -> tuple[zipfile.ZipFile, ZipPlan]:
    """Open an uploaded zip and check everything its directory declares.

    Args:
        fp: the upload (seekable).
        file_name: the upload's file name (the recording's name when the zip has no
            single top folder).

    Raises:
        ImportZipError: not a zip, over a limit, an unsafe member, no frames or no
            configuration.
    """
    count, directory = declared_members(fp)
    if count > MAX_MEMBERS:
        raise ImportZipError(f"the zip declares {count} members; at most {MAX_MEMBERS} are "
                             "accepted")
    if directory > MAX_DIRECTORY_BYTES:
        raise ImportZipError(f"the zip's central directory declares {directory} bytes; at "
                             f"most {MAX_DIRECTORY_BYTES} are accepted")
    fp.seek(0)
    try:
        zf = zipfile.ZipFile(fp)  # parses the central directory only
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError) as exc:
        raise ImportZipError(f"not a readable zip file ({exc})") from None
    try:
        infos = zf.infolist()
        _check_sizes(infos)
        for info in infos:
            _check_member(info)
        return zf, _plan(infos, file_name)
    except BaseException:
        zf.close()
        raise


def _check_sizes(infos: list[zipfile.ZipInfo]) -> None:
    if len(infos) > MAX_MEMBERS:
        raise ImportZipError(f"the zip has {len(infos)} members; at most {MAX_MEMBERS} are "
                             "accepted")
    total = sum(i.file_size for i in infos)
    packed = sum(i.compress_size for i in infos)
    if total > MAX_TOTAL_BYTES:
        raise ImportZipError(f"the zip declares {total} bytes uncompressed; at most "
                             f"{MAX_TOTAL_BYTES} are accepted")
    if total > RATIO_FREE_BYTES and total > MAX_RATIO * max(packed, 1):
        raise ImportZipError(f"the zip expands {total / max(packed, 1):.0f} times (a zip bomb?); "
                             f"at most {MAX_RATIO:.0f} times is accepted")


def _check_member(info: zipfile.ZipInfo) -> None:
    """One member: its path, its kind and its declared sizes."""
    name = info.filename
    path = PurePosixPath(name.replace("\\", "/"))
    if (name.startswith(("/", "\\")) or re.match(r"^[A-Za-z]:", name) or ".." in path.parts
            or "\x00" in name):
        raise ImportZipError(f"member {name!r}: an absolute path or one that leaves the "
                             "folder (..) is refused")
    kind = stat.S_IFMT(info.external_attr >> 16) if info.create_system == 3 else 0
    if kind == stat.S_IFLNK:
        raise ImportZipError(f"member {name!r} is a symbolic link: links are refused")
    if kind not in (0, stat.S_IFREG, stat.S_IFDIR):  # 0: no Unix type given (a plain file)
        raise ImportZipError(f"member {name!r} is not a plain file or folder")
    if info.flag_bits & 0x1:
        raise ImportZipError(f"member {name!r} is encrypted: encrypted zips are refused")
    if info.file_size > MAX_MEMBER_BYTES:
        raise ImportZipError(f"member {name!r} declares {info.file_size} bytes; at most "
                             f"{MAX_MEMBER_BYTES} a member are accepted")
    if info.file_size > RATIO_FREE_BYTES and info.file_size > MAX_RATIO * max(
            info.compress_size, 1):
        raise ImportZipError(
            f"member {name!r} expands {info.file_size / max(info.compress_size, 1):.0f} "
            f"times (a zip bomb?); at most {MAX_RATIO:.0f} times is accepted")


def _ignored(info: zipfile.ZipInfo) -> bool:
    """macOS's resource forks (``__MACOSX/``, ``._name``): not the recording's files."""
    path = PurePosixPath(info.filename)
    return path.parts[:1] == ("__MACOSX",) or path.name.startswith("._")


def _plan(infos: list[zipfile.ZipInfo], file_name: str) -> ZipPlan:
    infos = [i for i in infos if not _ignored(i)]
    files = [i for i in infos if not i.is_dir()]
    frames = sorted((i for i in files if FRAME_NAME.match(PurePosixPath(i.filename).name)),
                    key=lambda i: i.filename)
    configs = [i for i in files if CONFIG_NAME.match(PurePosixPath(i.filename).name)]
    if not frames:
        raise ImportZipError("no frames in the zip (FabScanPi's laser frames, <prefix>_NNN.jpg)")
    names = [i.filename for i in files]
    if len(set(names)) != len(names):
        raise ImportZipError("the zip holds a member name twice")
    folders = {PurePosixPath(i.filename).parent for i in frames}
    if len(folders) > 1:
        raise ImportZipError(f"frames in {len(folders)} folders of the zip; one recording's "
                             "frames lie in one folder")
    if not configs:
        raise ImportZipError("no configuration in the zip (fabscan.config.json, with the "
                             "scanner's calibration)")
    if len(configs) > 1:
        raise ImportZipError(f"{len(configs)} configurations in the zip "
                             f"({', '.join(c.filename for c in configs[:3])}); one is needed")
    if configs[0].file_size > MAX_CONFIG_BYTES:
        raise ImportZipError(f"{configs[0].filename}: {configs[0].file_size} bytes; a "
                             f"configuration has at most {MAX_CONFIG_BYTES}")
    tops = {PurePosixPath(i.filename).parts[0] for i in infos if
            len(PurePosixPath(i.filename).parts) > 1}
    single_top = len(tops) == 1 and all(len(PurePosixPath(i.filename).parts) > 1
                                        for i in files)
    name = next(iter(tops)) if single_top else PurePosixPath(file_name or "recording").stem
    return ZipPlan(name=safe_name(name), frames=tuple(frames), config=configs[0])


def safe_name(name: str) -> str:
    """A recording's name as a folder name: letters, digits, ``._ -``; 64 at most."""
    cleaned = _SAFE_NAME.sub("_", name).strip(" .")[:64]
    return cleaned or "recording"


def read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> bytes:
    """A member's bytes, never more than it declared.

    Raises:
        ImportZipError: it is corrupt (CRC, deflate) or longer than declared.
    """
    try:
        with zf.open(info) as f:
            data = f.read(info.file_size + 1)
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, NotImplementedError) as exc:
        raise ImportZipError(f"member {info.filename!r}: cannot be read ({exc})") from None
    if len(data) > info.file_size:
        raise ImportZipError(f"member {info.filename!r} is longer than it declares")
    return data


def check_frame_header(info: zipfile.ZipInfo, data: bytes) -> tuple[int, int]:
    """A frame's (rows, cols) from its header, within the image pixel limits.

    Raises:
        ImportZipError: not a JPEG whose header gives its size, or too large.
    """
    where = PurePosixPath(info.filename).name
    try:
        size = decoded_size(data)
    except HeaderError as exc:
        raise ImportZipError(f"{where}: {exc}") from None
    if size.kind != "JPEG":
        raise ImportZipError(f"{where}: a {size.kind} file; FabScanPi's frames are JPEG")
    if (size.rows <= 0 or size.cols <= 0 or size.rows > MAX_SIDE_PX or size.cols > MAX_SIDE_PX
            or size.rows * size.cols > MAX_PIXELS):
        raise ImportZipError(
            f"{where}: {size.rows} x {size.cols} px is outside the {MAX_PIXELS // 1_000_000} "
            f"Mpx (and {MAX_SIDE_PX} px a side) accepted")
    return size.rows, size.cols


def extract(zf: zipfile.ZipFile, plan: ZipPlan, into: Path) -> tuple[Path, Path]:
    """Write the plan's frames (into ``into/<name>/``) and configuration; every frame's
    header is checked before it is written, and all must share one size.

    Returns:
        (the frames folder, the configuration file).

    Raises:
        ImportZipError: a corrupt member, a frame over the pixel limits, mixed sizes.
    """
    frames_dir = into / plan.name
    frames_dir.mkdir(parents=True)
    first: tuple[int, int] | None = None
    first_name = ""
    for info in plan.frames:
        data = read_member(zf, info)
        size = check_frame_header(info, data)
        name = PurePosixPath(info.filename).name
        if first is None:
            first, first_name = size, name
        elif size != first:
            raise ImportZipError(
                f"{name} is {size[1]} x {size[0]} px, {first_name} {first[1]} x {first[0]} px: "
                "the frames must share one size")
        (frames_dir / name).write_bytes(data)
    config = into / PurePosixPath(plan.config.filename).name
    config.write_bytes(read_member(zf, plan.config))
    return frames_dir, config
