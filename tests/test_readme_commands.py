"""Every command in README.md runs as written (issue 42).

The commands are read from README.md: each line of a ```bash block, each ```python block (run as a
whole, in the repository root) and each inline code span whose first word is a command word
(COMMAND_WORDS, or a script under SCRIPT_DIRS). Each is checked cheaply but for real:

  python -m src.train STAGE ARGS   `main([STAGE, *ARGS, "--print-config"])`: the stage and every
                                   override resolve, and each override's value is in the resolved config
  torchrun ... -m src.train ...    torchrun's own parser takes the options; the stage trains
                                   data-parallel; the part after `-m src.train` is checked as above
  python -m src.segment            flags parsed by the CLI's parser; run for real (into TMP/out/) on
                                   examples/ with weights/seg_synthetic.pt (about 10 s a run)
  python -m src.evaluate           flags parsed and range-checked (`check_arguments`); a baseline's name
                                   and overrides resolve; `seg --pred --gt` runs for real (a second)
  python -m src.data               flags parsed; `show` runs for real (a few seconds)
  --help; a bare `python -m M`     exits 0 (the train stages listed); M has a `main`
  python -m pytest                 xdist installed for -n, the -m markers declared, the paths there
  python SCRIPT, bash / scripts/   the file is there and compiles (`bash -n` for shell scripts)
  make [VAR=value] TARGET          TARGET is a rule of the Makefile and VAR one of its variables; not run
  pip install / wheel              pip's own parser takes the flags; the project and its extras exist
Paths a command names in the repository must exist. A command no rule covers fails the test with
its text, so that a new README command gets a check; so does a fenced block of another language
than those in SHELL_FENCES, "python" and OTHER_FENCES.

Placeholders are replaced before a command is checked (TMP: a fresh folder of this test):

  | README                                        | replaced by                                      |
  |-----------------------------------------------|--------------------------------------------------|
  | `runs/<NAME>` (`<run>`, `<rl run>`, ...)      | TMP/runs/NAME, spaces as `_` (a stand-in run)    |
  | `SCANS...`, `ROOM`, `ROOM.npz`                | examples/synthetic_room.npz                      |
  | `rooms/` (ground-truth scenes)                | examples/ (the example room is labelled)         |
  | `out/...`, `OUT`, `room.png`, `curves.png`    | TMP/out/..., TMP/OUT, TMP/room.png, ...          |
  | `...` (more arguments)                        | nothing                                          |
  | `[--option value]` (optional)                 | `--option value` (the option is given)           |
  | `HOST0` (a torchrun host)                     | 127.0.0.1                                        |

The commands are checked in README order in one test, so that `evaluate seg --pred out/scannet`
finds the folder the earlier `segment ... --format scannet` wrote.
"""
from __future__ import annotations

import argparse
import importlib
import os
import py_compile
import re
import shlex
import subprocess
from importlib.util import find_spec
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
EXAMPLE = "examples/synthetic_room.npz"
SHIPPED_SEG = "weights/seg_synthetic.pt"

COMMAND_WORDS = ("python", ".venv/bin/python", "make", "pip", "torchrun", "bash")
SCRIPT_DIRS = ("scripts/", ".ci/")
SHELL_FENCES = ("bash", "sh", "shell")
OTHER_FENCES = ("bibtex",)                          # fenced blocks that hold no command
RUN_PLACEHOLDER = re.compile(r"runs/<([^>]+)>")
OPTIONAL = re.compile(r"\[(--[^\]]*)\]")            # `[--format scannet]`, not `.[dev]`
INPUTS = {"SCANS...": EXAMPLE, "ROOM": EXAMPLE, "ROOM.npz": EXAMPLE, "rooms/": "examples/", "HOST0": "127.0.0.1"}
OUTPUTS = ("out/", "OUT", "room.png", "curves.png")  # a name, or a folder (trailing /) and what is below it
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.M | re.S)
INLINE = re.compile(r"`([^`]+)`")


