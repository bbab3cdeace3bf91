"""The ``phaselabel`` entry points, its parser and the CLI package's place at the top of the layering."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import phaselabel
from phaselabel.cli import build_parser, main

COMMANDS = (
    "inspect",
    "segment",
    "reason",
    "label",
    "demo",
    "render",
    "view",
    "review",
    "review-export",
    "stability",
    "review-stats",
    "compare",
    "export",
    "import",
)
SRC = Path(phaselabel.__file__).parent
CLI = SRC / "cli"


def test_the_commands_in_the_order_help_lists_them(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: phaselabel [-h] [--version] [-v]")
    assert "{" + ",".join(COMMANDS) + "}" in text
    assert "Command line: parse arguments, build the config, call one library function" in text


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_help(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: phaselabel {command} [-h]")


def test_parsed_commands_carry_their_function() -> None:
    parser = build_parser()
    argv = {
        "segment": ["sample", "--out", "x"],
        "reason": ["sample", "--out", "x"],
        "label": ["sample", "--out", "x"],
        "demo": [],
        "review": ["d", "--dataset", "sample", "--db", "db"],
        "review-export": ["--db", "db", "--out", "a.csv"],
        "stability": ["sample", "--out", "x"],
        "review-stats": ["--db", "db"],
        "compare": ["d", "--reference", "r"],
    }
    names = {command: parser.parse_args([command, *rest]).func.__name__ for command, rest in argv.items()}
    assert names == {
        "segment": "segment",
        "reason": "reason",
        "label": "label",
        "demo": "demo",
        "review": "review",
        "review-export": "review_export",
        "stability": "stability",
        "review-stats": "review_stats_command",
        "compare": "compare",
    }
    label = parser.parse_args(["label", *argv["label"]])
    assert (label.executor, label.workers, label.address, label.api_key_env, label.structured) == (
        "local",
        None,
        None,
        "OPENAI_API_KEY",
        "auto",
    )
    assert parser.parse_args(["demo"]).out == "phaselabel-demo"


def test_a_library_error_is_printed_and_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["segment", "synthetic:juggling", "--out", "x"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("phaselabel: error: ") and captured.err.count("\n") == 1


def test_bad_flags_are_argparse_errors(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["label", "sample", "--out", "x", "--executor", "processes"])
    assert exit_info.value.code == 2
    assert "argument --executor: invalid choice: 'processes'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["compare", "d", "--reference", "r", "--margins", "a,b"])
    assert "--margins takes seconds separated by commas, got 'a,b'" in capsys.readouterr().err


@pytest.mark.parametrize("module", ["phaselabel", "phaselabel.cli"])
def test_python_dash_m_runs_the_command(module: str) -> None:
    done = subprocess.run(
        [sys.executable, "-m", module, "--version"], capture_output=True, text=True, check=False, timeout=120
    )
    assert (done.returncode, done.stdout, done.stderr) == (0, f"phaselabel {phaselabel.__version__}\n", "")


def _imports(path: Path) -> list[tuple[ast.ImportFrom | ast.Import, bool]]:
    """Every import of the file, with whether it sits inside a function."""
    found: list[tuple[ast.ImportFrom | ast.Import, bool]] = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                found.append((child, in_function))
            visit(child, in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)))

    visit(ast.parse(path.read_text()), False)
    return found


def test_the_cli_imports_no_private_names_and_its_own_modules_at_the_top() -> None:
    lazy: list[str] = []
    for path in sorted(CLI.glob("*.py")):
        for node, in_function in _imports(path):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("phaselabel"):
                private = [a.name for a in node.names if a.name.startswith("_") and not a.name.endswith("__")]
                assert not private, f"{path.name} imports private {private} from {node.module}"
                if in_function:
                    lazy.append(f"{path.name}: {node.module}")
    # the one lazy import: the review server module is the review extra (starlette, uvicorn)
    assert lazy == ["review.py: phaselabel.review.server"]


def test_nothing_in_the_library_imports_the_cli() -> None:
    for path in sorted(SRC.rglob("*.py")):
        if CLI in path.parents or path == SRC / "__main__.py":
            continue
        for node, _ in _imports(path):
            names = [node.module or ""] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
            assert not any(n == "phaselabel.cli" or n.startswith("phaselabel.cli.") for n in names), path


def test_no_old_command_modules_are_left() -> None:
    assert not (SRC / "cli.py").exists()
    assert not (SRC / "evaluate" / "cli.py").exists() and not (SRC / "review" / "cli.py").exists()


@pytest.mark.parametrize("command", ["segment", "reason", "label", "stability"])
def test_a_file_as_out_is_exit_2_before_any_work(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "labels.txt"
    target.write_text("not a folder")
    with pytest.raises(SystemExit) as exit_info:
        main([command, "synthetic:pick_place:0@15", "--out", str(target)])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert f"argument --out: {target} is a file; --out takes a folder (it is made when missing)" in err
    assert "Traceback" not in err and sorted(p.name for p in tmp_path.iterdir()) == ["labels.txt"]


@pytest.mark.parametrize("command", ["segment", "label", "review"])
def test_an_unknown_profile_is_refused_with_any_source(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    extra = ["--dataset", "sample", "--db", "x.sqlite"] if command == "review" else ["--out", "x"]
    with pytest.raises(SystemExit) as exit_info:
        main([command, "sample", *extra, "--profile", "nosuch"])
    assert exit_info.value.code == 2
    assert "argument --profile: invalid choice: 'nosuch' (choose from 'galaxea', 'behavior1k', 'generic')" in (
        capsys.readouterr().err
    )


def test_one_name_per_concept_across_commands() -> None:
    parser = build_parser()
    stability = parser.parse_args(["stability", "sample", "--out", "x", "--repeats", "4"])
    assert stability.repeats == 4 and not hasattr(stability, "repeat")
    assert parser.parse_args(["reason", "sample", "--out", "x", "--repeat", "2"]).repeat == 2
    for argv in (["review-stats", "--db", "d"], ["review-export", "--db", "d", "--out", "a.csv"]):
        assert parser.parse_args(argv).db == "d"


def test_progress_goes_to_the_log_as_lines_when_not_on_a_terminal() -> None:
    import io

    from phaselabel.cli.common import LogProgress

    out = io.StringIO()  # not a terminal
    log = LogProgress(40, disable=False, stream=out)
    for i in range(40):
        log.phases += 3
        log.finished(ok=i != 5)
    lines = out.getvalue().splitlines()
    assert len(lines) == 20  # one line every 40 // 20 = 2 episodes
    assert lines[0].startswith("progress: 2/40 episodes (") and lines[0].endswith("6 phases reasoned, 0 failed")
    assert lines[-1].startswith("progress: 40/40 episodes (") and lines[-1].endswith("120 phases reasoned, 1 failed")
    quiet = io.StringIO()
    LogProgress(4, disable=True, stream=quiet).finished(ok=True)
    assert quiet.getvalue() == ""
