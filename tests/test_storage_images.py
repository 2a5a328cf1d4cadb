"""Real FAT32 images through the firmware's storage library, judged by fsck.fat and mtools.

tools/storage_tool is a host program over firmware/lib/storage: fat32 on sd_spi on the fake SD card of
firmware/tests/test_storage/storage_fakes.h, backed by the image file. It preallocates files, writes their blocks in one
multi-block session as the logger will, finalizes and deletes them; mkfs.fat makes the images (superfloppy, and
MBR-partitioned with the MBR written here), and fsck.fat, mdir and mcopy say whether the result is sound.
Images are sparse files and nothing here reads one whole (the tool maps it; digests and copies skip holes), so a
2 GiB volume with the 32 KiB clusters of a real card costs little.
"""

import hashlib
import os
import random
import re
import shutil
import struct
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
STORAGE = ROOT / "firmware" / "lib" / "storage"
FAKES = ROOT / "firmware" / "tests" / "test_storage"
TOOL_SOURCE = ROOT / "tools" / "storage_tool" / "storage_tool.cpp"
VOLUME_KIB = 65536  # 64 MiB unless told: with the 1 MiB before a partition, still whole 512 KiB SDHC units
MBR_OFFSET_BLOCKS = 2048
VOLUME_ID = "1A2B3C4D"
MTOOLS_ENV = {**os.environ, "MTOOLS_SKIP_CHECK": "1"}
MDIR_LINE = re.compile(r"^(.{8}) (.{3}) +(\d+) (\d{4}-\d\d-\d\d) +(\d+:\d\d)")


def _run(cmd, **kwargs):
    return subprocess.run(cmd, capture_output=True, timeout=300, **kwargs)


def _need(tool):
    # `make test` installs the toolchain (tools/setup_debian.sh): a missing tool is a failure, not a skip.
    assert shutil.which(tool) is not None, f"{tool} is not installed: run tools/setup_debian.sh"


@pytest.fixture(scope="module")
def tool(tmp_path_factory):
    _need("g++")
    exe = tmp_path_factory.mktemp("storage_tool") / "storage_tool"
    build = _run(
        [
            "g++",
            "-std=c++11",
            "-O1",
            "-Wall",
            "-Wextra",
            "-Werror",
            f"-I{STORAGE}",
            f"-I{FAKES}",
            str(TOOL_SOURCE),
            *map(str, sorted(STORAGE.glob("*.cpp"))),
            "-o",
            str(exe),
        ],
        text=True,
    )
    assert build.returncode == 0, f"storage_tool build failed:\n{build.stdout}{build.stderr}"
    return exe


@dataclass
class Image:
    path: Path
    offset_blocks: int  # where the volume starts: 0 for a superfloppy
    card: str  # the fake card's kind: "sdhc" (block addresses) or "sdsc" (byte addresses)

    @property
    def mtools(self):
        return f"{self.path}@@{self.offset_blocks * 512}"

    def digest(self):
        """sha256 over the file's size and its data extents (offset and bytes); holes are skipped."""
        h = hashlib.sha256()
        for offset, chunk in _data_chunks(self.path, 0):
            h.update(offset.to_bytes(8, "little"))
            h.update(chunk)
        h.update(self.path.stat().st_size.to_bytes(8, "little"))
        return h.hexdigest()

    def extract_volume(self, dest):
        """Copies the volume (from offset_blocks on) into a sparse file of its own."""
        start = self.offset_blocks * 512
        with open(dest, "wb") as out:
            for offset, chunk in _data_chunks(self.path, start):
                out.seek(offset - start)
                out.write(chunk)
            out.truncate(self.path.stat().st_size - start)


def _data_chunks(path, start, chunk_bytes=1 << 20):
    """(offset, bytes) of the file's data regions from start on, in chunks, skipping holes (SEEK_DATA/SEEK_HOLE)."""
    with open(path, "rb") as f:
        fd, size, pos = f.fileno(), os.fstat(f.fileno()).st_size, start
        while pos < size:
            try:
                data = os.lseek(fd, pos, os.SEEK_DATA)
            except OSError:  # ENXIO: only a hole is left
                return
            hole = os.lseek(fd, data, os.SEEK_HOLE)
            f.seek(data)
            while data < hole:
                chunk = f.read(min(chunk_bytes, hole - data))
                yield data, chunk
                data += len(chunk)
            pos = hole


