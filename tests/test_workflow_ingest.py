"""ingest_run provenance: the SHA-256 of every file read (hashed while the reader parses)."""

import hashlib
from pathlib import Path

import numpy as np
import pytest

from metro import metrology, workflows
from metro.metrology import TargetTable, write_points_csv, write_points_per_epoch

REPO = Path(__file__).resolve().parent.parent
LAYOUT = REPO / "sample_data" / "layouts" / "default.toml"
IDS = ["B1", "B2", "B3", "P1"]


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _table(rng, n_frames=6) -> TargetTable:
    xyz = rng.normal(size=(n_frames, len(IDS), 3)) * 300.0 + np.array([0.0, 0.0, 2500.0])
    return TargetTable.from_arrays(np.arange(n_frames), np.arange(n_frames) * 0.01, IDS, xyz)


def _sources(campaign: Path) -> list[dict]:
    return metrology.Campaign(campaign).read_run("r").attrs["provenance"]["sources"]


def test_points_file_and_layout_are_recorded_with_their_sha256(tmp_path, rng):
    csv = write_points_csv(_table(rng), tmp_path / "run.csv")
    campaign = tmp_path / "c.h5"
    workflows.ingest_run(campaign, [csv], "r", files=workflows.RunFiles(layout=LAYOUT))
    assert _sources(campaign) == [{"path": str(csv), "sha256": _sha(Path(csv))},
                                  {"path": str(LAYOUT), "sha256": _sha(LAYOUT), "role": "layout"}]


def test_directory_of_epoch_files_records_each_file(tmp_path, rng):
    folder = tmp_path / "epochs"
    write_points_per_epoch(_table(rng), folder)
    campaign = tmp_path / "c.h5"
    workflows.ingest_run(campaign, folder, "r")
    sources = _sources(campaign)
    files = sorted(p for p in folder.iterdir() if p.is_file())
    assert len(sources) == len(files) > 1
    assert {s["path"]: s["sha256"] for s in sources} == {str(p): _sha(p) for p in files}


def test_failed_read_raises_its_error_and_writes_nothing(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("Frame,Time [s],Point ID,X [mm],Y [mm],Z [mm]\n0,0,B1,1,2\n", encoding="utf-8")
    campaign = tmp_path / "c.h5"
    with pytest.raises(metrology.IngestError, match="bad.csv: line 2"):
        workflows.ingest_run(campaign, [bad], "r")
    assert not campaign.exists()


def test_file_appended_to_while_read_is_refused_by_name(tmp_path, rng, monkeypatch):
    """A logger appends between the parse and the hash: refused, never a prefix with another hash."""
    csv = Path(write_points_csv(_table(rng), tmp_path / "run.csv"))
    campaign = tmp_path / "c.h5"
    read = metrology.read_targets

    def read_then_append(*args, **kwargs):
        table = read(*args, **kwargs)
        with open(csv, "a", encoding="utf-8") as handle:
            handle.write("6,0.06,B1,1.0,2.0,3.0\n")
        return table

    monkeypatch.setattr(metrology, "read_targets", read_then_append)
    with pytest.raises(metrology.IngestError, match=r"run.csv: the file changed while it was read "
                                                    r"\(\d+ -> \d+ bytes\); nothing stored"):
        workflows.ingest_run(campaign, [csv], "r")
    assert not campaign.exists()


@pytest.mark.parametrize(("change", "match"), [
    (lambda p: p.write_bytes(p.read_bytes() + b"more"),
     r"a.txt: the file changed while it was read \(3 -> 7 "),
    (lambda p: p.write_bytes(b"xyz"), r"a.txt: the file changed while it was read \(modified\)"),
])
def test_background_hash_refuses_a_file_changed_after_submission(tmp_path, change, match):
    import os

    # private on purpose: the hashing thread's error handling, which ingest reaches only when a file
    # vanishes mid-read
    from metro.workflows._provenance import BackgroundHashes

    path = tmp_path / "a.txt"
    path.write_bytes(b"abc")
    os.utime(path, ns=(1_000_000_000, 1_000_000_000))
    with BackgroundHashes([path]) as hashes:
        change(path)
        with pytest.raises(metrology.IngestError, match=match):
            hashes.get(path)
    with BackgroundHashes([path]) as hashes:
        assert hashes.get(path) == _sha(path)  # unchanged: the hash of the parsed bytes


def test_hashing_a_file_cut_short_meanwhile_never_kills_the_process(tmp_path):
    """A recorder rewriting an export while it is hashed: a memory-mapped hash died with SIGBUS."""
    import threading

    from metro.core import file_sha256

    path = tmp_path / "export.bin"
    content = bytes(range(256)) * (16 << 12)                   # 16 MiB
    path.write_bytes(content)
    stop = threading.Event()

    def rewrite() -> None:
        while not stop.is_set():
            with open(path, "r+b") as handle:
                handle.truncate(1024)                          # cut short ...
                handle.seek(0, 2)
                handle.write(content[1024:])                   # ... and written again

    writer = threading.Thread(target=rewrite)
    writer.start()
    try:
        digests = {file_sha256(path) for _ in range(20)}      # would die here with a memory map
    finally:
        stop.set()
        writer.join()
    assert all(len(d) == 64 for d in digests)
    assert file_sha256(path) == _sha(path)
