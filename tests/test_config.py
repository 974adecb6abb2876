import re
import subprocess
import sys

import pytest
from omegaconf import OmegaConf

from src.core.config import CONFIG_DIR, group_choices, load_config
from src.core.errors import GrabsError
from src.core.run_dir import open_run_dir, record_config
from src.core.run_logger import RunLogger


def test_defaults_are_paper_values():
    cfg = load_config()
    assert cfg.choices.policy == "transformer" and cfg.choices.experiment == "paper"
    assert cfg.rl.ppo.clip == 0.2 and cfg.rl.ppo.gae_lambda == 0.5 and cfg.rl.ppo.gamma == 0.9
    assert cfg.rl.ppo.entropy_coef == 0.1 and cfg.rl.max_steps == 8 and cfg.rl.n_agents == 50
    assert cfg.data.rooms.n_points == 20000 and cfg.data.rooms.max_attempts == 1000
    assert cfg.prior.kl_weight == 1.0e-4 and cfg.prior.decoder.n_blocks == 5


def test_group_choice_and_dotted_override():
    cfg = load_config(["policy=pointnet", "rl.ppo.clip=0.3", "experiment=smoke"])
    assert cfg.policy.kind == "pointnet" and cfg.rl.ppo.clip == 0.3
    assert cfg.data.rooms.n_points == 4000  # from experiment=smoke
    assert cfg.rl.ppo.gamma == 0.9  # the experiment never touches the method


def test_group_base_is_merged():
    cfg = load_config(["data=scannet"])
    assert cfg.data.kind == "scannet" and cfg.data.objects.source == "shapenet"
    assert cfg.data.objects.n_surface == 100000  # inherited from data/_base.yaml


def test_experiment_applies_to_every_data_choice():
    """Every experiment composes with every data choice: the data group is the chosen one, and each
    key the experiment (and those it extends) sets has the experiment's value."""
    from src.core.config import _experiment_chain, _flatten

    for exp in group_choices("experiment"):
        expected: dict = {}
        for _, part, _ in _experiment_chain(CONFIG_DIR, exp):
            expected.update(_flatten(part))
        for data in group_choices("data"):
            cfg = load_config([f"data={data}", f"experiment={exp}"])
            assert cfg.choices.data == data and cfg.data.name == OmegaConf.load(CONFIG_DIR / "data" / f"{data}.yaml").name
            for key, value in expected.items():
                if not (isinstance(value, str) and value.startswith("${")):
                    got = OmegaConf.select(cfg, key)
                    got = OmegaConf.to_container(got) if OmegaConf.is_config(got) else got
                    assert got == value, (exp, data, key)


@pytest.mark.parametrize("tokens, message", [
    (["rl.ppo.clipp=0.2"], "unknown config key 'rl.ppo.clipp'; valid keys under 'rl.ppo': clip"),
    (["policy=foo"], "unknown choice 'foo' for config group 'policy'; valid: pointnet, random, transformer"),
    (["polcy=pointnet"], "unknown config key 'polcy'"),
    (["rl.ppo.clip=abc"], "expects a value like 0.2"),
    (["rl.ppo"], "not of the form key=value"),
    (["rl.ppo.clip.x=1"], "is a value, not a group of keys"),
])
def test_bad_overrides_fail_with_one_line(tokens, message):
    with pytest.raises(GrabsError) as info:
        load_config(tokens)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_config_is_read_only():
    cfg = load_config()
    with pytest.raises(Exception):
        cfg.seed = 3


def test_run_dir_and_csv_logger(tmp_path):
    cfg = load_config(["experiment=smoke", f"run.root={tmp_path}", "run.name=r1"])
    run_dir, lock = open_run_dir(cfg, "data")
    assert not (run_dir / "config.yaml").exists()          # written when the stage starts its work
    record_config(run_dir, cfg)
    assert OmegaConf.load(run_dir / "config.yaml").choices.experiment == "smoke"
    lock.release()
    log = RunLogger(run_dir, cfg)
    log.log("train", 0, loss=1.5, acc=0.1)
    log.log("train", 1, loss=1.0, acc=0.2)
    # a resumed run appends under the existing header
    RunLogger(run_dir, cfg).log("train", 2, loss=0.5, acc=0.3)
    rows = (run_dir / "train.csv").read_text().splitlines()
    assert rows == ["step,loss,acc", "0,1.5,0.1", "1,1.0,0.2", "2,0.5,0.3"]
    # one whose code logs a new key widens the header and keeps every earlier row
    RunLogger(run_dir, cfg).log("train", 3, loss=0.4, yaw=7.5)
    rows = (run_dir / "train.csv").read_text().splitlines()
    assert rows == ["step,loss,acc,yaw", "0,1.5,0.1,", "1,1.0,0.2,", "2,0.5,0.3,", "3,0.4,,7.5"]


