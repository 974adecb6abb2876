"""Configuration: `configs/default.yaml` + one file per group, then CLI overrides.

Command-line tokens are either a group choice (`policy=pointnet`, `experiment=smoke`) or a
dotted override of an existing key (`rl.ppo.clip=0.2`). Keys that do not exist, group choices
without a file and values of the wrong kind fail with one line that lists the valid options; a
value outside its kind's range (a count below 1, a probability above 1) fails with one line
naming its range (`src/core/config_ranges.py`).
The experiment file is applied last, over the whole tree: it shrinks sizes, never the method.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable

from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from src.core.config_ranges import check_ranges, range_of
from src.core.errors import GrabsError

# An installed wheel carries configs/ (and the shipped weights/seg_synthetic.pt) under src/_shipped/
# (setup.py); a checkout has no such folder and reads the repository's top-level configs/.
_SHIPPED = Path(__file__).resolve().parents[1] / "_shipped"
CONFIG_DIR = (_SHIPPED if _SHIPPED.is_dir() else Path(__file__).resolve().parents[2]) / "configs"
EXPERIMENT_GROUP = "experiment"


def group_choices(group: str, config_dir: Path = CONFIG_DIR) -> list[str]:
    """Names of the YAML files in `configs/<group>/`, sorted."""
    return sorted(p.stem for p in (config_dir / group).glob("*.yaml") if not p.stem.startswith("_"))


def _read_yaml(path: Path) -> DictConfig:
    try:
        cfg = OmegaConf.load(path)
    except (OSError, OmegaConfBaseException, ValueError) as exc:
        raise GrabsError(f"cannot read config file {path}: {exc}") from exc
    if not isinstance(cfg, DictConfig):
        raise GrabsError(f"config file {path} must hold a mapping at its top level")
    return cfg


def _read_group(folder: Path, choice: str) -> DictConfig:
    """A group choice's file, merged over the group's `_base.yaml` where there is one."""
    cfg = _read_yaml(folder / f"{choice}.yaml")
    base = folder / "_base.yaml"
    return OmegaConf.merge(_read_yaml(base), cfg) if base.exists() else cfg


def _split_token(token: str) -> tuple[str, str]:
    if "=" not in token:
        raise GrabsError(f"override '{token}' is not of the form key=value (e.g. rl.ppo.clip=0.2 or policy=pointnet)")
    key, value = token.split("=", 1)
    if not key:
        raise GrabsError(f"override '{token}' has an empty key")
    return key, value


def _child(node: Any, part: str, dotted: str, where: str, origin: str) -> Any:
    """The raw child `part` of a config container (interpolations left unresolved)."""
    if isinstance(node, ListConfig):
        if not part.isdigit() or int(part) >= len(node):
            raise GrabsError(f"{origin}: '{dotted}' indexes the list '{where}' (length {len(node)}) out of range")
        child = node._get_node(int(part))
    elif isinstance(node, DictConfig):
        if part not in node:
            valid = ", ".join(sorted(str(k) for k in node.keys()))
            raise GrabsError(f"{origin}: unknown config key '{dotted}'; valid keys under '{where}': {valid}")
        child = node._get_node(part)
    else:
        raise GrabsError(f"{origin}: '{where}' is a value, not a group of keys, so '{dotted}' does not exist")
    return child if isinstance(child, (DictConfig, ListConfig)) else child._value()


def _check_key(cfg: DictConfig, dotted: str, new_value: Any, origin: str) -> None:
    """Fail unless `dotted` names an existing key and `new_value` is of a compatible kind."""
    node: Any = cfg
    parts = dotted.split(".")
    for depth, part in enumerate(parts):
        node = _child(node, part, dotted, ".".join(parts[:depth]) or "<root>", origin)
    _check_kind(node, new_value, dotted, origin)


def _check_kind(old: Any, new: Any, dotted: str, origin: str) -> None:
    """Numbers stay numbers, booleans booleans, mappings mappings; `null` is always allowed, and so is
    a value the key's range admits (`data.rooms.object_size=metric`)."""
    if old is None or new is None or (isinstance(old, str) and old.startswith("${")):
        return
    kind = range_of(dotted)
    if kind is not None and kind.valid(new):
        return
    if isinstance(old, bool):
        ok = isinstance(new, bool)
    elif isinstance(old, (int, float)):
        ok = isinstance(new, (int, float)) and not isinstance(new, bool)
    elif isinstance(old, DictConfig):
        ok = isinstance(new, (DictConfig, dict))
    elif isinstance(old, ListConfig):
        ok = isinstance(new, (ListConfig, list))
    else:
        ok = not isinstance(new, (DictConfig, ListConfig, dict, list))
    if not ok:
        raise GrabsError(f"{origin}: '{dotted}' expects a value like {old!r}, got {new!r}")


