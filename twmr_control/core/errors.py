# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""Domain exceptions. Messages say which parameter or file, what was expected, what was found."""
from __future__ import annotations


class TwmrError(Exception):
    """Base of every error this project raises on bad input."""


class ParameterError(TwmrError, ValueError):
    """A parameter (robot, gain, rate, path, scenario…) is missing, malformed or out of range."""


class ConfigFileError(TwmrError):
    """A configuration file cannot be read or does not have the expected layout."""


class PathError(TwmrError, ValueError):
    """A path or plan cannot be followed (too few or repeated points, an unreachable corner)."""
