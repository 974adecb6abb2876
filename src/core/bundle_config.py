"""A bundle's stored config sections and the networks built from them, with one-line errors.

A bundle (a prior's or a segmentation network's) stores the config sections its networks were
built with. `stored_section` merges one onto the current defaults of its group (options added
after the bundle was written take their defaults) and checks its values' ranges; `bundle_errors`
turns whatever building from the contents raises into one line naming the file.
"""
from __future__ import annotations

import copy
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path
from typing import Iterable, Iterator

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from src.core.config import _flatten, group_choices, load_config
from src.core.config_ranges import check_ranges
from src.core.errors import GrabsError

# what building from broken contents raises (wrong types, missing keys, sizes a network refuses)
BUILD_ERRORS = (OmegaConfBaseException, KeyError, TypeError, ValueError, AttributeError, IndexError, RuntimeError)


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [""])[0][:160]


def stored_section(path: Path, payload: dict, key: str, group: str, required: Iterable[str],
                   choice: str | None = None, choice_key: str | None = None) -> DictConfig:
    """`payload[key]`, the stored config of `group`, merged onto the defaults of `group=choice`
    (or of the choice the section names under `choice_key`; the default choice when it names none);
    a GrabsError naming `path` when it is not a
    mapping, lacks one of the `required` keys, or holds a value out of its range."""
    stored = payload[key]
    if not isinstance(stored, dict):
        raise GrabsError(f"{path}: broken bundle: {key} is a {type(stored).__name__}, not a mapping")
    missing = [k for k in required if k not in stored]
    if missing:
        raise GrabsError(f"{path}: broken bundle: {key} has no {', '.join(missing)}")
    choice = stored.get(choice_key) if choice_key else choice
    try:
        section = OmegaConf.merge(group_defaults(group, choice), stored)
        check_ranges(_flatten(section, f"{group}."))
    except GrabsError as exc:
        raise GrabsError(f"{path}: broken bundle: {key}: {exc}") from None
    except OmegaConfBaseException as exc:
        raise GrabsError(f"{path}: broken bundle: {key}: {_first_line(exc)}") from None
    return section


@lru_cache(maxsize=None)
def _defaults(choices: tuple[str, ...]) -> dict:
    return OmegaConf.to_container(load_config(list(choices)))


def group_defaults(group: str, choice: str | None) -> dict:
    """The current defaults (a plain copy) of `group=choice`, or of the group's default choice when
    `choice` is none of its choices; the configs are read once a process (a bundle has several sections)."""
    base = _defaults(())
    if choice in group_choices(group) and choice != base["choices"][group]:
        base = _defaults((f"{group}={choice}",))
    return copy.deepcopy(base[group])


@contextmanager
def bundle_errors(path: Path) -> Iterator[None]:
    """Building networks from a bundle's contents: an error other than a GrabsError becomes one
    line naming `path` and the problem."""
    try:
        yield
    except GrabsError:
        raise
    except BUILD_ERRORS as exc:
        raise GrabsError(f"{path}: broken bundle: its contents do not build ({type(exc).__name__}: {_first_line(exc)})") from None