def readme_commands(text: str) -> list[tuple[str, str]]:
    """README text -> (kind, text) in README order, each once: ("python", a block's code),
    ("command", a shell command) or ("unclassified", what no rule covers)."""
    found, pos = [], 0
    for fence in [*FENCE.finditer(text), None]:
        prose = text[pos:fence.start() if fence else len(text)]
        for paragraph in re.split(r"\n\s*\n", prose):             # an inline span may wrap a line, not a paragraph
            for code in INLINE.findall(paragraph):
                code = " ".join(code.split())
                if code.split()[0] in COMMAND_WORDS or code.startswith(SCRIPT_DIRS):
                    found.append(("command", code))
        if fence is None:
            break
        pos, (lang, body) = fence.end(), fence.groups()
        if lang == "python":
            found.append(("python", body))
        elif lang in SHELL_FENCES:
            lines = body.replace("\\\n", " ").splitlines()
            found += [("command", line.strip()) for line in lines if line.strip() and not line.lstrip().startswith("#")]
        elif lang not in OTHER_FENCES:
            found.append(("unclassified", f"a ```{lang} block:\n{body}"))
    return list(dict.fromkeys(found))


def substitute(command: str, tmp: Path) -> list[str]:
    """A README command -> its argv with the placeholders of the module docstring's table replaced."""
    text = OPTIONAL.sub(r"\1", RUN_PLACEHOLDER.sub(lambda m: f"{tmp}/runs/{m[1].replace(' ', '_')}", command))
    argv = []
    for token in shlex.split(text, comments=True):
        if any(token == o or (o.endswith("/") and token.startswith(o)) for o in OUTPUTS):
            argv.append(str(tmp / token) + "/" * token.endswith("/"))
        elif token != "...":
            argv.append(INPUTS.get(token, token))
    return argv


def check_paths_exist(argv: list[str], ws) -> None:
    """Every repository path an argv names (a token or an override's value holding a `/`; not an
    output, not a stand-in under TMP) exists."""
    for flag, token in zip(["", *argv], argv):
        path = token.split("=", 1)[-1]
        if "/" in path and flag not in ("--out", "-w") and not path.startswith(str(ws.tmp)):
            assert (ROOT / path).exists(), f"{path} does not exist"


class Parsed(Exception):
    """Raised by the patched `parse_args`: the entry point's arguments parsed, nothing run."""

    def __init__(self, namespace):
        super().__init__()
        self.namespace = namespace


def run_main(main, argv: list[str], ws) -> str:
    """An entry point's `main(argv)` in this process -> its stdout; it must return or exit 0."""
    try:
        code = main(argv)
    except SystemExit as stop:
        code = stop.code
    out = ws.capsys.readouterr()
    assert code in (0, None), f"exit status {code}: {out.err.strip()[-1500:]}"
    return out.out


def parse_only(main, argv: list[str], ws) -> argparse.Namespace:
    """`main(argv)` stopped once its parser has parsed argv -> the namespace (argparse errors fail)."""
    parse = argparse.ArgumentParser.parse_args

    def stop(self, args=None, namespace=None):
        raise Parsed(parse(self, args, namespace))

    with ws.monkeypatch.context() as patch:
        patch.setattr(argparse.ArgumentParser, "parse_args", stop)
        try:
            run_main(main, argv, ws)
        except Parsed as parsed:
            return parsed.namespace
    raise AssertionError("the entry point returned without parsing its arguments")


def run_once(main, argv: list[str], ws) -> None:
    """Run `main(argv)` for real, once per argv; its outputs must go under TMP."""
    for flag, value in zip(argv, argv[1:]):
        assert flag != "--out" or value.startswith(str(ws.tmp)), f"--out {value}: add it to OUTPUTS"
    if tuple(argv) not in ws.ran:
        run_main(main, argv, ws)
        ws.ran.add(tuple(argv))