def _mkfs(path, *options, fat_bits=32, kib=VOLUME_KIB):
    _need("mkfs.fat")
    made = _run(["mkfs.fat", "-F", str(fat_bits), "-i", VOLUME_ID, *options, str(path), str(kib)], text=True)
    assert made.returncode == 0, made.stderr


def make_superfloppy(tmp_path, cluster_blocks=None, card="sdhc", kib=VOLUME_KIB):
    """A FAT32 volume from block 0, no partition table (mkfs.fat -C)."""
    path = tmp_path / "superfloppy.img"
    _mkfs(path, "-C", *(["-s", str(cluster_blocks)] if cluster_blocks else []), kib=kib)
    return Image(path, 0, card)


def mbr_bytes(first_block, block_count, partition_type=0x0C):
    """An MBR with one partition (LBA only: CHS fields saturated), no boot code."""
    entry = struct.pack("<B3sB3sII", 0x00, b"\xfe\xff\xff", partition_type, b"\xfe\xff\xff", first_block, block_count)
    return bytes(446) + entry + bytes(48) + b"\x55\xaa"


def make_partitioned(tmp_path, cluster_blocks=None, card="sdhc", kib=VOLUME_KIB):
    """An MBR (written here) with one FAT32 partition of type 0x0C at 1 MiB, formatted with mkfs.fat --offset."""
    path = tmp_path / "partitioned.img"
    volume_blocks = kib * 2
    with open(path, "wb") as f:
        f.truncate((MBR_OFFSET_BLOCKS + volume_blocks) * 512)
    _mkfs(
        path,
        "--offset",
        str(MBR_OFFSET_BLOCKS),
        "-h",
        str(MBR_OFFSET_BLOCKS),
        *(["-s", str(cluster_blocks)] if cluster_blocks else []),
        kib=kib,
    )
    with open(path, "r+b") as f:
        f.write(mbr_bytes(MBR_OFFSET_BLOCKS, volume_blocks))
    return Image(path, MBR_OFFSET_BLOCKS, card)


# (maker, blocks per cluster, card, volume KiB): 512 B clusters on SDHC; 4 KiB in a partition on SDSC (byte
# addresses); the 32 KiB clusters SD cards come formatted with. Each volume has at least 65525 clusters: mtools
# (like Windows) takes a FAT32 volume with fewer for FAT16.
LAYOUTS = {
    "superfloppy-512B-sdhc": (make_superfloppy, 1, "sdhc", VOLUME_KIB),
    "partitioned-4K-sdsc": (make_partitioned, 8, "sdsc", 288 * 1024),
    "superfloppy-32K-sdhc": (make_superfloppy, 64, "sdhc", 2112 * 1024),
}


@pytest.fixture(params=sorted(LAYOUTS))
def image(request, tmp_path):
    maker, cluster_blocks, card, kib = LAYOUTS[request.param]
    return maker(tmp_path, cluster_blocks, card, kib)


@pytest.fixture
def partitioned(tmp_path):
    return make_partitioned(tmp_path)


def storage(tool, image, *args, ok=True, datetime=None):
    """Runs storage_tool on the image; returns its key=value output (and "lines", "rc", "stderr")."""
    options = [f"--card={image.card}"] + ([f"--datetime={datetime}"] if datetime else [])
    result = _run([str(tool), *options, str(image.path), *map(str, args)], text=True)
    if ok:
        assert result.returncode == 0, f"storage_tool {args} failed:\n{result.stdout}{result.stderr}"
    out = {"lines": result.stdout.splitlines(), "rc": result.returncode, "stderr": result.stderr}
    for line in out["lines"]:
        key, sep, value = line.partition("=")
        if sep:
            out[key] = int(value) if value.isdigit() else value
    return out


