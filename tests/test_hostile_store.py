"""Hostile or careless input on the tuning and store surfaces (issue 24, classes 1, 2, 4).

1. Text pinftc did not choose (a scenario's or campaign's name, a path, a message) never
   becomes syntax in a file pinftc writes (``best.toml``, ``report.md``): checked by
   parsing the file back with an independent parser (``tomllib``) or by its lines.
2. pinftc never writes into a file it did not create: a foreign or empty
   ``campaign.sqlite`` or ``study.db``, or a folder of someone's files, is refused with
   every byte left as it was; a refused budget leaves nothing that blocks the rerun.
4. Crafted stores and studies, and a full disk, are typed errors (one CLI line, exit 2)
   naming the row, trial or file.

Every search here is one or two trials of computed torque on the 1.5 s two-link scenario
of tests/test_tuning.py; every campaign the 8-run two-link one of tests/test_campaign.py.
"""

from __future__ import annotations

import copy
import json
import shutil
import sqlite3
import sys
from pathlib import Path
from typing import Any

import pytest
from test_campaign import TINY as TINY_CAMPAIGN
from test_campaign import TWO_LINK
from test_tuning import TINY

import pinftc
from pinftc import tuning
from pinftc.cli import main
from pinftc.errors import OutputError, ParameterError, PinftcError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

HOSTILE = [
    'x"\n[controllers.smc]\npreset = "default"\n',
    "a\r\n[b]\rc = 1",
    "back\\slash \\u0041 \\\\ and \\",
    "'''\"\"\"'",
    "tab\there # not a comment ] [",
    "".join(chr(c) for c in range(0x20)) + "\x7f\x85\u2028\u2029",
    "unicode é ß 中文 \U0001f916 \ufeff",
    "",
]


def _tiny(tmp_path: Path, name: str = "tiny", file: str = "tiny.toml") -> Path:
    path = tmp_path / file
    path.write_text(TINY.replace('name = "tiny"', f"name = {json.dumps(name)}"))
    return path


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


# --------------------------------------------------------------------------- 1: TOML
@pytest.mark.parametrize("text", HOSTILE)
def test_the_toml_emitter_round_trips_every_string_through_tomllib(text: str) -> None:
    from pinftc._toml import toml_comment, toml_key, toml_string

    assert tomllib.loads(f"k = {toml_string(text)}\n") == {"k": text}
    assert tomllib.loads(f"{toml_key(text)} = 1\n") == {text: 1}
    assert tomllib.loads(f"[t.{toml_key(text)}]\nv = 2\n") == {"t": {text: {"v": 2}}}
    comment = toml_comment(text)
    assert "\n" not in comment and "\r" not in comment
    assert tomllib.loads(f"{comment}\nk = 1\n") == {"k": 1}  # nothing after '#' is TOML


def test_a_lone_surrogate_is_a_typed_error_in_a_string_and_shown_in_a_comment() -> None:
    from pinftc._toml import toml_comment, toml_string

    name = "file-\udcff.toml"  # an undecodable byte of a file name (surrogateescape)
    with pytest.raises(ParameterError, match="lone surrogate"):
        toml_string(name)
    line = toml_comment(name)
    assert line == "# file-\\uDCFF.toml" and tomllib.loads(line + "\n") == {}


def _tables(snippet: str) -> dict[str, Any]:
    data = tomllib.loads(snippet)
    assert set(data) == {"controllers"}, data
    return dict(data["controllers"])


def test_a_hostile_scenario_name_writes_no_table_of_its_own_into_best_toml(
    tmp_path: Path,
) -> None:
    name = 'tiny\n[controllers.smc]\npreset = "default"\n[robot]\nname = "panda"'
    result = tuning.tune(_tiny(tmp_path, name), "ctc", trials=1, out=tmp_path / "o", figure=False)
    snippet = (tmp_path / "o" / "best.toml").read_text()
    tables = _tables(snippet)
    assert set(tables) == {"ctc"} and set(tables["ctc"]) == {"preset", "gains"}
    assert tables["ctc"]["gains"] == result.gains.to_dict()
    # the name is still told, on one comment line
    assert "tiny\\u000A[controllers.smc]" in snippet.splitlines()[0]