def check_train(args: list[str], ws) -> None:
    from omegaconf import OmegaConf

    from src.train import main

    cfg = OmegaConf.create(run_main(main, [*args, "--print-config"], ws))
    for key, value in (a.split("=", 1) for a in args if "=" in a):
        resolved = cfg.choices[key] if key in cfg.choices else OmegaConf.select(cfg, key)
        assert resolved == yaml.safe_load(value) or str(resolved) == value, f"{key} resolves to {resolved!r}"


def check_segment(args: list[str], ws) -> None:
    from src.segment import main

    ns = parse_only(main, args, ws)
    if ns.ckpt == SHIPPED_SEG and all(Path(i).resolve().is_relative_to(ROOT / "examples") for i in ns.inputs):
        run_once(main, args, ws)
        out = Path(ns.out)
        assert (out / "synthetic_room.npz").is_file() and (out / "synthetic_room.html").is_file()
        assert ns.format != "scannet" or (out / "scannet" / "synthetic_room.txt").is_file()


def check_evaluate(args: list[str], ws) -> None:
    from src.evaluate import main
    from src.evaluation.arguments import check_arguments

    ns = parse_only(main, args, ws)
    check_arguments(ns)
    if ns.what == "baseline":
        from src.baselines.build import BASELINES
        from src.core.config import load_config

        assert ns.name in BASELINES, f"unknown baseline {ns.name}"
        load_config(ns.overrides)
    if ns.what == "seg" and ns.pred is not None:       # needs the README's earlier `segment --format scannet`
        assert Path(ns.pred).is_dir(), f"{ns.pred} is missing: no README command before this one writes it"
        run_once(main, args, ws)
        assert (Path(ns.out or Path(ns.pred) / "seg_eval").with_suffix(".json")).is_file()


def check_data(args: list[str], ws) -> None:
    from src.data.__main__ import main

    ns = parse_only(main, args, ws)
    if ns.command == "show":
        run_once(main, args, ws)
        assert Path(ns.out).is_file() and Path(ns.out).with_suffix(".html").is_file()


def check_pytest(args: list[str], ws) -> None:
    if "-n" in args:
        assert find_spec("xdist"), "-n needs pytest-xdist"
    markers = {m.split(":")[0] for m in ws.config.getini("markers")}
    for flag, value in zip(args, args[1:]):
        if flag == "-m":
            assert set(re.findall(r"\w+", value)) - {"and", "or", "not"} <= markers, f"-m {value}: undeclared marker"
    for path in (a for i, a in enumerate(args) if not a.startswith("-") and args[i - 1] not in ("-n", "-m")):
        assert (ROOT / path).exists(), f"{path} does not exist"


MODULES = {"src.train": check_train, "src.segment": check_segment, "src.evaluate": check_evaluate,
           "src.data": check_data, "pytest": check_pytest}


def check_python(argv: list[str], ws) -> None:
    """`python -m MODULE ARGS` or `python SCRIPT ARGS`."""
    if argv[0] != "-m":
        py_compile.compile(str(ROOT / argv[0]), cfile=str(ws.tmp / "compiled.pyc"), doraise=True)
        return
    module, args = argv[1], argv[2:]
    assert module in MODULES, f"no check for module {module}"
    entry = importlib.import_module(module)
    if not args:                                       # the entry point named, not run
        assert callable(entry.main)
    elif "--help" in args and module.startswith("src."):
        out = run_main(entry.main, args, ws)
        assert module != "src.train" or all(stage in out for stage in entry.COMMANDS), "--help lacks a stage"
    else:
        MODULES[module](args, ws)


def check_torchrun(argv: list[str], ws) -> None:
    from torch.distributed.run import get_args_parser

    from src.train import DATA_PARALLEL

    ns = get_args_parser().parse_args(argv)
    assert ns.module and ns.training_script == "src.train", "torchrun runs `-m src.train` only"
    assert ns.training_script_args[0] in DATA_PARALLEL, f"stage {ns.training_script_args[0]} is not data-parallel"
    check_train(ns.training_script_args, ws)