def fsck(image):
    """fsck.fat -n on the volume (copied out of a partitioned image): asserts it finds nothing; returns its output."""
    _need("fsck.fat")
    target = image.path
    if image.offset_blocks:
        target = image.path.with_suffix(".volume")
        image.extract_volume(target)
    result = _run(["fsck.fat", "-n", "-v", str(target)], text=True)
    assert result.returncode == 0, f"fsck.fat found problems:\n{result.stdout}{result.stderr}"
    assert "Leaving filesystem unchanged" not in result.stdout, result.stdout  # printed when it would repair
    return result.stdout


def fsck_free_clusters(output):
    used, total = map(int, re.search(r"(\d+)/(\d+) clusters", output).groups())
    return total - used


def mdir(image):
    """{8.3 name: (size, date, time, long name)} as mtools lists the root directory."""
    _need("mdir")
    result = _run(["mdir", "-i", image.mtools, "::"], text=True, env=MTOOLS_ENV)
    assert result.returncode == 0, result.stderr
    files = {}
    for line in result.stdout.splitlines():
        m = MDIR_LINE.match(line)
        if m:
            base, ext = m.group(1).strip().upper(), m.group(2).strip().upper()
            long_name = line[m.end() :].strip()
            files[f"{base}.{ext}" if ext else base] = (int(m.group(3)), m.group(4), m.group(5), long_name)
    return files


def mcopy_out(image, name, dest):
    result = _run(["mcopy", "-n", "-i", image.mtools, f"::{name}", str(dest)], env=MTOOLS_ENV)
    assert result.returncode == 0, result.stderr
    return Path(dest).read_bytes()


def mcopy_in(image, src, name):
    result = _run(["mcopy", "-i", image.mtools, str(src), f"::{name}"], env=MTOOLS_ENV)
    assert result.returncode == 0, result.stderr


def set_next_free_hint(image, cluster):
    """Points FSInfo's next-free hint (a hint only: fsck does not mind) at cluster."""
    with open(image.path, "r+b") as f:
        f.seek(image.offset_blocks * 512 + 48)
        fsinfo_sector = struct.unpack("<H", f.read(2))[0]
        f.seek((image.offset_blocks + fsinfo_sector) * 512 + 492)
        f.write(struct.pack("<I", cluster))


def patch(image, block, offset, data):
    with open(image.path, "r+b") as f:
        f.seek(block * 512 + offset)
        f.write(data)