def _flatten(cfg: DictConfig, prefix: str = "") -> Iterable[tuple[str, Any]]:
    for key in cfg.keys():
        value = cfg._get_node(key)
        dotted = f"{prefix}{key}"
        if isinstance(value, DictConfig) and not value._is_none() and len(value) > 0:
            yield from _flatten(value, dotted + ".")
        else:
            yield dotted, OmegaConf.to_container(value, resolve=False) if isinstance(value, (DictConfig, ListConfig)) else value._value()


def _merge_checked(cfg: DictConfig, extra: DictConfig, origin: str) -> DictConfig:
    for dotted, value in _flatten(extra):
        _check_key(cfg, dotted, value, origin)
    try:
        return OmegaConf.merge(cfg, extra)
    except OmegaConfBaseException as exc:  # pragma: no cover - _check_key catches these first
        raise GrabsError(f"{origin}: {exc}".splitlines()[0]) from exc


def _experiment_chain(config_dir: Path, name: str) -> list[tuple[str, DictConfig, dict]]:
    """The experiment file `name` and the ones it `extends:` (a parent experiment's name), parents
    first: (name, its keys without `extends` and `defaults`, its `defaults` group choices)."""
    chain, seen = [], []
    while name is not None:
        if name in seen:
            raise GrabsError(f"experiment '{seen[0]}': 'extends' loops through {' -> '.join(seen + [name])}")
        valid = group_choices(EXPERIMENT_GROUP, config_dir)
        if name not in valid:
            raise GrabsError(f"experiment '{seen[-1] if seen else name}' extends unknown experiment '{name}'; valid: {', '.join(valid)}")
        seen.append(name)
        cfg = _read_yaml(config_dir / EXPERIMENT_GROUP / f"{name}.yaml")
        parent = cfg.pop("extends", None)
        own = cfg.pop("defaults", None)
        chain.insert(0, (name, cfg, {} if own is None else dict(OmegaConf.to_container(own))))
        name = None if parent is None else str(parent)
    return chain


def load_config(overrides: Iterable[str] = (), config_dir: Path | str = CONFIG_DIR) -> DictConfig:
    """Compose the configuration from the defaults, group choices and dotted overrides.

    Returns a read-only, struct-mode `DictConfig` with `choices` recording the group selection.
    """
    config_dir, overrides = Path(config_dir), list(overrides)
    base = _read_yaml(config_dir / "default.yaml")
    choices = dict(OmegaConf.to_container(base.pop("defaults")))
    dotted: list[tuple[str, str]] = []
    for token in overrides:
        key, value = _split_token(token)
        if key in choices:
            choices[key] = value
        elif "." not in key and (config_dir / key).is_dir():
            choices[key] = value
        else:
            dotted.append((key, value))

    named = {key for key, _ in map(_split_token, overrides)}
    chain = _experiment_chain(config_dir, choices[EXPERIMENT_GROUP])
    for name, _, own in chain:   # an experiment's own `defaults:` choose groups the command line leaves alone
        for group, choice in own.items():
            if group not in choices or group == EXPERIMENT_GROUP:
                raise GrabsError(f"experiment '{name}': defaults may choose {', '.join(c for c in choices if c != EXPERIMENT_GROUP)}"
                                 f", not {group!r}")
            if group not in named:
                choices[group] = str(choice)

    cfg = base
    for group, choice in choices.items():
        valid = group_choices(group, config_dir)
        if choice not in valid:
            raise GrabsError(f"unknown choice '{choice}' for config group '{group}'; valid: {', '.join(valid)}")
        if group != EXPERIMENT_GROUP:
            cfg[group] = _read_group(config_dir / group, choice)
    cfg["choices"] = choices
    OmegaConf.set_struct(cfg, True)
    for name, experiment, _ in chain:
        cfg = _merge_checked(cfg, experiment, f"experiment '{name}'")
    if dotted:
        cli = OmegaConf.from_dotlist([f"{k}={v}" for k, v in dotted])
        cfg = _merge_checked(cfg, cli, "command line")
    try:
        OmegaConf.resolve(cfg)
    except OmegaConfBaseException as exc:
        raise GrabsError(f"config interpolation failed: {str(exc).splitlines()[0]}") from exc
    check_ranges(_flatten(cfg))
    OmegaConf.set_struct(cfg, True)
    OmegaConf.set_readonly(cfg, True)
    return cfg


def repo_path(path: str) -> Path:
    """A relative path from the working directory where it exists there, else from the repository
    root, or from src/_shipped/ in an installed wheel (so config values such as
    `weights/prior_synthetic.pt` work from any working directory)."""
    p = Path(path)
    root = CONFIG_DIR.parent
    return p if p.is_absolute() or p.exists() or not (root / p).exists() else root / p


def config_to_yaml(cfg: DictConfig) -> str:
    """The resolved configuration as YAML text (what every run directory stores)."""
    return OmegaConf.to_yaml(cfg, resolve=True)


def container_max_height(rl_cfg, data_cfg) -> float | None:
    """`rl.container.max_height`, or the dataset's cap when that is null (1.05 synthetic, 1.8 real)."""
    h = rl_cfg.container.max_height
    return data_cfg.container_max_height if h is None else h
