"""The ``controller:`` section's schema lives in :mod:`nrotor_core.config.controller`; this
name stays for code written against it."""

from ..config.controller import *  # noqa: F403
