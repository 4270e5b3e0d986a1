"""Bad input, proven with property-based fuzzing (Hypothesis) and one regression test per class found.

Every reader, given a mutated file, returns a valid object or raises the project's error type with
a one-line message naming the file; every command, given bad options or damaged inputs, exits 0 or 2
without a traceback and touches nothing outside its output folder. ``make fuzz`` runs the same
properties with ``CONTACTBENCH_FUZZ_EXAMPLES`` (10,000 by default there) examples each (a twentieth of
that for the two properties that run a whole command per example).
"""

from __future__ import annotations

import contextlib
import gzip
import json
import os
import shutil
import signal
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import FREE_MOTION, trial_csv
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from contactbench.compare.cli import app
from contactbench.data.errors import ContactbenchError

EXAMPLES = int(os.environ.get("CONTACTBENCH_FUZZ_EXAMPLES", "25"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                       HealthCheck.data_too_large])
#: Properties that run a whole command per example (a report rebuild takes a fraction of a second) get fewer.
SLOW = settings(FUZZ, max_examples=max(25, EXAMPLES // 20))
#: A whole command on a copied run folder, or a bag written and read, per example: fewer still in the test suite.
SLOWER = settings(FUZZ, max_examples=max(6, EXAMPLES // 20))
runner = CliRunner()
OUTCOMES: dict[str, dict[str, int]] = {}


def _outcome(kind: str, outcome: str) -> None:
    """Count what each input class led to (written by ``make fuzz`` to CONTACTBENCH_FUZZ_LOG)."""
    counts = OUTCOMES.setdefault(kind, {})
    counts[outcome] = counts.get(outcome, 0) + 1


@pytest.fixture(scope="module", autouse=True)
def outcome_log():
    yield
    target = os.environ.get("CONTACTBENCH_FUZZ_LOG")
    if target:
        Path(target).parent.mkdir(parents=True, exist_ok=True)
        previous = json.loads(Path(target).read_text()) if Path(target).is_file() else {}
        previous.update(OUTCOMES)
        Path(target).write_text(json.dumps(previous, indent=1, sort_keys=True) + "\n")


def _one_line_naming(exc: BaseException, path: Path) -> None:
    message = str(exc)
    assert "\n" not in message, message
    assert str(path) in message or path.name in message, message


# ----------------------------------------------------------------- mutations
@st.composite
def mutated(draw, data: bytes):
    """The bytes of a valid file, damaged: truncated, bits flipped, a run zeroed, or bytes inserted."""
    kind = draw(st.sampled_from(["truncate", "flip", "zero", "insert"]))
    out = bytearray(data)
    if kind == "truncate":
        return bytes(out[:draw(st.integers(0, max(0, len(out) - 1)))])
    position = draw(st.integers(0, max(0, len(out) - 1)))
    if kind == "flip":
        for _ in range(draw(st.integers(1, 8))):
            index = draw(st.integers(0, len(out) - 1))
            out[index] ^= 1 << draw(st.integers(0, 7))
    elif kind == "zero":
        length = draw(st.integers(1, 64))
        out[position:position + length] = bytes(min(length, len(out) - position))
    else:
        out[position:position] = draw(st.binary(min_size=1, max_size=32))
    return bytes(out)


@pytest.fixture(scope="module")
def samples(tmp_path_factory, real_trials):
    """Small valid files of every kind the readers take."""
    from contactbench.data.mcap_io import write_mcap

    root = tmp_path_factory.mktemp("valid")
    trial = real_trials["a4"].slice(0, 120)
    write_mcap(trial, root / "a4.mcap")
    csv_text = gzip.decompress(trial_csv("a4").read_bytes()).decode().splitlines()
    (root / "a4_labeled_data.csv").write_text("\n".join(csv_text[:80]) + "\n")
    (root / "a4_labeled_data.csv.gz").write_bytes(gzip.compress((root / "a4_labeled_data.csv").read_bytes()))
    gaz = root / "gaz"
    gaz.mkdir()
    for source in FREE_MOTION.glob("*.txt.gz"):
        lines = gzip.decompress(source.read_bytes()).decode().splitlines()[:50]
        (gaz / source.name).write_bytes(gzip.compress(("\n".join(lines) + "\n").encode()))
    return root


def _read_recording(path: Path):
    from contactbench.data.importers import find_sources

    [(source, reader)] = find_sources([path])
    return reader(source)


@pytest.mark.parametrize("name", ["a4.mcap", "a4_labeled_data.csv", "a4_labeled_data.csv.gz"])
def test_readers_survive_damaged_files(samples, tmp_path_factory, name):
    data = (samples / name).read_bytes()
    folder = tmp_path_factory.mktemp("damaged")

    @FUZZ
    @given(damaged=mutated(data))
    def check(damaged):
        path = folder / name
        path.write_bytes(damaged)
        try:
            recordings = _read_recording(path)
        except ContactbenchError as exc:
            _one_line_naming(exc, path)
            _outcome(name.replace("a4", "damaged "), "clean error")
        else:
            assert all(r.n_samples >= 2 for r in recordings)
            if name.endswith(".mcap"):  # checked by CRCs and digests: the signals that read are the written ones
                original = _read_recording(samples / name)[0]
                for field in ("t", "q", "dq", "tau_J", "tau_ext", "contact"):
                    if getattr(recordings[0], field) is not None:
                        np.testing.assert_array_equal(getattr(recordings[0], field), getattr(original, field))
            _outcome(name.replace("a4", "damaged "), "read as a valid recording")

    check()


def test_gaz_reader_survives_damaged_logs(samples, tmp_path_factory):
    files = sorted((samples / "gaz").iterdir())
    folder = tmp_path_factory.mktemp("gaz")

    @FUZZ
    @given(which=st.integers(0, len(files) - 1), data=st.data())
    def check(which, data):
        target = folder / "log"
        shutil.rmtree(target, ignore_errors=True)
        shutil.copytree(samples / "gaz", target)
        damaged = data.draw(mutated(files[which].read_bytes()))
        (target / files[which].name).write_bytes(damaged)
        try:
            _read_recording(target)
            _outcome("damaged Gaz log", "read as a valid recording")
        except ContactbenchError as exc:
            assert "\n" not in str(exc) and "log" in str(exc)
            _outcome("damaged Gaz log", "clean error")

    check()


@st.composite
def meta_values(draw):
    """Recording metadata with one field of a wrong type or an extreme value."""
    meta = {"name": "a4", "robot": "panda", "urdf": None, "hand": True, "payload_kg": 0.0, "pose": "1",
            "source": "x", "trial": "a4", "seed": None, "fs": 200.0, "extra": {}}
    field = draw(st.sampled_from(sorted(meta) + ["start_time_ns", "joint_names"]))
    value = draw(st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70), st.floats(allow_nan=True),
                           st.text(max_size=20), st.lists(st.integers(), max_size=3),
                           st.dictionaries(st.text(max_size=3), st.integers(), max_size=2)))
    if field in ("start_time_ns", "joint_names"):
        meta["extra"] = {field: value}
    else:
        meta[field] = value
    return meta


def test_mcap_metadata_of_any_shape_is_checked(samples, tmp_path_factory):
    from mcap.reader import make_reader
    from mcap.writer import Writer

    folder = tmp_path_factory.mktemp("meta")
    with open(samples / "a4.mcap", "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        messages = list(reader.iter_messages())
        stored = next(m for m in reader.iter_metadata() if m.name == "contactbench").metadata

    @FUZZ
    @given(meta=meta_values())
    def check(meta):
        path = folder / "x.mcap"
        with open(path, "wb") as stream:
            writer = Writer(stream)
            writer.start(profile="ros2", library="fuzz")
            for schema in summary.schemas.values():
                writer.register_schema(name=schema.name, encoding=schema.encoding, data=schema.data)
            ids = {}
            for cid, channel in summary.channels.items():
                ids[cid] = writer.register_channel(topic=channel.topic, message_encoding=channel.message_encoding,
                                                   schema_id=channel.schema_id, metadata=channel.metadata)
            for schema, channel, message in messages:
                writer.add_message(ids[channel.id], message.log_time, message.data, message.publish_time)
            # without its digest, as another tool would write it: the fields themselves must be checked
            kept = {k: v for k, v in stored.items() if k != "meta_sha256"}
            writer.add_metadata("contactbench", {**kept, "meta": json.dumps(meta)})
            writer.finish()
        try:
            [recording] = _read_recording(path)
        except ContactbenchError as exc:
            _one_line_naming(exc, path)
            _outcome("MCAP metadata of wrong types / extreme values", "clean error")
        else:
            assert isinstance(recording.name, str) and (recording.meta.fs is None or recording.meta.fs > 0)
            _outcome("MCAP metadata of wrong types / extreme values", "read as a valid recording")

    check()


@st.composite
def index_documents(draw):
    entry = {"file": "a4.mcap", "name": "a4", "robot": "panda", "pose": "1", "trial": "a4", "source": "x",
             "n_samples": 120, "duration_s": 0.6, "fs": 200.0, "labels": {"labelled": True}}
    field = draw(st.sampled_from(sorted(entry)))
    entry[field] = draw(st.one_of(
        st.sampled_from(["../a4.mcap", "/etc/passwd", "a4.mcap", "", "sub/../../x.mcap", "\x1b[31mred"]),
        st.integers(), st.none(), st.floats(allow_nan=True), st.lists(st.integers(), max_size=2)))
    recordings = [entry] * draw(st.integers(1, 2))  # twice: a duplicate name
    return {"format": "contactbench-dataset", "version": 1, "recordings": recordings}


def test_dataset_index_never_escapes_its_folder(samples, tmp_path_factory):
    from contactbench.data.dataset import Dataset

    folder = tmp_path_factory.mktemp("index")
    shutil.copy(samples / "a4.mcap", folder / "a4.mcap")

    @FUZZ
    @given(document=index_documents())
    def check(document):
        (folder / "dataset.json").write_text(json.dumps(document))
        try:
            dataset = Dataset.open(folder)
        except ContactbenchError as exc:
            _one_line_naming(exc, folder / "dataset.json")
            _outcome("dataset.json: path-like names, wrong types, duplicates", "clean error")
        else:
            _outcome("dataset.json: path-like names, wrong types, duplicates", "opened, every path inside")
            for entry in dataset.entries:
                assert dataset.path(entry).resolve().is_relative_to(folder.resolve())
            assert len({e.name for e in dataset.entries}) == len(dataset.entries)

    check()


@given(text=st.text(max_size=300))
@FUZZ
def test_protocol_files_of_any_text(tmp_path_factory, text):
    from contactbench.compare.protocols import load_protocol

    path = tmp_path_factory.mktemp("protocol") / "p.toml"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    try:
        load_protocol(str(path))
        _outcome("protocol TOML of any text", "read as a valid protocol")
    except ContactbenchError as exc:
        _one_line_naming(exc, path)
        _outcome("protocol TOML of any text", "clean error")


@pytest.fixture(scope="module")
def fitted_network(gesture_contract_data):
    """One small trained network (one epoch) for the checkpoint properties."""
    from contactbench.compare import registry

    train, _ = gesture_contract_data
    return registry.make("rt2dcnn", max_epochs=1, hop=4).fit(train)


def test_checkpoint_with_flipped_bits_is_refused(tmp_path, fitted_network):
    from contactbench.learned.checkpoint import load_checkpoint, save_checkpoint

    detector = fitted_network
    path = save_checkpoint(detector, tmp_path / "m.pt")
    original = path.read_bytes()
    import struct

    with zipfile.ZipFile(path) as archive:
        data_entry = max((i for i in archive.infolist() if "/data/" in i.filename), key=lambda i: i.file_size)
    name_length, extra_length = struct.unpack(
        "<HH", original[data_entry.header_offset + 26 : data_entry.header_offset + 30]
    )
    offset = data_entry.header_offset + 30 + name_length + extra_length  # the stored tensor bytes start here
    damaged = bytearray(original)
    damaged[offset + 17] ^= 0x10  # a weight changes, the zip CRC is not checked by torch
    (tmp_path / "bad.pt").write_bytes(bytes(damaged))
    with pytest.raises(ContactbenchError, match="SHA-256|not a loadable") as caught:
        load_checkpoint(tmp_path / "bad.pt")
    _one_line_naming(caught.value, tmp_path / "bad.pt")

    @FUZZ
    @given(damaged=mutated(original))
    def check(damaged):
        (tmp_path / "fuzz.pt").write_bytes(damaged)
        try:
            loaded = load_checkpoint(tmp_path / "fuzz.pt")
        except ContactbenchError as exc:
            _one_line_naming(exc, tmp_path / "fuzz.pt")
            _outcome("damaged checkpoint", "clean error")
        else:  # it loaded: then the weights are the saved ones
            _outcome("damaged checkpoint", "loaded, weights unchanged")
            import torch

            for key, value in detector.network_.state_dict().items():
                assert torch.equal(loaded.network_.state_dict()[key], value)

    check()


# --------------------------------------------------------------------- CLI
BAD_OPTIONS = [
    ["score", "momentum", "--param", "threshold_scale=abc"],
    ["score", "momentum", "--param", "estimator__gain=abc"],
    ["score", "momentum", "--param", "release=2"],
    ["score", "momentum", "--param", "dwell=0"],
    ["score", "momentum", "--param", "rule__thresholds=[1,2]"],
    ["score", "momentum", "--param", "payload_kg=abc"],
    ["score", "momentum", "--param", "threshold_scale=Infinity"],
    ["score", "momentum", "--param", "estimator__gain=NaN"],
    ["score", "momentum", "--param", "estimator__gain=-5"],
    ["score", "momentum", "--allowable-delay", "nan"],
    ["score", "momentum", "--allowable-delay", "-1"],
    ["tune", "momentum", "--out", "{out}/t.toml", "--target-far", "-1"],
    ["tune", "momentum", "--out", "{out}/t.toml", "--target-far", "nan"],
    ["tune", "momentum", "--out", "{out}/t.toml", "--target-far", "101"],
    ["run", "--jobs", "0"],
    ["run", "--jobs", "-1"],
    ["run", "--max-epochs", "-1"],
    ["simulate", "--recordings-per-gesture", "0", "-o", "{out}/s"],
    ["simulate", "--touches-per-recording", "-3", "-o", "{out}/s"],
    ["import", "{out}/missing.csv", "--out", "{out}/d"],
    ["inspect", "{out}"],
    ["report", "{out}"],
    ["score", "no-such-detector"],
    ["list", "--params", "nope"],
    ["run", "--protocol", "nope"],
    ["fit", "momentum", "--train", "{out}/none", "--out", "{out}/m.json"],
    ["import", "{data}", "--out", "{data}/a4.mcap"],
]


@pytest.fixture(scope="module")
def small_data(samples, tmp_path_factory):
    folder = tmp_path_factory.mktemp("small")
    result = runner.invoke(app, ["import", str(samples / "a4.mcap"), "--out", str(folder / "data")])
    assert result.exit_code == 0, result.output
    return folder / "data"


@pytest.fixture(scope="module")
def test_folder(small_data):
    """A second dataset folder: the same trial as ``t4``, so that --train and --test folders differ."""
    import dataclasses

    from contactbench.data.mcap_io import read_mcap, write_mcap

    folder = small_data.parent / "test"
    if not folder.exists():
        shutil.copytree(small_data, folder)
        index = json.loads((folder / "dataset.json").read_text())
        recording = read_mcap(folder / "a4.mcap")  # renamed in the file too: an index entry must match its file
        write_mcap(recording.replace(meta=dataclasses.replace(recording.meta, name="t4")), folder / "t4.mcap")
        (folder / "a4.mcap").unlink()
        index["recordings"][0].update(name="t4", file="t4.mcap")
        (folder / "dataset.json").write_text(json.dumps(index))
    return folder


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p): (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*") if p.is_file()}


@pytest.mark.parametrize("args", BAD_OPTIONS, ids=[" ".join(a[:3]) for a in BAD_OPTIONS])
def test_bad_command_lines_are_one_clean_line(args, tmp_path, small_data):
    args = [a.format(out=tmp_path, data=small_data) for a in args]
    if args[0] in ("score", "tune") and "--data" not in args:
        args += ["--data", str(small_data)] if args[0] == "score" else ["--data", str(small_data)]
    before = _snapshot(small_data)
    result = runner.invoke(app, args)
    assert result.exit_code == 2, (args, result.exit_code, result.output)
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert lines and lines[-1].startswith(("compare: error:", "Usage:", "Error", "╭", "│", "╰", "Try")), result.output
    assert "Traceback" not in result.output
    assert _snapshot(small_data) == before
    _outcome("bad command lines", "clean error, exit 2")


def test_recording_names_cannot_write_outside_out(tmp_path, samples):
    """A name of ``../../victim`` in the MCAP metadata (the hole that was found) stays inside --out."""
    from contactbench.data.mcap_io import read_mcap, write_mcap

    victim = tmp_path / "victim.mcap"
    victim.write_bytes(b"precious")
    source = read_mcap(samples / "a4.mcap")
    for name in ("../../victim", str(tmp_path / "victim"), "\x1b[31mred\x1b[0m", "a/b\\c"):
        evil = source.replace(meta=source.meta.__class__(**{**source.meta.to_dict(), "name": name}))
        write_mcap(evil, tmp_path / "evil.mcap", force=True)
        out = tmp_path / "out" / "deep"
        result = runner.invoke(app, ["import", str(tmp_path / "evil.mcap"), "--out", str(out), "--force"])
        assert result.exit_code == 0, result.output
        written = [p for p in tmp_path.rglob("*.mcap") if p.parent == out]
        assert all(p.resolve().is_relative_to(out.resolve()) for p in written)
        assert all(c.isprintable() for p in written for c in p.name)
    assert victim.read_bytes() == b"precious"


def test_run_json_job_keys_cannot_pull_files_from_outside(tmp_path):
    (tmp_path / "outside.json").write_text("{}")
    run_dir = tmp_path / "run"
    (run_dir / "jobs").mkdir(parents=True)
    (run_dir / "run.json").write_text(json.dumps({"detectors": [], "protocol": "exp2", "data": "", "out": "",
                                                  "jobs": ["../../outside"]}))
    result = runner.invoke(app, ["report", str(run_dir)])
    assert result.exit_code == 2 and "not a job key" in result.output


def test_a_truncated_decode_cache_is_rebuilt(samples, tmp_path):
    from contactbench.data.cache import decoded_path
    from contactbench.data.mcap_io import read_mcap

    path = tmp_path / "a4.mcap"
    shutil.copy(samples / "a4.mcap", path)
    first = read_mcap(path)
    cache = decoded_path(path)
    cache.write_bytes(cache.read_bytes()[:100])
    again = read_mcap(path)
    np.testing.assert_array_equal(again.tau_J, first.tau_J)


def test_run_refuses_a_folder_of_other_files_and_a_second_concurrent_run(tmp_path, small_data):
    from contactbench.compare.harness import LOCK, RunConfig, RunLock, run

    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "report.md").write_text("my own notes")
    with pytest.raises(ContactbenchError, match="not a contactbench run"):
        run(RunConfig(detectors=["momentum"], protocol="exp2", data=str(small_data), out=str(mine)))
    assert (mine / "report.md").read_text() == "my own notes"
    busy = tmp_path / "busy"
    busy.mkdir()
    config = RunConfig(detectors=["momentum"], protocol="exp2", data=str(small_data), out=str(busy))
    with RunLock(busy):
        with pytest.raises(ContactbenchError, match="another compare run"):
            run(config)
    (busy / LOCK).write_text("999999999")  # a lock left by a killed run is taken over
    with RunLock(busy):
        assert (busy / LOCK).read_text() == str(os.getpid())


def test_duplicate_names_in_an_index_are_refused(tmp_path, small_data):
    from contactbench.data.dataset import Dataset

    shutil.copytree(small_data, tmp_path / "d")
    index = json.loads((tmp_path / "d" / "dataset.json").read_text())
    index["recordings"] = index["recordings"] * 2
    (tmp_path / "d" / "dataset.json").write_text(json.dumps(index))
    with pytest.raises(ContactbenchError, match="appears twice"):
        Dataset.open(tmp_path / "d")


def test_a_file_left_pending_by_a_killed_import_is_rewritten_by_the_next(tmp_path):
    from contactbench.data.dataset import Dataset, import_sources

    out = tmp_path / "data"
    import_sources([trial_csv("a4")], out)
    index = json.loads((out / "dataset.json").read_text())
    (out / "a5.mcap").write_bytes(b"half a file")  # what a kill during the write of a5 leaves
    (out / "dataset.json").write_text(json.dumps({**index, "pending": ["a5.mcap"]}))
    assert Dataset.open(out).pending == ["a5.mcap"]
    (out / "b6.mcap").write_bytes(b"someone's file")  # not pending: still never overwritten
    with pytest.raises(ContactbenchError, match="b6.mcap: already exists"):
        import_sources([trial_csv("b6")], out)
    dataset = import_sources([trial_csv("a5")], out)
    assert [entry.name for entry in dataset.entries] == ["a4", "a5"] and not dataset.pending
    assert Dataset.open(out).load("a5").n_samples == dataset.entry("a5").n_samples
    for bad in (["../x.mcap"], "a5.mcap", [3], ["notes.txt"]):
        (out / "dataset.json").write_text(json.dumps({**index, "pending": bad}))
        with pytest.raises(ContactbenchError, match="'pending'"):
            Dataset.open(out)


def test_report_markdown_escapes_html(tmp_path):
    from contactbench.compare.rendering import escape_md

    assert escape_md("<script>alert(1)</script>|x") == "&lt;script&gt;alert(1)&lt;/script&gt;&#124;x"


# ------------------------------------------------------------- kill and resume
def _kill_after(args: list[str], delay: float) -> None:
    """Run a command in its own process and SIGKILL it after ``delay`` seconds (if still running)."""
    import signal
    import subprocess
    import sys
    import time

    process = subprocess.Popen([sys.executable, "-m", "contactbench.compare.cli", *args],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(delay)
    if process.poll() is None:
        process.send_signal(signal.SIGKILL)
    process.wait()


@pytest.mark.parametrize("delay", [0.8, 1.6, 2.4, 3.2])
def test_sigkill_during_import_leaves_old_or_complete_state(tmp_path, delay):
    from contactbench.data.dataset import Dataset, import_sources
    from contactbench.data.mcap_io import read_mcap

    out = tmp_path / "data"
    _kill_after(["import", *(str(trial_csv(n)) for n in ("a4", "a5", "b6", "b8", "c2")), "--out", str(out)], delay)
    if (out / "dataset.json").is_file():
        dataset = Dataset.open(out)  # a true index: every file it names is complete
        for entry in dataset.entries:
            assert read_mcap(dataset.path(entry), cache=False).n_samples == entry.n_samples
        named = {entry.file for entry in dataset.entries} | set(dataset.pending)
        assert {p.name for p in out.glob("*.mcap")} <= named  # no file the index does not know
        if not dataset.entries:  # killed before its first recording completed: the same import simply runs again
            rerun = import_sources([trial_csv(n) for n in ("a4", "a5", "b6", "b8", "c2")], out)
            assert len(rerun.entries) == 5 and not rerun.pending
    leftovers = [p.name for p in tmp_path.rglob("*") if p.is_file() and ".tmp" in p.name]
    assert not leftovers or all(p.startswith(".") for p in leftovers)


@pytest.mark.parametrize("delay", [1.0, 2.5, 4.0])
def test_sigkill_during_run_then_rerun_gives_the_full_report(tmp_path, small_data, test_folder, delay):
    out = tmp_path / "run"
    args = ["run", "-d", "momentum", "-d", "franka-threshold", "-d", "direct", "--train", str(small_data),
            "--test", str(test_folder), "--out", str(out)]
    _kill_after(args, delay)
    if (out / "run.json").is_file():  # finished before the kill: complete
        assert (out / "report.md").is_file()
    result = runner.invoke(app, args)  # a stale lock of the killed run is taken over; the cache resumes
    assert result.exit_code == 0, result.output
    report = (out / "report.md").read_text()
    assert all(f"| {name} |" in report for name in ("momentum", "franka-threshold", "direct"))


def _csv_with(samples: Path, tmp: Path, edit) -> Path:
    lines = (samples / "a4_labeled_data.csv").read_text().splitlines()
    path = tmp / "a4_labeled_data.csv"
    path.write_text("\n".join(edit(lines)) + "\n")
    return path


@pytest.mark.parametrize("case", ["damaged gzip", "empty Gaz file", "CSV time beyond 2^31 s", "non-UTF-8 index",
                                  "deeply nested index", "non-UTF-8 protocol", "deeply nested protocol"])
def test_damaged_file_classes_found_by_the_fuzzer(samples, tmp_path, case):
    """One small hand-made input per class of damaged file that once crashed a reader."""
    from contactbench.compare.protocols import load_protocol
    from contactbench.data.dataset import Dataset

    if case == "damaged gzip":
        data = bytearray((samples / "a4_labeled_data.csv.gz").read_bytes())
        data[len(data) // 2] ^= 0xFF
        path = tmp_path / "a4_labeled_data.csv.gz"
        path.write_bytes(bytes(data))
        read = lambda: _read_recording(path)  # noqa: E731
    elif case == "empty Gaz file":
        path = tmp_path / "gaz"
        shutil.copytree(samples / "gaz", path)
        (path / "exciting_traj_time.txt.gz").write_bytes(gzip.compress(b""))
        read = lambda: _read_recording(path)  # noqa: E731
    elif case == "CSV time beyond 2^31 s":
        def edit(lines):
            fields = lines[1].split(",")
            fields[1] = "3e9"
            return [lines[0], ",".join(fields), *lines[2:]]
        path = _csv_with(samples, tmp_path, edit)
        read = lambda: _read_recording(path)  # noqa: E731
    elif case in ("non-UTF-8 index", "deeply nested index"):
        path = tmp_path / "dataset.json"
        path.write_bytes(b"\xff\xfe{" if case.startswith("non") else b"[" * 100_000 + b"]" * 100_000)
        read = lambda: Dataset.open(tmp_path)  # noqa: E731
    else:
        path = tmp_path / "p.toml"
        path.write_bytes(b"name = \"\xff\"" if case.startswith("non") else b"a = " + b"[" * 100_000 + b"]" * 100_000)
        read = lambda: load_protocol(str(path))  # noqa: E731
    with pytest.raises(ContactbenchError) as caught:
        read()
    _one_line_naming(caught.value, path)


@st.composite
def option_values(draw):
    """A command and one of its numeric or path options with a hostile value."""
    command, option = draw(st.sampled_from([
        ("score", "--allowable-delay"), ("tune", "--target-far"), ("tune", "--allowable-delay"), ("run", "--jobs"),
        ("run", "--max-epochs"), ("run", "--target-far"), ("simulate", "--recordings-per-gesture"),
        ("simulate", "--touches-per-recording"), ("simulate", "--free-motion"), ("simulate", "--fs"),
        ("import", "--max-gap"), ("import", "--rate"), ("import", "--payload"), ("score", "--param"),
        ("run", "--seeds"), ("simulate", "--jobs"), ("identify", "--validate"), ("identify", "--cutoff"),
        ("identify", "--max-samples"),
    ]))
    value = draw(st.one_of(
        st.sampled_from(["nan", "inf", "-inf", "-1", "0", "1e400", "abc", "", "101", "-0.0", "\u00b2", "\u0661",
                         "9" * 5000, "100000", "0,,1", "1,1", "1e308"]),
        st.integers(-10**6, 0).map(str), st.text(alphabet="0123456789.-e+naifNA", min_size=1, max_size=8)))
    if option == "--param":
        value = draw(st.sampled_from(["threshold_scale", "estimator__gain", "release", "dwell", "rule__k",
                                      "payload_kg", "bias_window"])) + "=" + value
    return command, option, value


def test_hostile_option_values_never_crash(tmp_path_factory, small_data):
    folder = tmp_path_factory.mktemp("cli")

    @SLOW
    @given(case=option_values())
    def check(case):
        command, option, value = case
        out = folder / "out"
        shutil.rmtree(out, ignore_errors=True)
        args = {"score": ["score", "momentum", "--leave-one-out", "--data", str(small_data)],
                "tune": ["tune", "momentum", "--data", str(small_data), "--out", str(out / "t.toml")],
                "run": ["run", "-d", "nope", "--protocol", str(folder / "missing.toml")],
                "simulate": ["simulate", "-o", str(out / "sim"), "--poses", "9"],
                "import": ["import", str(small_data / "missing.mcap"), "--out", str(out / "d")],
                "identify": ["identify", str(small_data / "missing"), "--out", str(out / "i.json")]}[command]
        before = _snapshot(small_data)
        result = runner.invoke(app, [*args, f"{option}={value}" if value.startswith("-") else option,
                                     *([] if value.startswith("-") else [value])])
        assert result.exit_code in (0, 2), (case, result.exit_code, result.output)
        assert result.exception is None or isinstance(result.exception, SystemExit), (case, repr(result.exception))
        assert "Traceback" not in result.output
        assert _snapshot(small_data) == before
        outside = [p for p in folder.rglob("*") if p.is_file() and not p.resolve().is_relative_to(out.resolve())]
        assert not outside, outside
        _outcome("hostile option values", "clean error, exit 2" if result.exit_code == 2 else "accepted, exit 0")

    check()


def test_damaged_job_results_are_recomputed_or_reported(tmp_path_factory, small_data, test_folder):
    """A run folder whose cached job files are damaged: `compare report` reports, `compare run` recomputes."""
    from contactbench.compare.harness import RunConfig, run

    folder = tmp_path_factory.mktemp("runs")
    out = folder / "run"
    config = RunConfig(detectors=["franka-threshold"], protocol="user-split", data=str(small_data), out=str(out),
                       train=[str(small_data)], test=[str(test_folder)])
    run(config)
    [job] = list((out / "jobs").glob("*.json"))
    valid = job.read_bytes()

    @SLOW
    @given(damaged=mutated(valid))
    def check(damaged):
        job.write_bytes(damaged)
        result = runner.invoke(app, ["report", str(out)])
        assert result.exit_code in (0, 2) and "Traceback" not in result.output, result.output
        _outcome("damaged job result in a run folder", "clean error" if result.exit_code == 2 else "report rebuilt")

    check()
    job.write_bytes(valid)


@pytest.mark.parametrize("delay", [0.5, 1.5])
def test_sigkill_during_simulate_and_report_leaves_old_or_complete_state(tmp_path, delay):
    from contactbench.data.dataset import Dataset

    out = tmp_path / "sim"
    _kill_after(["simulate", "-o", str(out), "--poses", "1", "--recordings-per-gesture", "1",
                 "--touches-per-recording", "2", "--free-motion", "0", "--jobs", "1"], delay)
    if out.exists():  # generated in a staging folder and renamed: complete, or not there at all
        assert len(Dataset.open(out)) == 3
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".sim.")] or not out.exists()


def test_names_from_files_never_name_outputs_outside_the_folder(tmp_path, samples, real_trials):
    """A recording named ``../../x`` inside its MCAP (not through import) and a fold named ``../../y``
    in a protocol file: `detect` and `run --save-models` still write inside their folders."""
    from contactbench.data.mcap_io import read_mcap, write_mcap

    source = read_mcap(samples / "a4.mcap")
    evil = source.replace(meta=source.meta.__class__(**{**source.meta.to_dict(), "name": "../../x"}))
    write_mcap(evil, tmp_path / "evil.mcap")
    out = tmp_path / "a" / "b" / "out"
    train = tmp_path / "train"
    runner.invoke(app, ["import", str(trial_csv("b6")), "--out", str(train)])
    result = runner.invoke(app, ["detect", "momentum", "--train", str(train), "--data", str(tmp_path / "evil.mcap"),
                                 "--out", str(out), "--no-tables"])
    assert result.exit_code == 0, result.output
    assert not (tmp_path / "a" / "x.mcap").exists() and [p.name for p in out.iterdir()] == ["_.._x.mcap"]
    protocol = tmp_path / "p.toml"
    protocol.write_text('[[fold]]\nname = "../../y"\ntrain = { name = ["b6"] }\ntest = { name = ["a4"] }\n')
    runner.invoke(app, ["import", str(trial_csv("a4")), "--out", str(train)])
    run_dir = tmp_path / "c" / "d" / "run"
    result = runner.invoke(app, ["run", "-d", "franka-threshold", "--protocol", str(protocol), "--data", str(train),
                                 "--out", str(run_dir), "--save-models", "--no-tune"])
    assert result.exit_code == 0, result.output
    assert [p.name for p in (run_dir / "models").iterdir()] == ["franka-threshold--_.._y.json"]
    assert not (tmp_path / "c" / "y.json").exists()


def test_a_changed_metadata_record_is_refused(samples, tmp_path):
    """The metadata record carries no CRC: its SHA-256 catches an edit that still parses (pose 1 -> 3)."""
    from contactbench.data.mcap_io import read_mcap

    data = (samples / "a4.mcap").read_bytes()
    assert b'"name": "a4"' in data  # the metadata record is stored as plain text
    (tmp_path / "x.mcap").write_bytes(data.replace(b'"name": "a4"', b'"name": "a6"', 1))
    with pytest.raises(ContactbenchError, match="SHA-256") as caught:
        read_mcap(tmp_path / "x.mcap", cache=False)
    _one_line_naming(caught.value, tmp_path / "x.mcap")


# ------------------------------------------------ surfaces beyond the readers (issue 20)
# Kept models with their SHA-256 recomputed, checkpoints, protocol TOML, --config, --param JSON, run folders with
# symbolic links, bags with hostile label values and dataset.json type confusion. Each input ends as a clean error
# or is accepted and then used (a model processes a recording, a dataset loads every recording): anything else is
# counted ("crash", "hang", "bad accept", "outside write") before the property fails.
HOSTILE_VALUES = st.one_of(
    st.sampled_from([None, True, False, 0, -1, 1, 2, 7, -3, 2**40, 2**63, 10**30, 0.0, -0.0, 1e-300, 1e308, -1e308,
                     float("nan"), float("inf"), "", "a", "\x1b[31m", "../x", "<U8", "O", [], {}, [1, 2], [[1]],
                     {"array": [1], "dtype": "O"}, {"part": "os:system"}, {"decision_tree": {}}]),
    st.integers(-2**70, 2**70), st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
    st.lists(st.floats(-1e3, 1e3), max_size=9))


@contextlib.contextmanager
def _no_hang(kind: str, seconds: float = 60.0):
    """Fail (counted as a hang) when the body runs longer than ``seconds``."""
    def alarm(*_):
        raise TimeoutError

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    except TimeoutError:
        _outcome(kind, "hang")
        raise AssertionError(f"{kind}: no answer within {seconds} s") from None
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _judge(kind: str, action) -> object:
    """Run ``action``: a ContactbenchError of one line is a clean error; an AssertionError inside is a bad accept;
    any other exception a crash (each counted, the last two failing the property)."""
    try:
        with _no_hang(kind):
            result = action()
    except ContactbenchError as exc:
        assert "\n" not in str(exc), str(exc)
        _outcome(kind, "clean error")
        return None
    except AssertionError:
        _outcome(kind, "bad accept")
        raise
    except Exception:
        _outcome(kind, "crash")
        raise
    _outcome(kind, "accepted valid")
    return result


def _paths(value, prefix=()):
    """Every path (tuple of keys and indices) into a JSON value, the value itself included."""
    yield prefix
    if isinstance(value, dict):
        for key, inner in value.items():
            yield from _paths(inner, (*prefix, key))
    elif isinstance(value, list) and len(value) <= 64:
        for index, inner in enumerate(value):
            yield from _paths(inner, (*prefix, index))


@st.composite
def edited_json(draw, document):
    """A JSON document with one value replaced by a hostile one, deleted, or a list shortened or grown."""
    import copy

    document = copy.deepcopy(document)
    paths = [p for p in _paths(document) if p]
    path = draw(st.sampled_from(paths))
    parent = document
    for key in path[:-1]:
        parent = parent[key]
    key = path[-1]
    action = draw(st.sampled_from(["replace", "replace", "delete", "shorten", "grow"]))
    if action == "delete" and isinstance(parent, dict):
        del parent[key]
    elif action in ("shorten", "grow") and isinstance(parent[key], list) and parent[key]:
        parent[key] = parent[key][:-1] if action == "shorten" else [*parent[key], parent[key][-1]]
    else:
        parent[key] = draw(HOSTILE_VALUES)
    return document


@pytest.fixture(scope="module")
def kept_models(tmp_path_factory, gesture_contract_data):
    from contactbench.compare import registry
    from contactbench.compare.models import save_model

    train, test = gesture_contract_data
    folder = tmp_path_factory.mktemp("kept")
    documents = {}
    for name in ("momentum-gestures", "franka-threshold"):  # rule, tree and parts; a detector without parts
        path = save_model(name, registry.make(name).fit(train), folder / f"{name}.json")
        documents[name] = json.loads(path.read_text())
    return documents, test.slice(0, 300)


def _resealed(document) -> str:
    import hashlib

    if isinstance(document, dict) and isinstance(document.get("state"), dict):
        document = {**document, "state_sha256": hashlib.sha256(
            json.dumps(document["state"], sort_keys=True).encode()).hexdigest()}
    return json.dumps(document)


def test_kept_json_models_with_a_recomputed_sha(kept_models, tmp_path_factory):
    from contactbench.compare.models import load_model

    documents, recording = kept_models
    folder = tmp_path_factory.mktemp("kept-fuzz")
    kind = "kept JSON model, edited, SHA-256 recomputed"

    @FUZZ
    @given(data=st.data(), name=st.sampled_from(sorted(documents)))
    def check(data, name):
        document = data.draw(edited_json(documents[name]))
        path = folder / "m.json"
        path.write_text(_resealed(document))

        def use():
            loaded_name, detector = load_model(path)
            decisions = detector.process(recording)
            assert decisions.contact.shape == (recording.n_samples,)
            assert set(np.unique(decisions.gesture)) <= {-1, 0, 1, 2, 3, 4}  # -1: a detector that does not classify
        _judge(kind, use)

    check()


@pytest.fixture(scope="module")
def kept_checkpoint(tmp_path_factory, gesture_contract_data, fitted_network):
    import torch

    from contactbench.learned.checkpoint import save_checkpoint

    _, test = gesture_contract_data
    path = save_checkpoint(fitted_network, tmp_path_factory.mktemp("ckpt") / "m.pt", name="rt2dcnn")
    return torch.load(path, weights_only=True), test.slice(0, 200)


def test_checkpoints_with_recomputed_digests(kept_checkpoint, tmp_path_factory):
    import copy

    import torch

    from contactbench.learned.checkpoint import load_checkpoint, weights_digest

    content, recording = kept_checkpoint
    folder = tmp_path_factory.mktemp("ckpt-fuzz")
    kind = "checkpoint, edited, digest recomputed"
    tensors = sorted(content["state_dict"])

    @FUZZ
    @given(data=st.data(), field=st.sampled_from(["n_channels", "classes", "binary", "representation", "params",
                                                  "training", "tensor", "tensor", "tensor", "normalisation"]))
    def check(data, field):
        edited = copy.deepcopy(content)
        if field == "tensor":
            key = data.draw(st.sampled_from(tensors))
            how = data.draw(st.sampled_from(["non-tensor", "reshape", "float64", "nan", "drop", "extra", "int"]))
            tensor = edited["state_dict"][key]
            edited["state_dict"].update({
                "non-tensor": {key: data.draw(HOSTILE_VALUES)}, "reshape": {key: tensor.reshape(-1)},
                "float64": {key: tensor.double()}, "nan": {key: tensor.clone().fill_(float("nan"))},
                "extra": {"extra.weight": torch.zeros(2)}, "int": {key: tensor.to(torch.int64)}, "drop": {},
            }[how])
            if how == "drop":
                del edited["state_dict"][key]
        elif field == "params":
            edited["params"][data.draw(st.sampled_from(sorted(edited["params"]) + ["nope"]))] = data.draw(
                HOSTILE_VALUES)
        elif field == "training":
            edited["training"]["detector"] = data.draw(HOSTILE_VALUES)
        else:
            edited[field] = data.draw(HOSTILE_VALUES)
        try:
            edited["weights_sha256"] = weights_digest(edited["state_dict"])
        except AttributeError:
            pass  # a non-tensor: the digest cannot be taken, the loader must refuse it anyway
        path = folder / "m.pt"
        torch.save(edited, path)

        def use():
            detector = load_checkpoint(path)
            decisions = detector.process(recording)
            assert decisions.contact.shape == (recording.n_samples,)
        _judge(kind, use)

    check()


@st.composite
def protocol_texts(draw):
    """Protocol TOML with hostile names, fold templates and selectors."""
    import tomli_w

    names = st.one_of(st.sampled_from(["../../../victim", "/etc/x", "a/b", "..", ".", "\x1b[2J", "ok", "x" * 300]),
                      st.text(max_size=20))
    content: dict = {"name": draw(names)}
    if draw(st.booleans()):  # by name: one fold per recording (a4, t4), the others make none or an error
        content["leave_one_out"] = {"by": draw(st.sampled_from(["name", "name", "pose", "trial", "link", "x"])),
                                    "fold": draw(st.one_of(st.sampled_from(["{value}", "x-{value}-y"]), st.sampled_from(
                                        ["{value}", "t{value}", "{value}{0}", "{value}{other}", "{value!r}",
                                         "{value.__class__}", "{value[0]}", "{value:>9}", "{", "}"]),
                                        st.text(alphabet="{}value!:.[]0x", max_size=12)))}
    else:
        content["fold"] = [{"name": draw(names), "train": {"name": draw(st.lists(st.sampled_from(["a4", "*", "t4"]),
                                                                                  min_size=1, max_size=2))},
                            "test": draw(st.one_of(st.just({"name": ["t4"]}), st.dictionaries(
                                st.sampled_from(["name", "pose", "link", "contact", "not"]),
                                st.one_of(st.lists(st.sampled_from(["t4", "a4", "1"]), max_size=2), st.booleans(),
                                          st.just({"name": ["a4"]}), st.just([7])), min_size=1, max_size=2)))}]
    return tomli_w.dumps(content)


def test_protocol_files_with_hostile_names_and_templates(tmp_path_factory, small_data, test_folder):
    from contactbench.compare.protocols import load_protocol
    from contactbench.data.dataset import Dataset, combine_datasets
    from contactbench.data.recording import safe_name

    folder = tmp_path_factory.mktemp("protocols")
    both = combine_datasets(folder / "both", [Dataset.open(small_data), Dataset.open(test_folder)])
    kind = "protocol TOML: hostile names, templates, selectors"

    @FUZZ
    @given(text=protocol_texts())
    def check(text):
        path = folder / "p.toml"
        path.write_text(text)

        def use():
            protocol = load_protocol(str(path))
            target = (folder / "reports" / safe_name(protocol.name)).resolve()
            assert target.parent == (folder / "reports").resolve()
            for fold in protocol.folds_for(both):  # a template names folds by {value} only
                assert isinstance(fold.name, str) and "class" not in fold.name
        _judge(kind, use)

    check()


@st.composite
def config_bytes(draw):
    """A --config TOML: valid-looking [params] with hostile values, non-UTF-8 bytes or deep nesting."""
    import tomli_w

    form = draw(st.sampled_from(["params", "params", "params", "bytes", "deep", "digits"]))
    if form == "bytes":
        return draw(st.binary(max_size=200))
    if form == "digits":
        return b"[params]\nthreshold_scale = " + b"9" * draw(st.integers(1, 6000)) + b"\n"
    if form == "deep":
        depth = draw(st.integers(1, 5000))
        return b"[params]\nthreshold_scale = " + b"[" * depth + b"1" + b"]" * depth + b"\n"
    names = ["threshold_scale", "dwell", "release", "bias_window", "payload_kg", "rule__k", "rule__floor",
             "rule__thresholds", "estimator__gain", "estimator__discretization", "nope", "rule"]
    values = st.one_of(st.floats(allow_nan=False, allow_infinity=False), st.integers(-2**63, 2**63 - 1),
                       st.booleans(), st.text(max_size=8), st.lists(st.floats(0.01, 2e3), max_size=9),
                       st.lists(st.lists(st.integers(0, 3), max_size=2), max_size=2))
    params = draw(st.dictionaries(st.sampled_from(names), values, max_size=3))
    detector = draw(st.sampled_from(["momentum", "momentum", "kalman", ""]))
    return tomli_w.dumps({**({"detector": detector} if detector else {}), "params": params}).encode()


def test_configs_of_any_content(tmp_path_factory):
    from contactbench.compare import registry
    from contactbench.compare.options import read_config

    path = tmp_path_factory.mktemp("config") / "c.toml"
    kind = "--config TOML: hostile values, non-UTF-8, deep nesting"

    @FUZZ
    @given(data=config_bytes())
    def check(data):
        path.write_bytes(data)

        def use():
            named, params = read_config(path)
            detector = registry.make("momentum", **params)
            detector.check_params()
            assert 0 < detector.threshold_scale <= 1000
        _judge(kind, use)

    check()


@st.composite
def param_pairs(draw):
    name = draw(st.sampled_from(["threshold_scale", "dwell", "release", "bias_window", "payload_kg", "rule__k",
                                 "rule__thresholds", "estimator__gain", "hand", "nope", ""]))
    raw = draw(st.one_of(
        st.sampled_from(["1e32", "1e40", "1e308", "1e400", "-1", "NaN", "Infinity", "[1,2]", "[]", "{}", "null",
                         "true", "9" * 5000, "[" * 60_000 + "]" * 60_000, "[[[[[[1]]]]]]", '"x"', "0.5", "3"]),
        st.text(alphabet="0123456789.-+e[]{},:\"naflsetru ", max_size=20)))
    return f"{name}={raw}"


def test_param_values_of_any_json(tmp_path_factory):
    from contactbench.compare import registry
    from contactbench.compare.options import parse_params

    kind = "--param JSON: huge numbers, deep nesting, wrong types"

    @FUZZ
    @given(pair=param_pairs())
    def check(pair):
        def use():
            detector = registry.make("momentum", **parse_params([pair]))
            detector.check_params()
            assert 0 < detector.threshold_scale <= 1000 and 1 <= detector.dwell <= 10_000
        _judge(kind, use)

    check()


def test_run_folders_with_symbolic_links(tmp_path_factory, small_data, test_folder):
    from contactbench.compare.harness import RUN_FILES, RunConfig, run

    folder = tmp_path_factory.mktemp("linked")
    made = folder / "made"
    run(RunConfig(detectors=["franka-threshold"], protocol="user-split", data=str(small_data), out=str(made),
                  train=[str(small_data)], test=[str(test_folder)], target_far=None))
    victim = folder / "victim"
    kind = "run folder with symbolic links (report, run)"
    candidates = sorted(RUN_FILES - {".compare-run.lock"}) + ["jobs/*"]

    @SLOWER
    @given(links=st.sets(st.sampled_from(candidates), max_size=3), command=st.sampled_from(["report", "run"]))
    def check(links, command):
        out = folder / "run"
        shutil.rmtree(out, ignore_errors=True)
        shutil.rmtree(victim, ignore_errors=True)
        shutil.copytree(made, out, symlinks=True)
        (victim / "jobs").mkdir(parents=True)
        (victim / "precious.txt").write_text("precious")
        for name in links:
            target = next((out / "jobs").glob("*.json")) if name == "jobs/*" else out / name
            if target.is_dir():
                shutil.rmtree(target)
                os.symlink(victim / "jobs", target, target_is_directory=True)
            else:
                target.unlink(missing_ok=True)
                os.symlink(victim / "precious.txt", target)
        before = sorted(str(p) for p in victim.rglob("*"))
        args = ["report", str(out)] if command == "report" else [
            "run", "-d", "franka-threshold", "--train", str(small_data), "--test", str(test_folder), "--out", str(out),
            "--no-tune"]
        with _no_hang(kind):
            result = runner.invoke(app, args)
        if sorted(str(p) for p in victim.rglob("*")) != before or (victim / "precious.txt").read_text() != "precious":
            _outcome(kind, "outside write")
            raise AssertionError((links, command, result.output))
        if result.exit_code not in (0, 2) or (result.exception and not isinstance(result.exception, SystemExit)):
            _outcome(kind, "crash")
            raise AssertionError((links, command, result.output))
        if links and result.exit_code == 0:
            _outcome(kind, "bad accept")
            raise AssertionError((links, command, result.output))
        _outcome(kind, "clean error" if result.exit_code == 2 else "accepted valid")

    check()


def test_bags_with_hostile_label_and_joint_values(tmp_path_factory, real_trials):
    from bag_writers import write_label_bag

    from contactbench.data.importers import find_sources

    folder = tmp_path_factory.mktemp("bags")
    base = real_trials["a4"].slice(0, 40)
    kind = "bag with hostile label values"

    @SLOWER
    @given(topic=st.sampled_from(["/contact", "/gesture"]),
           values=st.tuples(st.integers(-2**63, 2**63 - 1), st.sampled_from([0, 1, 2, 3, 4, -1, 5, 2**40, -2**63]),
                            st.integers(-5, 5)))
    def check(topic, values):
        bag = folder / "bag"
        shutil.rmtree(bag, ignore_errors=True)
        write_label_bag(bag, base, topic, values)

        def use():
            [(source, reader)] = find_sources([bag])
            for recording in reader(source):
                assert recording.contact is None or set(np.unique(recording.contact)) <= {0, 1}
                assert recording.gesture is None or set(np.unique(recording.gesture)) <= {0, 1, 2, 3, 4}
                allowed = {0, 1} if topic == "/contact" else {0, 1, 2, 3, 4}
                assert set(values) <= allowed  # accepted only when every label was in range
        _judge(kind, use)

    check()


@st.composite
def confused_indexes(draw, document):
    """dataset.json with one field (labels included) of another type or a hostile value."""
    import copy

    document = copy.deepcopy(document)
    entry = document["recordings"][0]
    where = draw(st.sampled_from(["entry", "entry", "labels", "document"]))
    target = {"entry": entry, "labels": entry["labels"], "document": document}[where]
    key = draw(st.sampled_from(sorted(target) + ["extra", "gesture_events"]))
    if draw(st.integers(0, 5)) == 0 and key in target:
        del target[key]
    else:
        target[key] = draw(HOSTILE_VALUES)
    return document


def test_dataset_index_type_confusion(tmp_path_factory, small_data):
    from contactbench.data.dataset import Dataset

    folder = tmp_path_factory.mktemp("confused")
    shutil.copytree(small_data, folder / "d")
    document = json.loads((small_data / "dataset.json").read_text())
    kind = "dataset.json type confusion (entries, labels)"

    @FUZZ
    @given(edited=confused_indexes(document))
    def check(edited):
        (folder / "d" / "dataset.json").write_text(json.dumps(edited))

        def use():
            dataset = Dataset.open(folder / "d")
            for entry in dataset.entries:
                recording = dataset.load(entry)
                assert (recording.name, recording.n_samples) == (entry.name, entry.n_samples)
                assert isinstance(entry.labels.get("contact_events", 0), int)
        _judge(kind, use)

    check()