def test_a_hostile_path_on_the_command_line_writes_no_table_into_best_toml(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _tiny(tmp_path, file='a\n[controllers.smc]\npreset = "default"\n#.toml')
    out = tmp_path / "o"
    argv = ["tune", str(path), "--controller", "ctc", "--trials", "1", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", ["pinftc", *argv])  # what the command line records
    assert main([*argv, "--no-figure"]) == 0, capsys.readouterr().err
    snippet = (out / "best.toml").read_text()
    assert set(_tables(snippet)) == {"ctc"}
    regenerate = [line for line in snippet.splitlines() if "regenerate:" in line]
    assert len(regenerate) == 1 and regenerate[0].startswith("# ")
    assert json.loads((out / "summary.json").read_text())["command"].startswith("pinftc tune")


def test_gains_snippet_keeps_each_comment_on_its_own_comment_line() -> None:
    gains = pinftc.controllers.ComputedTorqueGains(kp=100.0, kd=20.0)
    snippet = tuning.gains_snippet("ctc", gains, ["one\n[controllers.smc]\nx = 1", "two\r"])
    assert _tables(snippet) == {"ctc": {"preset": "default", "gains": gains.to_dict()}}
    assert [line[:5] for line in snippet.splitlines()[:2]] == ["# one", "# two"]


def test_a_hostile_campaign_name_and_message_stay_inside_their_report_lines(
    tmp_path: Path,
) -> None:
    from pinftc.campaign.coordinator import CampaignResult
    from pinftc.campaign.report import write_report
    from pinftc.campaign.runs import RunRecord, RunSpec
    from pinftc.campaign.store import Store
    from pinftc.defaults import default_scenario, heuristic_gains

    sc = default_scenario(pinftc.load_robot("two_link"), duration=0.05)
    gains = heuristic_gains(sc.nominal, sc.reference).to_dict()
    spec = RunSpec.make(sc.to_dict(), "aftsmc", gains, {"fault.kappa": 0.5})
    folder = tmp_path / "c"
    text = 'name = "x"\n# a file quoting a fence:\n# ```\n# ## Injected\n'
    with Store(folder) as store:
        store.add(spec, RunRecord(spec.key, "error", message="bad\n## Injected | <b>x</b>"))
        store.set_meta(
            {
                "keys": [spec.key],
                "axes": ["fault.kappa"],
                "name": "n\n## Injected",
                "campaign": text,
            }
        )
    report = write_report(CampaignResult.load(folder), html=False).read_text()
    lines = report.splitlines()
    assert lines[0] == "# Campaign n ## Injected"
    assert not any(line.startswith("## Injected") for line in lines)
    assert "<b>" not in report
    (row,) = [line for line in lines if line.startswith(f"| `{spec.key}`")]
    assert row.count(" | ") == 5  # six cells: the message's '|' is escaped
    # the campaign file is quoted whole inside one fence its text cannot close
    start = lines.index("## Campaign file") + 2
    fence = lines[start].removesuffix("toml")
    assert set(fence) == {"`"} and len(fence) > 3
    assert lines[start + 1 : start + 5] == text.rstrip().splitlines()
    assert lines[start + 5] == fence


# --------------------------------------------------------------------------- 2: foreign files
def _foreign_dbs(tmp_path: Path) -> dict[str, Path]:
    """Files named like pinftc's stores that pinftc did not create."""
    made = {}
    for name in ("empty", "other-app", "other-wal", "text"):
        folder = tmp_path / name
        folder.mkdir()
        made[name] = folder
    (made["empty"] / "x").write_bytes(b"")
    with sqlite3.connect(made["other-app"] / "x") as db:
        db.execute("CREATE TABLE accounts (id INTEGER, balance REAL)")
        db.execute("INSERT INTO accounts VALUES (1, 2.5)")
    db = sqlite3.connect(made["other-wal"] / "x")
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("CREATE TABLE notes (t TEXT)")
    db.commit()
    db.close()
    (made["text"] / "x").write_text("my notes\n")
    return made


@pytest.mark.parametrize("kind", ["empty", "other-app", "other-wal", "text"])
def test_replay_and_resume_never_write_into_a_foreign_campaign_sqlite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str
) -> None:
    from pinftc.campaign.coordinator import CampaignResult

    folder = _foreign_dbs(tmp_path)[kind]
    (folder / "x").rename(folder / "campaign.sqlite")
    before = _snapshot(folder)
    campaign = tmp_path / "tiny-campaign.toml"
    campaign.write_text(TINY_CAMPAIGN.format(urdf=TWO_LINK))
    for argv in (
        ["campaign", "replay", str(folder), "abc", "-q"],
        ["campaign", str(campaign), "--out", str(folder), "-q", "--workers", "1"],
    ):
        capsys.readouterr()
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "campaign.sqlite is not a campaign store pinftc wrote" in err, err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
        assert _snapshot(folder) == before  # same files, same bytes: no table, no WAL
    with pytest.raises(OutputError, match="not a campaign store pinftc wrote"):
        CampaignResult.load(folder)
    assert _snapshot(folder) == before


def test_a_store_pinftc_made_is_marked_and_resumed(tmp_path: Path) -> None:
    from pinftc.campaign.runs import RunRecord, RunSpec
    from pinftc.campaign.store import APPLICATION_ID, STORE_NAME, Store

    spec = RunSpec.make({"name": "x"}, "ctc", {"kp": 1.0}, {})
    with Store(tmp_path / "c") as store:
        store.add(spec, RunRecord(spec.key, "recovered"))
    head = (tmp_path / "c" / STORE_NAME).read_bytes()[:100]
    assert head.startswith(b"SQLite format 3\x00")
    assert int.from_bytes(head[68:72], "big") == APPLICATION_ID == 0x50494E43
    with Store(tmp_path / "c") as store:
        assert store.keys() == {spec.key}


def test_an_unmarked_store_of_an_earlier_pinftc_resumes_and_a_lookalike_does_not(
    tmp_path: Path,
) -> None:
    from pinftc.campaign.runs import RunRecord, RunSpec
    from pinftc.campaign.store import _SCHEMA, STORE_NAME, Store

    spec = RunSpec.make({"name": "x"}, "ctc", {"kp": 1.0}, {})
    for name, extra in (("earlier", ""), ("lookalike", "CREATE TABLE accounts (id INTEGER);")):
        folder = tmp_path / name
        folder.mkdir()
        db = sqlite3.connect(folder / STORE_NAME)  # as pinftc made stores before marks
        db.executescript("PRAGMA journal_mode=WAL;" + _SCHEMA + extra)
        db.close()
        if extra:
            before = _snapshot(folder)
            with pytest.raises(OutputError, match="tables accounts, meta, runs"):
                Store(folder)
            assert _snapshot(folder) == before
            continue
        with Store(folder) as store:
            store.add(spec, RunRecord(spec.key, "recovered"))
        head = (folder / STORE_NAME).read_bytes()[:100]
        assert int.from_bytes(head[68:72], "big") == 0x50494E43  # marked from now on
        with Store(folder, lock=False) as store:
            assert store.keys() == {spec.key}


@pytest.mark.parametrize("kind", ["empty", "other-app", "other-wal", "text"])
def test_tune_never_writes_into_a_foreign_study_db(tmp_path: Path, kind: str) -> None:
    folder = _foreign_dbs(tmp_path)[kind]
    (folder / "x").rename(folder / "study.db")
    before = _snapshot(folder)
    with pytest.raises(OutputError, match="study.db is not a study pinftc tune wrote"):
        tuning.tune(_tiny(tmp_path), "ctc", trials=1, out=folder, figure=False)
    assert _snapshot(folder) == before


def test_tune_never_overwrites_someone_elses_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for files in (["summary.json", "trials.csv"], ["best.toml"], ["notes.txt"]):
        folder = tmp_path / "-".join(files)
        folder.mkdir()
        for name in files:
            (folder / name).write_text(f"{name}: mine\n")
        before = _snapshot(folder)
        argv = ["tune", str(_tiny(tmp_path)), "--controller", "ctc", "--trials", "1"]
        assert main([*argv, "--out", str(folder), "--no-figure"]) == 2
        err = capsys.readouterr().err
        assert "is not empty and holds no pinftc study" in err and "Traceback" not in err
        assert _snapshot(folder) == before
    # its own folder, and an empty one, are used (and resumed)
    (tmp_path / "empty").mkdir()
    for folder in (tmp_path / "empty", tmp_path / "empty", tmp_path / "new"):
        tuning.tune(_tiny(tmp_path), "ctc", trials=1, out=folder, figure=False)


@pytest.mark.parametrize(
    ("refused", "corrected", "match"),
    [
        (
            {"budget": tuning.Budget(effort=(1.0, 2.0, 3.0))},
            {"budget": tuning.Budget(effort=(1500.0, 500.0))},
            "1 or 2 values",
        ),
        (  # the starting gains cannot run: no chattering cap can be derived from them
            {"start": pinftc.controllers.ComputedTorqueGains(kp=[100.0, 100.0, 100.0], kd=20.0)},
            {"start": pinftc.controllers.ComputedTorqueGains(kp=100.0, kd=20.0)},
            "budget chattering",
        ),
    ],
)
def test_a_refused_budget_leaves_no_study_behind_and_the_corrected_rerun_runs(
    tmp_path: Path, refused: dict[str, Any], corrected: dict[str, Any], match: str
) -> None:
    out = tmp_path / "o"
    with pytest.raises(ParameterError, match=match):
        tuning.tune(_tiny(tmp_path), "ctc", trials=1, out=out, figure=False, **refused)
    assert not out.exists()
    result = tuning.tune(_tiny(tmp_path), "ctc", trials=1, out=out, figure=False, **corrected)
    assert result.trials == 1


# --------------------------------------------------------------------------- 4: crafted stores
def _crafted_store(tmp_path: Path, name: str, **change: Any) -> tuple[Path, str]:
    """A campaign folder with one run, its spec or row changed as ``change`` says."""
    from pinftc.campaign.runs import RunRecord, RunSpec, run_key
    from pinftc.campaign.store import Store
    from pinftc.defaults import default_scenario, heuristic_gains

    sc = default_scenario(pinftc.load_robot("two_link"), duration=0.05)
    scenario = copy.deepcopy(sc.to_dict())
    gains = heuristic_gains(sc.nominal, sc.reference).to_dict()
    controller = change.get("controller", "aftsmc")
    gains.update(change.get("gains", {}))
    scenario.update(change.get("scenario", {}))
    spec = RunSpec(run_key(scenario, controller, gains), scenario, controller, gains, {})
    folder = tmp_path / name
    with Store(folder) as store:
        store.add(spec, RunRecord(spec.key, change.get("outcome", "recovered")))
        store.set_meta({"keys": change.get("keys", [spec.key]), "axes": []})
    return folder, spec.key


def _deep(depth: int) -> dict[str, Any]:
    fault: dict[str, Any] = {"kind": "loss_of_effectiveness"}
    for _ in range(depth):
        fault = {"kind": fault}
    return fault


CRAFTED = {
    "unknown-controller": ({"controller": "pid"}, "replay", "unknown controller 'pid'"),
    "unknown-gain": ({"gains": {"zeta": 1.0}}, "replay", "zeta"),
    "controller-not-a-name": ({"controller": 5}, "replay", "controller must be a name"),
    "bad-outcome": ({"outcome": "great"}, "load", "outcome in recovered"),
    "deep-faults": ({"scenario": {"faults": [_deep(60)]}}, "load", "more than 32 deep"),
    "faults-not-tables": ({"scenario": {"faults": [1, "x"]}}, "load", "faults must be tables"),
    "keys-not-names": ({"keys": [["a"]]}, "load", "'keys' must be a list of names"),
}


@pytest.mark.parametrize("case", list(CRAFTED))
def test_a_crafted_store_row_is_a_typed_error_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    from pinftc.campaign.coordinator import CampaignResult
    from pinftc.campaign.report import write_report

    change, where, match = CRAFTED[case]
    folder, key = _crafted_store(tmp_path, case, **change)
    if where == "replay":
        capsys.readouterr()
        code = main(["campaign", "replay", str(folder), key, "-q", "--no-html"])
        err = capsys.readouterr().err
        assert code == 2 and match in err and "Traceback" not in err, err
        assert key in err or "pid" in err
    else:
        with pytest.raises(PinftcError, match=match) as info:
            write_report(CampaignResult.load(folder), html=False)
        assert key in str(info.value) or case == "keys-not-names"
        assert "campaign.sqlite" in str(info.value) or "run spec" in str(info.value)


def test_a_full_disk_during_a_campaign_is_one_line_exit_2_and_keeps_the_rows(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from pinftc.campaign.store import STORE_NAME, Store

    campaign = tmp_path / "tiny-campaign.toml"
    campaign.write_text(TINY_CAMPAIGN.format(urdf=TWO_LINK))
    out = tmp_path / "out"
    added = Store.add
    recorded: list[str] = []

    def small_disk(self: Store, spec: Any, record: Any) -> bool:
        ok = added(self, spec, record)
        recorded.append(spec.key)
        if len(recorded) == 2:  # from now on the file cannot grow: the disk is full
            pages = self.db.execute("PRAGMA page_count").fetchone()[0]
            self.db.execute(f"PRAGMA max_page_count = {pages}")
        return ok

    monkeypatch.setattr(Store, "add", small_disk)
    argv = ["campaign", str(campaign), "--out", str(out), "-q", "--workers", "1", "--no-report"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert "database or disk is full" in err and "runs recorded so far are kept" in err
    assert 2 <= len(recorded) < 8  # it filled up mid-campaign
    with sqlite3.connect(out / STORE_NAME) as db:
        assert {k for (k,) in db.execute("SELECT key FROM runs")} == set(recorded)
    # space again: the rerun records only the missing runs
    monkeypatch.undo()
    assert main(argv) == 0
    with sqlite3.connect(out / STORE_NAME) as db:
        assert db.execute("SELECT COUNT(*), COUNT(DISTINCT key) FROM runs").fetchone() == (8, 8)


# --------------------------------------------------------------------------- 4: crafted studies
@pytest.fixture(scope="module")
def good_study(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(a study folder of 2 trials, its scenario file)."""
    base = tmp_path_factory.mktemp("study")
    tiny = _tiny(base)
    tuning.tune(tiny, "ctc", trials=2, out=base / "good", figure=False)
    return base / "good", tiny


STUDY_EDITS = {
    "metrics-removed": "DELETE FROM trial_user_attributes WHERE key = 'metrics'",
    "metrics-garbage": "UPDATE trial_user_attributes SET value_json = '[{\"status\": 5}]'",
    "metrics-not-json": "UPDATE trial_user_attributes SET value_json = '{not json'",
    "config-a-list": "UPDATE study_user_attributes SET value_json = '[1]' WHERE key = 'config'",
    "baseline-text": "UPDATE study_user_attributes SET value_json = '\"x\"' WHERE key = 'baseline'",
    "params-out-of-range": "UPDATE trial_params SET param_value = 1e12",
    "constraints-removed": "DELETE FROM trial_system_attributes",
    "value-null": "UPDATE trial_values SET value = NULL",
    "tables-dropped": "DROP TABLE trial_params",
}


@pytest.mark.parametrize("edit", list(STUDY_EDITS))
def test_an_edited_study_is_one_line_exit_2_naming_the_file(
    good_study: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], edit: str
) -> None:
    good, tiny = good_study
    out = tmp_path / edit
    shutil.copytree(good, out)
    with sqlite3.connect(out / "study.db") as db:
        db.executescript(STUDY_EDITS[edit])
    argv = ["tune", str(tiny), "--controller", "ctc", "--trials", "3", "--out", str(out)]
    assert main([*argv, "--no-figure"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and str(out / "study.db") in err, err
    assert len([line for line in err.splitlines() if "error" in line]) == 1, err


def test_a_garbage_study_db_is_refused_untouched(
    good_study: tuple[Path, Path], tmp_path: Path
) -> None:
    _, tiny = good_study
    for name, content in (("garbage", b"\x00garbage" * 300), ("header", b"SQLite format 3\x00")):
        out = tmp_path / name
        out.mkdir()
        (out / "study.db").write_bytes(content)
        with pytest.raises(OutputError, match="study.db is not a study pinftc tune wrote"):
            tuning.tune(tiny, "ctc", trials=1, out=out, figure=False)
        assert (out / "study.db").read_bytes() == content


def test_a_full_disk_during_a_search_is_one_line_exit_2_and_keeps_the_trials(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import optuna

    real = optuna.study.Study.tell
    told: list[int] = []

    def full(self: Any, trial: Any, *args: Any, **kwargs: Any) -> Any:
        if told:  # the second commit: SQLite's error, as Optuna's storage raises it
            try:
                raise sqlite3.OperationalError("database or disk is full")
            except sqlite3.OperationalError as exc:
                raise optuna.exceptions.StorageInternalError("error during the commit") from exc
        told.append(trial)
        return real(self, trial, *args, **kwargs)

    monkeypatch.setattr(optuna.study.Study, "tell", full)
    out = tmp_path / "o"
    argv = ["tune", str(_tiny(tmp_path)), "--controller", "ctc", "--trials", "3"]
    argv += ["--out", str(out), "--no-figure"]
    assert main(argv) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if "error" in line]
    assert len(errors) == 1 and "database or disk is full" in errors[0], errors
    assert "trials already stored in it are kept" in errors[0]
    kept = optuna.load_study(study_name="pinftc-tune", storage=f"sqlite:///{out / 'study.db'}")
    (first,) = [t for t in kept.get_trials() if t.state.name == "COMPLETE"]
    monkeypatch.undo()  # space again: the rerun resumes
    assert main(argv) == 0
    again = optuna.load_study(study_name="pinftc-tune", storage=f"sqlite:///{out / 'study.db'}")
    done = [t for t in again.get_trials() if t.state.name == "COMPLETE"]
    assert len(done) == 3 and done[0].params == first.params and done[0].value == first.value