def check_make(argv: list[str], ws) -> None:
    makefile = (ROOT / "Makefile").read_text()
    for word in argv:
        name = word.split("=", 1)[0]
        pattern = rf"^{re.escape(name)}\s*[?:+]?=" if "=" in word else rf"^{re.escape(name)}:"
        assert re.search(pattern, makefile, re.M), f"the Makefile has no {'variable' if '=' in word else 'target'} {name}"


def check_pip(argv: list[str], ws) -> None:
    from pip._internal.commands import create_command
    try:
        import tomllib
    except ImportError:                                # Python 3.10: pip's own copy
        from pip._vendor import tomli as tomllib

    assert argv[0] in ("install", "wheel"), f"no check for pip {argv[0]}"
    options, projects = create_command(argv[0]).parse_args(argv[1:])
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    for project in projects + getattr(options, "editables", []):
        folder, _, wanted = project.partition("[")
        assert (ROOT / folder / "pyproject.toml").is_file(), f"{folder} holds no pyproject.toml"
        assert set(filter(None, wanted.rstrip("]").split(","))) <= set(extras), f"unknown extra in {project}"


def check_script(argv: list[str], ws, run_by_bash: bool = False) -> None:
    script = ROOT / argv[0]
    assert script.is_file() and (run_by_bash or os.access(script, os.X_OK)), f"{argv[0]} is not an executable file"
    subprocess.run(["bash", "-n", str(script)], check=True)


def check_command(command: str, ws) -> None:
    argv = substitute(command, ws.tmp)
    check_paths_exist(argv[1:], ws)
    if argv[0] in ("python", ".venv/bin/python"):
        check_python(argv[1:], ws)
    elif argv[0] == "torchrun":
        check_torchrun(argv[1:], ws)
    elif argv[0] == "make":
        check_make(argv[1:], ws)
    elif argv[0] == "pip":
        check_pip(argv[1:], ws)
    elif argv[0] == "bash":
        check_script(argv[1:], ws, run_by_bash=True)
    elif argv[0].startswith(SCRIPT_DIRS):
        check_script(argv, ws)
    else:
        raise AssertionError("no check covers this command")


def check_python_block(code: str, ws) -> None:
    """Run a README ```python block (in the repository root); it segments the example room."""
    exec(compile(code, str(README), "exec"), {"__name__": "readme"})
    assert "synthetic_room" in ws.capsys.readouterr().out


def test_readme_is_at_most_250_lines():
    assert len(README.read_text().splitlines()) <= 250


@pytest.fixture
def one_torch_thread():
    """One torch thread while the commands run: on cores busy with other work, the threaded
    `index_add_` of the sparse convolutions waits on them (a segment run took 40 s, 1 s on one
    thread); what the commands do does not depend on it."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_every_readme_command_runs_as_written(tmp_path, monkeypatch, capsys, pytestconfig, one_torch_thread):
    # what every check gets: TMP, the fixtures it uses, and the argvs already run for real
    ws = SimpleNamespace(tmp=tmp_path, monkeypatch=monkeypatch, capsys=capsys, config=pytestconfig, ran=set())
    commands = readme_commands(README.read_text())
    assert len(commands) > 20, "the README's commands were not found"
    monkeypatch.chdir(ROOT)                             # where the README's commands run
    failures = []
    for kind, text in commands:
        try:
            assert kind != "unclassified", "no check covers this"
            (check_python_block if kind == "python" else check_command)(text, ws)
        except Exception as exc:                        # noqa: BLE001 (every failing command is reported)
            failures.append(f"{text}\n    {type(exc).__name__}: {exc}")
    assert not failures, "README commands that fail as written:\n" + "\n".join(failures)
