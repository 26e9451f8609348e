"""The one error type for bad input, and the one nearest-name helper.

Every value a user gives (a parameter file, a scenario file, a ``key:=value`` override, a
command-line option, a ROS parameter) that cannot be used raises a
:class:`FcpInputError`; its text names where the value came from and which key:
``config/fcp_gait.yaml: gait.kp: must be > 0, got -1.0``.  The subclasses say which kind
of input it was, so a caller can catch one kind or all of them.  Pure module.
"""
from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = ["FcpInputError", "ConfigError", "ScenarioError", "OptionError", "nearest",
           "unknown_key_message"]


class FcpInputError(ValueError):
    """A value given to the project cannot be used: ``"<source>: <key>: <message>"``.

    ``source`` names the file (or the node, the command line), ``key`` the dotted key
    (``gait.stance.load_gain_m``, ``commands[2].t``); either may be empty when the
    message says it all.
    """

    def __init__(self, source: str, key: str, message: str):
        self.source, self.key, self.message = source, key, message
        super().__init__(": ".join(part for part in (source, key, message) if part))


class ConfigError(FcpInputError):
    """A configuration value is missing, unknown, mistyped or physically impossible."""


class ScenarioError(FcpInputError):
    """A scenario file is malformed: the message names the file and the key."""


class OptionError(FcpInputError):
    """A command-line value that cannot be used (the message names the option)."""

    def __init__(self, message: str):
        super().__init__("", "", message)


def nearest(key: str, known: Iterable[str], cutoff: float = 0.75) -> str | None:
    """The known dotted name closest to a misspelled ``key``, or None.

    A sibling (same parent, ``gait.kpp`` -> ``gait.kp``) is compared by its last part
    only, so that a long shared prefix does not make every sibling look alike; any other
    name by the whole dotted string (``gait.stanse.load_gain_m`` -> ``gait.stance.load_gain_m``).
    """
    parent, _, leaf = key.rpartition(".")
    best, best_score = None, cutoff
    for name in known:
        name_parent, _, name_leaf = name.rpartition(".")
        if name_parent == parent:
            score = difflib.SequenceMatcher(None, leaf, name_leaf).ratio()
        else:
            score = difflib.SequenceMatcher(None, key, name).ratio()
        if score >= best_score and (best is None or score > best_score):
            best, best_score = name, score
    return best


def unknown_key_message(key: str, known: Iterable[str]) -> str:
    """``unknown key (did you mean 'gait.kp'?)``, or the keys allowed beside ``key``."""
    known = list(known)
    hint = nearest(key, known)
    if hint is not None:
        return f"unknown key (did you mean '{hint}'?)"
    parent = key.rpartition(".")[0]
    siblings = [name.rpartition(".")[2] for name in known if name.rpartition(".")[0] == parent]
    return "unknown key" + (f"; known keys here: {', '.join(siblings)}" if siblings else "")