def test_logger_files_pass_fsck_and_mtools(tool, image, tmp_path):
    """Preallocate, write blocks directly, finalize, delete: fsck is clean and mtools reads exactly the bytes."""
    rng = random.Random(4)
    data = {"LOG00001.BIN": rng.randbytes(100_000), "LOG00002.BIN": rng.randbytes(7_777)}
    info = storage(tool, image, "info")
    cluster_blocks = info["blocks_per_cluster"]
    first = storage(tool, image, "create", "LOG00001.BIN", 400)
    assert first["block_count"] == -(-400 // cluster_blocks) * cluster_blocks
    assert first["size"] == first["block_count"] * 512
    fsck(image)  # a preallocated, unfinalized log (power lost mid-run) is a sound file
    assert mdir(image)["LOG00001.BIN"][0] == first["size"]
    second = storage(tool, image, "create", "LOG00002.BIN", 20, "size-zero")
    assert second["first_block"] == first["first_block"] + first["block_count"]
    for name, payload in data.items():
        src = tmp_path / name
        src.write_bytes(payload)
        written = storage(tool, image, "write", name, src)
        assert written["blocks"] == -(-len(payload) // 512)
        assert written["first_block"] == (first if name == "LOG00001.BIN" else second)["first_block"]
        assert written["longest_call_us"] < 1000  # one block per call; busy is polled, never waited for
        storage(tool, image, "finalize", name, len(payload), datetime="2024-06-01T12:34:56")
    out = fsck(image)
    files = mdir(image)
    assert set(files) == set(data)
    for name, payload in data.items():
        assert files[name][:3] == (len(payload), "2024-06-01", "12:34")
        assert mcopy_out(image, name, tmp_path / f"out-{name}") == payload
    assert storage(tool, image, "free")["free_clusters"] == fsck_free_clusters(out)

    storage(tool, image, "delete", "LOG00001.BIN")
    out = fsck(image)
    assert set(mdir(image)) == {"LOG00002.BIN"}
    assert mcopy_out(image, "LOG00002.BIN", tmp_path / "again") == data["LOG00002.BIN"]
    assert storage(tool, image, "free")["free_clusters"] == fsck_free_clusters(out)
    assert [line.split()[0] for line in storage(tool, image, "ls")["lines"][:-1]] == ["LOG00002.BIN"]


def test_files_copied_in_by_mtools_are_found_and_read(tool, image, tmp_path):
    """Files mcopy wrote (short and long names, one fragmented) are listed and read byte for byte."""
    rng = random.Random(7)
    cluster_bytes = storage(tool, image, "info")["blocks_per_cluster"] * 512
    payloads = {
        "A.BIN": rng.randbytes(3 * cluster_bytes),
        "B.BIN": rng.randbytes(3 * cluster_bytes),
        "C.BIN": rng.randbytes(cluster_bytes + 1),
        "D.BIN": rng.randbytes(7 * cluster_bytes - 5),
        "Long File Name.txt": rng.randbytes(5_000),
        "notes.txt": b"lower-case short name\n",
    }
    for name in ("A.BIN", "B.BIN", "C.BIN"):
        (tmp_path / name).write_bytes(payloads[name])
        mcopy_in(image, tmp_path / name, name)
    assert _run(["mdel", "-i", image.mtools, "::B.BIN"], env=MTOOLS_ENV).returncode == 0
    set_next_free_hint(image, 2)  # mtools then fills B's hole first: D comes in two pieces
    for name in ("D.BIN", "Long File Name.txt", "notes.txt"):
        (tmp_path / "src").write_bytes(payloads[name])
        mcopy_in(image, tmp_path / "src", name)
    del payloads["B.BIN"]
    fsck(image)

    listed = {line.split()[0]: int(line.split()[1]) for line in storage(tool, image, "ls")["lines"][:-1]}
    short = {"Long File Name.txt": "LONGFI~1.TXT", "notes.txt": "NOTES.TXT"}
    assert listed == {short.get(name, name): len(payload) for name, payload in payloads.items()}
    for name, payload in payloads.items():
        out = storage(tool, image, "cat", short.get(name, name), tmp_path / "cat")
        assert (tmp_path / "cat").read_bytes() == payload, name
        if name == "D.BIN":
            assert out["extents"] == 2

    # Deleting what mtools made: the long name goes with its entry, the fragmented chain is freed.
    storage(tool, image, "delete", "LONGFI~1.TXT")
    storage(tool, image, "delete", "D.BIN")
    out = fsck(image)
    assert set(mdir(image)) == {"A.BIN", "C.BIN", "NOTES.TXT"}
    assert "Long File Name.txt" not in _run(["mdir", "-i", image.mtools, "::"], text=True, env=MTOOLS_ENV).stdout
    assert storage(tool, image, "free")["free_clusters"] == fsck_free_clusters(out)


def test_full_card_is_refused_and_changes_nothing(tool, image):
    """No free run long enough: a clear error, no block written, the image identical and still clean."""
    info = storage(tool, image, "info")
    free, cluster_blocks = info["free_clusters"], info["blocks_per_cluster"]
    before = image.digest()
    refused = storage(tool, image, "create", "BIG.BIN", (free + 1) * cluster_blocks, ok=False)
    assert (refused["rc"], refused["status"], refused["card_blocks_written"]) == (1, "full", 0)
    assert "error: full" in refused["stderr"]
    assert image.digest() == before
    fsck(image)

    # Enough free space in total, but in two separate holes.
    piece = free // 4
    for name, clusters in (("F1", piece), ("F2", piece), ("F3", piece), ("F4", free - 3 * piece)):
        storage(tool, image, "create", name, clusters * cluster_blocks)
    storage(tool, image, "delete", "F1")
    storage(tool, image, "delete", "F3")
    before = image.digest()
    refused = storage(tool, image, "create", "BIG.BIN", (piece + 1) * cluster_blocks, ok=False)
    assert (refused["rc"], refused["status"], refused["card_blocks_written"]) == (1, "fragmented", 0)
    assert image.digest() == before
    out = fsck(image)
    assert fsck_free_clusters(out) == 2 * piece
    assert storage(tool, image, "create", "FITS.BIN", piece * cluster_blocks)["block_count"] == piece * cluster_blocks
    fsck(image)


# (description, image kind, corruption, expected status); a corruption is (block, offset, bytes), with the
# block relative to the volume unless it is "mbr".
CORRUPTIONS = {
    "4096-byte sectors": ("superfloppy", (0, 11, struct.pack("<H", 4096)), "bad_bpb"),
    "3 blocks per cluster": ("superfloppy", (0, 13, b"\x03"), "bad_bpb"),
    "no FAT": ("superfloppy", (0, 36, bytes(4)), "bad_bpb"),
    "root cluster outside": ("superfloppy", (0, 44, struct.pack("<I", 0x0FFFFFF0)), "bad_bpb"),
    "no boot signature": ("superfloppy", (0, 510, bytes(2)), "bad_bpb"),
    "block 0 erased": ("superfloppy", (0, 0, bytes(512)), "no_volume"),
    "partition: 0 blocks per cluster": ("partitioned", (0, 13, b"\x00"), "bad_bpb"),
    "partition: larger than its MBR entry": ("partitioned", (0, 32, struct.pack("<I", VOLUME_KIB * 2 + 1)), "bad_bpb"),
    "partition: no boot sector": ("partitioned", (0, 0, bytes(512)), "bad_bpb"),
    "MBR: exFAT/NTFS partition type": ("partitioned", ("mbr", 446 + 4, b"\x07"), "not_fat32"),
}


@pytest.mark.parametrize("case", sorted(CORRUPTIONS))
def test_corrupt_boot_sector_is_refused_at_mount(tool, tmp_path, case):
    kind, (block, offset, data), expect = CORRUPTIONS[case]
    image = make_superfloppy(tmp_path) if kind == "superfloppy" else make_partitioned(tmp_path)
    patch(image, 0 if block == "mbr" else image.offset_blocks + block, offset, data)
    before = image.digest()
    refused = storage(tool, image, "ls", ok=False)
    assert (refused["rc"], refused["status"], refused["card_blocks_written"]) == (1, expect, 0)
    assert image.digest() == before


def test_fat16_volume_is_refused(tool, tmp_path):
    path = tmp_path / "fat16.img"
    _mkfs(path, "-C", fat_bits=16)
    refused = storage(tool, Image(path, 0, "sdhc"), "ls", ok=False)
    assert (refused["rc"], refused["status"]) == (1, "not_fat32")


def test_root_directory_grows_past_its_first_cluster(tool, tmp_path):
    image = make_superfloppy(tmp_path, 1)  # 512-byte clusters: 16 entries each
    free = storage(tool, image, "free")["free_clusters"]
    names = [f"LOG{i:05d}.BIN" for i in range(40)]
    for name in names:
        storage(tool, image, "create", name, 3)
    out = fsck(image)
    assert sorted(mdir(image)) == names
    assert fsck_free_clusters(out) == free - 40 * 3 - 2  # two more directory clusters
    for name in names:
        storage(tool, image, "delete", name)
    out = fsck(image)
    assert mdir(image) == {}
    assert fsck_free_clusters(out) == free - 2  # a directory keeps its clusters


def test_partitioned_image_mbr_is_found(tool, partitioned):
    info = storage(tool, partitioned, "info")
    assert info["volume_block"] == MBR_OFFSET_BLOCKS
    assert info["fat_block"] == MBR_OFFSET_BLOCKS + 32
    assert info["card_blocks"] == MBR_OFFSET_BLOCKS + VOLUME_KIB * 2
