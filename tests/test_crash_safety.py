"""kill -9 of the campaign's writing commands at many points (issue #22, point 2).

``metro ingest``, ``metro pose``, ``metro annotate`` and ``metro campaign run`` run as the
lab runs them (a subprocess, the public CLI) on a campaign that already holds committed
runs, and are killed with SIGKILL (their whole process group) at chosen points. The
points are deterministic: ``tests/killpoints/sitecustomize.py``, put first on the child's
``PYTHONPATH``, numbers every file-system event of the child on the campaign's folder
(writes, renames, removals, the lock, and the h5py calls that write HDF5) and kills the
child just before the k-th one. An uninterrupted run lists the events first; the matrix
kills at least 10 of them spread over the run, the commit renames and the events on
either side of them included, and a few more at random moments. After each kill:

- the campaign opens and reads (plain h5py, every dataset, links followed, and
  :class:`metrology.Campaign`);
- everything committed before and not written by the command is unchanged: the same bytes
  in every dataset and attribute, and the same ``metro export`` files;
- the killed write is complete or absent: a one-write command leaves the campaign as before
  it or as an uninterrupted run leaves it (timestamps aside); ``campaign run`` leaves each
  part of each run as before or as the uninterrupted run writes it;
- the next command (the same one again; ``--replace`` where the run is already there,
  ``--no-wait`` where the command has it) succeeds at once, no lock of the dead process in
  its way, and ends where the uninterrupted run ends, with no file left over beside the
  campaign.

Nothing here is a hook in metro: the kill points are found from the outside.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from test_campaign_runner import RUNS, make_campaign

import metro
from metro import metrology, models
from metro.cli.main import metro as metro_cli

HOOK = Path(__file__).resolve().parent / "killpoints"
SOURCE = Path(metro.__file__).resolve().parent.parent  # the folder this metro is imported from
METRO = [sys.executable, "-c", "import sys; sys.argv[0] = 'metro'; from metro.cli.main import main; main()"]
CAMPAIGN = Path("camp") / "campaign.h5"  # relative to a trial's folder (the command's cwd)
TIMESTAMP = re.compile(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(?:\.\d+)?(?:Z|[+-]\d\d:?\d\d)?")
#: a SHA-256 (of a model file, which holds the time it was written, or of a stored file that
#: holds a timestamp) and a random token in a file name (``targets.3f9a0c1b2d4e.h5``)
SHA256 = re.compile(r"(?<![0-9a-f])[0-9a-f]{64}(?![0-9a-f])")
TOKEN = re.compile(r"(?<=\.)[0-9a-f]{8,40}(?=\.)")
BUSY = "another metro process"


# ------------------------------------------------------------------ reading a campaign
def _dataset_digest(dset) -> str:
    """A numeric dataset's dtype, shape and SHA-512; a text dataset's dtype, shape and text
    (so that :func:`timeless` reaches times and file names stored as text)."""
    value = dset[()]
    head = f"{dset.dtype.str}{dset.shape}"
    if not isinstance(value, np.ndarray):
        return f"{head} {value!r}"
    if value.dtype.kind in "OSU":
        return f"{head} {value.ravel().tolist()!r}"
    # SHA-512, so that the SHA-256 blanking of timeless() never reaches a dataset's content
    return f"{head} sha512:{hashlib.sha512(np.ascontiguousarray(value).tobytes()).hexdigest()}"


def _attrs_text(obj) -> str:
    return repr(sorted((k, repr(v)) for k, v in obj.attrs.items()))


def _subtree(group, lines: list[str], path: str) -> None:
    """Every attribute and dataset under ``group``, in name order, links followed."""
    import h5py

    lines.append(f"{path} attrs {_attrs_text(group)}")
    for key in sorted(group):
        obj = group[key]  # resolves soft and external links
        if isinstance(obj, h5py.Dataset):
            lines.append(f"{path}/{key} {_dataset_digest(obj)} attrs {_attrs_text(obj)}")
        else:
            _subtree(obj, lines, f"{path}/{key}")


def entities(campaign: Path) -> dict[str, str]:
    """The campaign as entity -> content: root attributes, each top-level group, and
    ``/runs/<run>`` (its attributes) and ``/runs/<run>/<part>`` (its subtree) per run.

    Read with plain h5py (every dataset read back); it raises if the file does not open.
    """
    import h5py

    out: dict[str, str] = {}
    with h5py.File(campaign, "r") as handle:
        out["/"] = _attrs_text(handle)
        for key in sorted(handle):
            if key != "runs":
                lines: list[str] = []
                _subtree(handle[key], lines, "")
                out[f"/{key}"] = "\n".join(lines)
                continue
            runs = handle["runs"]
            out["/runs"] = _attrs_text(runs)
            for name in sorted(runs):
                run = runs[name]
                out[f"/runs/{name}"] = _attrs_text(run)
                for part in sorted(run):
                    lines = []
                    obj = run[part]
                    if isinstance(obj, h5py.Dataset):
                        lines.append(_dataset_digest(obj) + _attrs_text(obj))
                    else:
                        _subtree(obj, lines, "")
                    out[f"/runs/{name}/{part}"] = "\n".join(lines)
    return out


def timeless(state: dict[str, str]) -> dict[str, str]:
    """``state`` with its timestamps, file hashes and file-name tokens blanked: two identical
    runs differ only there."""
    return {k: _timeless(v) for k, v in state.items()}


def _timeless(text: str) -> str:
    return TOKEN.sub("<token>", SHA256.sub("<sha256>", TIMESTAMP.sub("<utc>", text)))


EXPORTS = ("targets", "poses", "errors")


def exports(campaign: Path, folder: Path,
            wanted: list[tuple[str, str]] | None = None) -> dict[tuple[str, str], bytes]:
    """``metro export`` of every run's targets, poses and errors (or of the ``wanted``
    (run, part) pairs): (run, part) -> file bytes."""
    camp = metrology.Campaign(campaign)
    if wanted is None:
        wanted = [(run, part) for run in camp.run_names() for part in camp.run_parts(run) if part in EXPORTS]
    out: dict[tuple[str, str], bytes] = {}
    folder.mkdir(parents=True, exist_ok=True)
    for run, part in wanted:
        target = folder / f"{run}.{part}.csv"
        done = CliRunner().invoke(metro_cli, ["export", str(campaign), "--run", run, "--what", part,
                                              "-o", str(target)])
        assert done.exit_code == 0, f"`metro export` of {run} {part}: {done.output}"
        out[(run, part)] = target.read_bytes()
        target.unlink()
    return out


def listing(folder: Path) -> list[str]:
    """The files and folders under ``folder``, random tokens in their names blanked."""
    return sorted(_timeless(str(p.relative_to(folder))) for p in folder.rglob("*"))


# ------------------------------------------------------------------ running and killing
def _env(watch: Path, log: Path | None, kill_at: int = 0) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("METRO_KILL")}
    env.update(PYTHONPATH=f"{HOOK}{os.pathsep}{SOURCE}", MPLBACKEND="Agg",
               METRO_KILL_WATCH=str(watch.resolve()))
    if log is not None:
        env["METRO_KILL_LOG"] = str(log)
    if kill_at:
        env["METRO_KILL_AT"] = str(kill_at)
    return env


def _run(argv: list[str], cwd: Path, env: dict[str, str],
         timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([*METRO, *argv], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout, start_new_session=True, check=False)


def events_of(log: Path) -> list[tuple[str, str]]:
    """(kind, paths) of each event the hook logged."""
    rows = []
    for line in log.read_text(encoding="utf-8").splitlines():
        _pid, kind, paths = line.removeprefix("killed ").split(" ", 2)
        rows.append((kind, paths))
    return rows


@dataclass(frozen=True)
class Scenario:
    """One writing command: its arguments (cwd: the trial's folder), the folder it writes,
    and whether it is one campaign write (all or nothing) or several (``campaign run``)."""

    name: str
    argv: tuple[str, ...]
    watch: str  # the folder of the campaign, relative to the trial's folder
    campaign: str
    one_write: bool
    replace_run: str | None = None  # rerun with --replace when this run already has the part written
    replace_part: str | None = None
    no_wait: bool = True
    model: str | None = None  # a model file it writes beside the campaign (which it only reads)


@dataclass
class Reference:
    """The uninterrupted run of a scenario from the shared starting point."""

    scenario: Scenario
    before: dict[str, str]
    before_exports: dict[tuple[str, str], bytes]
    after: dict[str, str]  # timeless
    after_raw: dict[str, str]
    after_listing: list[str]
    events: list[tuple[str, str]]
    wall_s: float


def kill_points(events: list[tuple[str, str]], spread: int, most_commits: int = 6) -> list[int]:
    """1-based event numbers to kill at: renames onto the campaign's files and the events
    either side of each (the last ``most_commits`` of them, and as many more spread over the
    earlier ones), the last two events, and ``spread`` more evenly over the run."""
    n = len(events)
    chosen = {n - 1, n}
    commits = _commits(events)
    if len(commits) > most_commits:
        half = most_commits // 2
        earlier = commits[:-half]
        picked = np.linspace(0, len(earlier) - 1, most_commits - half).astype(int)
        commits = [earlier[i] for i in picked] + commits[-half:]
    for i in commits:
        chosen |= {i - 1, i, i + 1}
    chosen |= {int(round(k)) for k in np.linspace(1, n, spread)}
    return sorted(k for k in chosen if 1 <= k <= n)


def _prepare(base: Path, trial: Path) -> None:
    shutil.copytree(base, trial, symlinks=True)


def _check_after_kill(ref: Reference, trial: Path, how: str) -> None:
    scenario = ref.scenario
    campaign = trial / scenario.campaign
    try:
        state = entities(campaign)  # opens with plain h5py, every dataset read back
    except (OSError, KeyError) as exc:
        raise AssertionError(f"{how}: the campaign does not open: {exc}") from None
    before_t, now_t = timeless(ref.before), timeless(state)
    # what an uninterrupted run leaves as it was (a part it rewrites, same but for a time, is not)
    untouched = {k for k in ref.before if ref.before[k] == ref.after_raw.get(k)}
    for key in sorted(untouched):  # runs to the byte; the campaign's own attributes but their times
        if key.startswith("/runs/"):
            same = state.get(key) == ref.before[key]
        else:
            same = now_t.get(key) == before_t[key]
        assert same, f"{how}: committed {key} changed"
    kept = [key for key in ref.before_exports if f"/runs/{key[0]}/{key[1]}" in untouched]
    now = exports(campaign, trial / "exports", kept)
    for run, part in kept:
        assert now[(run, part)] == ref.before_exports[(run, part)], (
            f"{how}: `metro export` of {run} {part} differs from before the kill")
    if scenario.one_write:
        assert now_t in (before_t, ref.after), (
            f"{how}: the campaign is neither as before nor as after the command: "
            + ", ".join(k for k in sorted(set(now_t) | set(ref.after))
                        if now_t.get(k) not in (before_t.get(k), ref.after.get(k))))
    else:
        for key in sorted(set(now_t) | set(ref.after)):
            if key.count("/") == 3:  # a run's part: written whole, or not
                assert now_t.get(key) in (before_t.get(key), ref.after.get(key)), (
                    f"{how}: {key} is neither as before nor as the uninterrupted run writes it")
    if scenario.model is not None and (trial / scenario.model).exists():  # complete, or absent
        try:
            models.load_predictor(trial / scenario.model)
        except models.ModelError as exc:
            raise AssertionError(f"{how}: the model file is half-written: {exc}") from None
    camp = metrology.Campaign(campaign)
    try:  # and it reads through the library
        camp.metadata()
        for run in camp.run_names():
            camp.read_run(run)
    except metrology.CampaignError as exc:
        raise AssertionError(f"{how}: the campaign does not read: {exc}") from None


def _next_command(ref: Reference, trial: Path, how: str) -> None:
    scenario = ref.scenario
    argv = list(scenario.argv)
    if scenario.replace_run is not None:
        camp = metrology.Campaign(trial / scenario.campaign)
        run, part = scenario.replace_run, scenario.replace_part
        if camp.has_run(run) and (part is None or part in camp.run_parts(run)):
            argv.append("--replace")
    if scenario.no_wait:
        argv.append("--no-wait")
    env = {k: v for k, v in _env(trial / scenario.watch, None).items() if not k.startswith("METRO_KILL")}
    try:
        done = _run(argv, trial, env, timeout=120)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"{how}: the next command still waits after 120 s (a lock of the killed "
                             "process?)") from None
    assert done.returncode == 0, f"{how}: the next command failed:\n{done.stderr}"
    assert BUSY not in done.stderr, f"{how}: the next command met the dead process's lock:\n{done.stderr}"
    if scenario.model is not None:
        models.load_predictor(trial / scenario.model)
    rerun = timeless(entities(trial / scenario.campaign))
    assert rerun == ref.after, f"{how}: the rerun differs from an uninterrupted run"
    assert listing(trial / scenario.watch) == ref.after_listing, f"{how}: files left beside the campaign"


def kill_at_event(ref: Reference, base: Path, trial: Path, k: int) -> None:
    """Kill the command just before its k-th event; check the campaign, then the next command."""
    _prepare(base, trial)
    log = trial.parent / f"{trial.name}.events"
    done = _run(list(ref.scenario.argv), trial, _env(trial / ref.scenario.watch, log, kill_at=k))
    expected = ref.events[k - 1]
    how = f"{ref.scenario.name} killed at event {k}/{len(ref.events)} ({expected[0]} {expected[1]})"
    assert done.returncode == -signal.SIGKILL, f"{how}: not killed (exit {done.returncode}):\n{done.stderr}"
    killed = [e for e in log.read_text(encoding="utf-8").splitlines() if e.startswith("killed ")]
    assert len(killed) == 1, how
    assert events_of(log)[-1][0] == expected[0], f"{how}: the events differ from the uninterrupted run's"
    _check_after_kill(ref, trial, how)
    _next_command(ref, trial, how)


def kill_after(ref: Reference, base: Path, trial: Path, delay_s: float) -> bool:
    """Kill the command ``delay_s`` after it starts; False if it had ended by then."""
    _prepare(base, trial)
    env = {k: v for k, v in _env(trial / ref.scenario.watch, None).items() if not k.startswith("METRO_KILL")}
    proc = subprocess.Popen([*METRO, *ref.scenario.argv], cwd=trial, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    time.sleep(delay_s)
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    how = f"{ref.scenario.name} killed {delay_s:.2f} s after its start"
    _check_after_kill(ref, trial, how)
    _next_command(ref, trial, how)
    return proc.returncode == -signal.SIGKILL


# ------------------------------------------------------------------ the starting campaigns
@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    """The mini campaign's exports (60 frames, 8 targets each) and manifests: ``first.toml``
    with sine_10 (train) and sine_20 (test), ``campaign.toml`` adding circle_10 and circle_20."""
    folder = tmp_path_factory.mktemp("inputs")
    manifest = make_campaign(folder, runs=(*RUNS, ("circle_20", "circle", 20.0, "train")))
    head, *blocks = manifest.read_text(encoding="utf-8").split("\n[[runs]]")
    first = head + "".join("\n[[runs]]" + b for b in blocks if 'name = "circle_' not in b)
    (folder / "first.toml").write_text(first, encoding="utf-8")
    return folder


def _ingest_argv(inputs: Path, export: str, run: str) -> list[str]:
    return ["ingest", str(inputs / f"{export}.csv"), "-o", str(CAMPAIGN), "--run", run,
            "--commands", str(inputs / f"{export}.commands.csv"), "--layout", str(inputs / "layout.toml")]


@pytest.fixture(scope="module")
def base(inputs, tmp_path_factory) -> Path:
    """A trial folder whose campaign holds r1 (targets, commands, poses, errors), r2
    (targets, commands) and annotations, all committed."""
    folder = tmp_path_factory.mktemp("base")
    cwd = Path.cwd()
    os.chdir(folder)
    try:
        for argv in (_ingest_argv(inputs, "sine_10", "r1"), ["pose", str(CAMPAIGN), "--run", "r1"],
                     _ingest_argv(inputs, "circle_10", "r2"),
                     ["annotate", str(CAMPAIGN), "--operator", "A. Tester", "--lab", "Metrology lab"]):
            done = CliRunner().invoke(metro_cli, argv)
            assert done.exit_code == 0, done.output
    finally:
        os.chdir(cwd)
    return folder


@pytest.fixture(scope="module")
def campaign_base(inputs, tmp_path_factory) -> Path:
    """A trial folder whose ``out`` holds a finished two-run ``metro campaign run``."""
    folder = tmp_path_factory.mktemp("campaign_base")
    argv = ["campaign", "run", str(inputs / "first.toml"), "--out", "out", "--jobs", "1", "--no-progress"]
    done = _run(argv, folder, {k: v for k, v in _env(folder, None).items() if not k.startswith("METRO_KILL")})
    assert done.returncode == 0, done.stderr
    return folder


def scenarios(inputs: Path) -> dict[str, Scenario]:
    return {
        "ingest": Scenario("ingest", tuple(_ingest_argv(inputs, "sine_20", "r3")), "camp", str(CAMPAIGN),
                           one_write=True, replace_run="r3"),
        "pose": Scenario("pose", ("pose", str(CAMPAIGN), "--run", "r2"), "camp", str(CAMPAIGN),
                         one_write=True, replace_run="r2", replace_part="poses"),
        "annotate": Scenario("annotate", ("annotate", str(CAMPAIGN), "--operator", "B. Tester", "--lab",
                                          "Second lab", "--temperature-c", "20.1",
                                          "--certificate-number", "C-7"),
                             "camp", str(CAMPAIGN), one_write=True, no_wait=False),
        "campaign run --jobs 2": Scenario("campaign run --jobs 2",
                                          ("campaign", "run", str(inputs / "campaign.toml"), "--out", "out",
                                           "--jobs", "2", "--no-progress"),
                                          "out", "out/campaign.h5", one_write=False, no_wait=False),
        "train": Scenario("train", ("train", str(CAMPAIGN), "--runs", "r1", "--model", "linear", "-o",
                                    "camp/model.pt", "--no-progress"), "camp", str(CAMPAIGN),
                          one_write=True, no_wait=False, model="camp/model.pt"),
        "campaign run": Scenario("campaign run", ("campaign", "run", str(inputs / "campaign.toml"),
                                                  "--out", "out", "--jobs", "1", "--no-progress"),
                                 "out", "out/campaign.h5", one_write=False, no_wait=False),
    }


@pytest.fixture(scope="module")
def references(inputs, base, request, tmp_path_factory):
    """Each scenario run once uninterrupted with its events listed (made on first use)."""
    made: dict[str, Reference] = {}
    folder = tmp_path_factory.mktemp("references")

    def get(name: str) -> tuple[Reference, Path]:
        scenario = scenarios(inputs)[name]
        start = request.getfixturevalue("campaign_base") if name.startswith("campaign run") else base
        if name not in made:
            trial = folder / name.replace(" ", "_")
            _prepare(start, trial)
            before = entities(trial / scenario.campaign)
            before_exports = exports(trial / scenario.campaign, folder / "exports")
            log = folder / f"{trial.name}.events"
            began = time.perf_counter()
            done = _run(list(scenario.argv), trial, _env(trial / scenario.watch, log))
            wall = time.perf_counter() - began
            assert done.returncode == 0, done.stderr
            after_raw = entities(trial / scenario.campaign)
            after = timeless(after_raw)
            writes = scenario.model is None  # train only reads the campaign
            changed = after != timeless(before)
            assert changed == writes, f"{name}: the campaign {'changed' if changed else 'did not change'}"
            made[name] = Reference(scenario, before, before_exports, after, after_raw,
                                   listing(trial / scenario.watch), events_of(log), wall)
        return made[name], start

    return get


# ------------------------------------------------------------------ the harness itself
def test_the_hook_lists_the_writes_of_an_ingest_in_order(references):
    ref, _ = references("ingest")
    kinds = [kind for kind, _ in ref.events]
    assert len(ref.events) >= 10
    writes = [i for i, kind in enumerate(kinds) if kind.startswith("h5.") and kind != "h5.File(r)"]
    assert len(writes) >= 5  # the HDF5 writes, made in C, are seen through h5py
    commits = _commits(ref.events)
    assert all(k - 1 > writes[0] for k in commits)  # a rename, if the store commits by one, comes after


def test_the_checks_see_a_half_written_campaign(references, tmp_path):
    """The checks fail on a campaign left half-written: a run written in place and cut off."""
    import h5py

    ref, start = references("ingest")
    trial = tmp_path / "trial"
    _prepare(start, trial)
    with h5py.File(trial / ref.scenario.campaign, "a") as handle:  # what a non-atomic writer leaves
        handle.create_group("runs/r3/targets")
    with pytest.raises(AssertionError, match="neither as before nor as after"):
        _check_after_kill(ref, trial, "cut-off write")
    trial2 = tmp_path / "trial2"
    _prepare(start, trial2)
    with h5py.File(trial2 / ref.scenario.campaign, "a") as handle:  # a committed run altered
        handle["runs/r1/poses"].attrs["uncertainty_method"] = "none"
    with pytest.raises(AssertionError, match="committed /runs/r1/poses changed"):
        _check_after_kill(ref, trial2, "altered run")
    trial3 = tmp_path / "trial3"
    _prepare(start, trial3)
    with h5py.File(trial3 / ref.scenario.campaign, "a") as handle:  # one coordinate of a committed run
        handle["runs/r1/targets/xyz_mm"][0, 0] += 0.001
    assert timeless(entities(trial3 / ref.scenario.campaign)) != timeless(ref.before)  # data never blanked
    with pytest.raises(AssertionError, match="committed /runs/r1/targets changed"):
        _check_after_kill(ref, trial3, "altered coordinate")


def test_kill_points_cover_the_commit_and_spread_over_the_run():
    events = [("open", "x")] * 30 + [("os.rename", ".campaign.h5.tmp campaign.h5"), ("flock", ".lock")]
    points = kill_points(events, spread=10)
    assert {30, 31, 32} <= set(points)  # before, at and after the commit rename
    assert min(points) == 1
    assert len(points) >= 10
    many = ([("open", "x")] * 9 + [("os.rename", "t campaign.h5.d/p.h5")]) * 40 + [("flock", ".lock")]
    points = kill_points(many, spread=10)
    assert {399, 400, 401} <= set(points)  # the last commit's, of 40
    assert len(points) <= 3 * 6 + 10 + 2


# ------------------------------------------------------------------ the matrix
#: the default suite's kills (the slow matrix has them all): before the commit of an ingest,
#: amid the writes of a pose, just after the commit of an annotation
FAST = {"ingest": ("commit",), "pose": ("middle",), "annotate": ("after-commit",)}


def _commits(events: list[tuple[str, str]]) -> list[int]:
    """1-based numbers of the renames onto the campaign's files."""
    return [i for i, (kind, paths) in enumerate(events, start=1)
            if kind in ("os.rename", "os.replace") and "campaign" in paths.split(" ")[-1]]


def _named_point(ref: Reference, which: str) -> int:
    n = len(ref.events)
    if which == "middle":
        return n // 2
    commit = (_commits(ref.events) or [n - 1])[-1]  # a store that commits without a rename: its last write
    return commit if which == "commit" else min(commit + 1, n)


@pytest.mark.parametrize(("name", "which"), [(n, w) for n, ws in FAST.items() for w in ws])
def test_kill_9_leaves_the_campaign_whole(references, tmp_path, name, which):
    ref, start = references(name)
    kill_at_event(ref, start, tmp_path / "trial", _named_point(ref, which))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ingest", "pose", "annotate", "campaign run", "train"])
def test_kill_9_matrix(references, tmp_path, name):
    """>= 10 event kills per campaign writer, then kills at moments spread over the run (train,
    whose writes are torch's own, shows two events: its matrix is mostly timed)."""
    ref, start = references(name)
    points = kill_points(ref.events, spread=10)
    if ref.scenario.model is None:
        assert len(points) >= 10
    for k in points:
        kill_at_event(ref, start, tmp_path / f"event{k}", k)
    timed = max(3, 13 - len(points))
    for i, fraction in enumerate(np.linspace(0.2, 1.0, timed)):
        kill_after(ref, start, tmp_path / f"after{i}", float(fraction * ref.wall_s))


@pytest.mark.slow
def test_kill_9_of_a_campaign_run_with_two_workers(references, tmp_path):
    """Two worker processes write at once: killed (the whole group) at 8 moments spread over the run."""
    ref, start = references("campaign run --jobs 2")
    for i, fraction in enumerate(np.linspace(0.15, 1.0, 8)):
        kill_after(ref, start, tmp_path / f"after{i}", float(fraction * ref.wall_s))