def test_cli_print_config_and_errors():
    ok = subprocess.run([sys.executable, "-m", "src.train", "data", "policy=pointnet", "rl.ppo.clip=0.25",
                         "experiment=smoke", "--print-config"], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    printed = OmegaConf.create(ok.stdout)
    assert printed.rl.ppo.clip == 0.25 and printed.policy.kind == "pointnet"
    mixed = subprocess.run([sys.executable, "-m", "src.train", "data", "policy=pointnet", "--print-config",
                            "rl.ppo.clip=0.25"], capture_output=True, text=True)  # an option between overrides
    assert mixed.returncode == 0, mixed.stderr
    assert OmegaConf.create(mixed.stdout).rl.ppo.clip == 0.25
    bad = subprocess.run([sys.executable, "-m", "src.train", "data", "rl.ppo.clipp=0.2"], capture_output=True, text=True)
    assert bad.returncode == 2
    assert bad.stderr.strip().startswith("error: command line: unknown config key 'rl.ppo.clipp'")
    assert len(bad.stderr.strip().splitlines()) == 1
    stage = subprocess.run([sys.executable, "-m", "src.train", "nope"], capture_output=True, text=True)
    assert stage.returncode == 2 and "available: data" in stage.stderr


def test_an_experiment_extends_another(tmp_path):
    """`extends: NAME` applies the parent experiment first; the child's keys win; loops and unknown
    parents are one-line errors."""
    import shutil

    cfg = load_config(["experiment=prior_synthetic"])
    quick = load_config(["experiment=quick"])
    assert cfg.prior.decoder.width == quick.prior.decoder.width == 128            # from quick
    assert cfg.prior.negatives.p == 0.2 and quick.prior.negatives.p == 0.0        # its own
    assert cfg.data.objects.clutter.p_cut == 0.5 and cfg.data.scenes.train == quick.data.scenes.train
    root = tmp_path / "configs"
    shutil.copytree(CONFIG_DIR, root)
    (root / "experiment" / "a.yaml").write_text("extends: b\n")
    (root / "experiment" / "b.yaml").write_text("extends: a\n")
    (root / "experiment" / "c.yaml").write_text("extends: nowhere\n")
    with pytest.raises(GrabsError, match="loops through a -> b -> a"):
        load_config(["experiment=a"], config_dir=root)
    with pytest.raises(GrabsError, match="extends unknown experiment 'nowhere'"):
        load_config(["experiment=c"], config_dir=root)


def _leaf_keys(node, prefix=""):
    from omegaconf import DictConfig

    for key, value in node.items():
        if isinstance(value, DictConfig):
            yield from _leaf_keys(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}"


def _reads(name: str):
    """Code that reads the key `name`: as an attribute (`.name`, not a call) or as a string that is
    not a dict literal's key (`["name"]`, `.get("name")`, `_get(cfg, "name")`; not `{"name": ...}`)."""
    return re.compile(r"\.{0}\b(?!\s*\()|[\"']{0}[\"'](?!\s*:)".format(re.escape(name)))


def _parent_ref(parent: str) -> str:
    """A pattern of code that takes the section `parent`: `.parent`, `["parent"]`, `.get("parent")`,
    or a name made of it (`prior_cfg`, `clutter_cfg`)."""
    e = re.escape(parent)
    return rf"(?:\.{e}\b(?!\s*\()|\[[\"']{e}[\"']\]|\.get\([\"']{e}[\"'][^)]*\)|\b\w*{e}_cfg\b)"


def _holders(parent: str, text: str) -> set[str]:
    """Names that hold the section `parent` in `text`: assigned from it (`p = self.cfg.prior`, maybe
    with a trailing condition), or named after it."""
    ref = _parent_ref(parent)
    names = set(re.findall(rf"^\s*(\w+)\s*=\s*[^\n=]*?{ref}(?:\s+if\b[^\n]*)?\s*(?:#[^\n]*)?$", text, re.M))
    return names | set(re.findall(rf"\b(\w*{re.escape(parent)}_cfg)\b", text))


def _params(function: str, text: str) -> set[str]:
    """Parameter names of `def function`, or of `class function`'s __init__, in `text`."""
    f = re.escape(function)
    m = re.search(rf"\bdef {f}\((.*?)\)\s*(?:->[^:]*)?:", text, re.S) or re.search(
        rf"\bclass {f}\b.*?\bdef __init__\((.*?)\)\s*(?:->[^:]*)?:", text, re.S)
    return set(re.findall(r"(?:^|,)\s*\*{0,2}(\w+)", m.group(1))) if m else set()


def _read_through(names: set[str], leaf: str, text: str) -> bool:
    """`text` reads `leaf` from one of `names`: `v.leaf`, `v["leaf"]`, `v.get("leaf")`, `_get(v, "leaf")`,
    or through an alias of `v.get`."""
    if leaf not in text:
        return False
    lf = re.escape(leaf)
    names = names | {g for v in names for g in re.findall(rf"^\s*(\w+)\s*=\s*{re.escape(v)}\.get\s*$", text, re.M)}
    return any(re.search(rf"\b{re.escape(v)}(?:\.{lf}\b(?!\s*\()|\[[\"']{lf}[\"']\]|\.get\([\"']{lf}[\"']|\([\"']{lf}[\"'])"
                         rf"|_get\({re.escape(v)}, [\"']{lf}[\"']", text) for v in names)


def _readers(parent: str, texts, definitions: dict[str, list[str]]) -> list[tuple[set[str], str]]:
    """Where the section `parent` goes: (names holding it, text) pairs, including the parameters of
    the functions and classes it is passed to (`definitions`: name -> the texts defining it), and
    the keywords it is passed as."""
    held = [(names, t) for t in texts if parent in t for names in [_holders(parent, t)] if names]
    held_names = {v for names, _ in held for v in names}
    refs = "|".join([_parent_ref(parent)] + [rf"\b{re.escape(v)}\b" for v in held_names])
    passed = re.compile(rf"\b([A-Za-z_]\w*)\((?:[^()]|\([^()]*\))*?(?:{refs})")
    callees = {f for t in texts if parent in t or any(v in t for v in held_names) for f in passed.findall(t)}
    defined = [(f, t) for f in callees for t in definitions.get(f, ())]
    keywords = {k for names, t in held for v in names for k in re.findall(rf"\b(\w+)=[^,\n]*\b{re.escape(v)}\b", t)}
    return held + [(_params(f, t), t) for f, t in defined] + ([(keywords, t) for t in texts] if keywords else [])


def unread_keys(keys, texts) -> list[str]:
    """The dotted keys no code text reads. A leaf counts as read only through its parent: qualified
    by it (`seg.lr`, also in a docstring), through its parent indexed by a variable
    (`.object_splits[split]`), or from a name that holds the parent (`s = cfg.seg` ... `s.lr`;
    `prior_cfg.lr`; the parameter of a function or class the parent is passed to, `augment(pts, s.augment)`
    ... `def augment(points, cfg)` ... `cfg.flips`). So `rl.lr` does not pass because some `.lr` is read
    in a file that also reads `.rl`."""
    unread, readers, definitions = [], {}, {}
    for t in texts:
        for name in set(re.findall(r"\b(?:def|class) (\w+)", t)):
            definitions.setdefault(name, []).append(t)
    for key in keys:
        *parents, leaf = key.split(".")
        if not parents:
            found = any(_reads(leaf).search(t) for t in texts)
        else:
            parent = parents[-1]
            qualified = re.compile(rf"\b{re.escape(parent)}\.{re.escape(leaf)}\b|\.{re.escape(parent)}\[[a-z_]+\]")
            if parent not in readers:
                readers[parent] = _readers(parent, texts, definitions)
            found = any(qualified.search(t) for t in texts) or any(_read_through(names, leaf, t) for names, t in readers[parent])
        if not found:
            unread.append(key)
    return unread


# read by nothing today: the objects are always procedural (src/data reads no source yet)
KNOWN_UNREAD = ["data.objects.source"]


def test_every_config_key_is_read_by_code():
    """Each key of every group choice and experiment is read by name somewhere in the package code,
    with its parent (`unread_keys`): a key that nothing reads is a setting that does nothing."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    texts = [p.read_text() for d in ("src", "envs", "policies", "priors", "segmentation") for p in (root / d).rglob("*.py")]
    configs = [load_config([f"{group}={choice}"]) for group in ("data", "policy", "prior", "rl", "seg")
               for choice in group_choices(group) if not choice.startswith("_")]
    configs += [load_config([f"experiment={name}"]) for name in group_choices("experiment")]
    keys = sorted({k for cfg in configs for k in _leaf_keys(cfg) if not k.startswith("choices.")})  # choices: a record
    assert len(keys) > 200
    fakes = ["nowhere.lr", "seg.nowhere", "rl.lr", "policy.lr", "data.lr", "data.rooms.lr", "rl.batch_size", "policy.epochs"]
    assert unread_keys(["seg.lr", *fakes], texts) == fakes
    assert unread_keys(KNOWN_UNREAD, texts) == KNOWN_UNREAD              # read now: drop it from the list
    unread = [k for k in unread_keys(keys, texts) if k not in KNOWN_UNREAD]
    assert unread == [], f"config keys no code reads: {unread}"
