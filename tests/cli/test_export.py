from __future__ import annotations

import json
from pathlib import Path

import pytest

from phaselabel.cli import main

DATASET = "synthetic:pick_place:0@15"


@pytest.fixture(scope="module")
def labels(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cli-export") / "labels"
    assert main(["label", DATASET, "--out", str(out), "--no-figures", "-q"]) == 0
    return out


def test_export_then_import_round_trip(labels: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tasks = tmp_path / "tasks.json"
    assert main(["export", "labelstudio", str(labels), "--dataset", DATASET, "--out", str(tasks)]) == 0
    out = capsys.readouterr().out
    assert f"wrote 1 Label Studio task(s): {tasks}" in out
    assert f"labelling config: {tmp_path / 'tasks.xml'}" in out
    (task,) = json.loads(tasks.read_text(encoding="utf-8"))
    assert task["data"]["video"] is None and task["data"]["episode_index"] == 0  # synthetic episodes have no video
    export = [
        {
            "id": 1,
            "data": task["data"],
            "annotations": [{"id": 2, "completed_by": 1, "result": task["predictions"][0]["result"]}],
        }
    ]
    exported = tmp_path / "export.json"
    exported.write_text(json.dumps(export), encoding="utf-8")
    corrected = tmp_path / "corrected"
    assert main(["import", "labelstudio", str(exported), "--labels", str(labels), "--out", str(corrected)]) == 0
    assert "read 1 task(s): 0 row(s) changed or added, 0 removed" in capsys.readouterr().out
    got = json.loads((corrected / "episode_000000/streams.json").read_text(encoding="utf-8"))
    got.pop("correction")
    assert got == json.loads((labels / "episode_000000/streams.json").read_text(encoding="utf-8"))
    assert (corrected / "labels.csv").read_text("utf-8") == (labels / "labels.csv").read_text("utf-8")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["export", "labelstudio", "{tmp}/nope", "--dataset", DATASET, "--out", "{tmp}/t.json"], "does not exist"),
        (
            ["export", "labelstudio", "{tmp}", "--dataset", DATASET, "--out", "{tmp}/t.json"],
            "holds no labelled episode",
        ),
        (["export", "labelstudio", "{labels}", "--dataset", DATASET, "--out", "{tmp}"], "is a folder"),
        (["export", "labelstudio", "{labels}", "--dataset", DATASET, "--out", "{tmp}/t.csv"], "must be a .json file"),
        (["export", "labelstudio", "{labels}", "--dataset", DATASET, "--out", "{tmp}/no/t.json"], "does not exist"),
        (["import", "labelstudio", "{tmp}/x.json", "--labels", "{labels}", "--out", "{tmp}/c"], "is not a file"),
        (["import", "labelstudio", "{file}", "--labels", "{labels}", "--out", "{file}"], "is a file"),
        (["import", "labelstudio", "{file}", "--labels", "{labels}", "--out", "{labels}"], "must differ"),
        (["import", "labelstudio", "{file}", "--labels", "{labels}", "--out", "{tmp}/c"], "list of tasks"),
    ],
)
def test_bad_input_is_exit_2_with_a_clear_message_and_nothing_written(
    argv: list[str], message: str, labels: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{}", encoding="utf-8")
    before = sorted(p.name for p in tmp_path.iterdir())
    filled = [a.format(tmp=tmp_path, labels=labels, file=bad) for a in argv]
    assert main(filled) == 2
    err = capsys.readouterr().err
    assert err.startswith("phaselabel: error: ") and message in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before
